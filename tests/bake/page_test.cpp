#include "bake/page.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "bake/report.h"
#include "core/error.h"
#include "core/fs.h"
#include "gltf/load.h"
#include "gltf/write.h"
#include "test_util.h"

namespace pinnbake::bake {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

std::string demo_glb() { return page_glb(gltf::load(test::testdata("demo.gltf").string())); }

// At the limit the glTF is embedded, one byte below it linked.
TEST(PageModel, EmbedsUpToTheLimitAndLinksAbove) {
  test::TempDir dir;
  fs::create_directories(dir / "sub");
  const std::string page = (dir / "sub/page.html").string();
  const std::string glb = demo_glb();
  const long long n = static_cast<long long>(glb.size());
  const diag::PageModel in = page_model(test::testdata("demo.gltf").string(), glb, page, n);
  EXPECT_EQ(in.label, "demo.gltf");
  EXPECT_EQ(in.glb, glb);
  EXPECT_EQ(in.glb.substr(0, 4), "glTF");  // the .gltf and its .bin as one GLB
  EXPECT_TRUE(in.link.empty());
  const diag::PageModel out = page_model(test::testdata("demo.gltf").string(), glb, page, n - 1);
  EXPECT_TRUE(out.glb.empty());
  ASSERT_FALSE(out.link.empty());
  EXPECT_TRUE(fs::path(out.link).is_relative()) << out.link;
  EXPECT_EQ(fs::path(out.link).filename(), "demo.gltf");
  EXPECT_TRUE(fs::equivalent(dir / "sub" / out.link, test::testdata("demo.gltf"))) << out.link;
}

// The GLB form of a .gltf is the GLB write() makes of it: JSON and BIN chunks, the same accessors.
TEST(PageGlb, IsTheGlbWriteMakes) {
  test::TempDir dir;
  const gltf::Asset demo = gltf::load(test::testdata("demo.gltf").string());
  gltf::write(demo, {}, (dir / "d.glb").string());
  EXPECT_EQ(page_glb(demo), test::slurp(dir / "d.glb"));
}

// Regression: the page's GLB of a .gltf with an external image referenced the image by URI, which a
// page opened from file:// cannot load (and resolved against the page's folder, not the asset's).
TEST(PageGlb, HoldsTheImagesOfAGltf) {
  const std::string glb = page_glb(gltf::load(test::testdata("passthrough.gltf").string()));
  const std::string png = test::slurp(test::testdata("checker.png"));
  ASSERT_FALSE(png.empty());
  EXPECT_NE(glb.find(png), std::string::npos);
  EXPECT_EQ(glb.find("checker.png"), std::string::npos);
}

TEST(ViewSources, NotGltfIsBadInputNamingTheFile) {
  test::TempDir dir;
  write_file_atomic((dir / "x.gltf").string(), "not json");
  try {
    view_page_sources((dir / "x.gltf").string(), "", "");
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), Exit::bad_input);
    EXPECT_NE(std::string(e.what()).find("x.gltf"), std::string::npos) << e.what();
  }
}

TEST(ViewSources, MissingBakedFileIsBadInput) {
  try {
    view_page_sources("/nonexistent/baked.glb", "", "");
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), Exit::bad_input);
    EXPECT_NE(std::string(e.what()).find("/nonexistent/baked.glb"), std::string::npos);
  }
}

// A bake folder moved elsewhere: the report's paths (as written by the bake) no longer resolve, the same
// file names beside the report do.
TEST(ViewSources, FindsTheReportsFilesBesideIt) {
  test::TempDir dir;
  const std::string baked = (dir / "b.gltf").string();
  fs::copy_file(test::testdata("demo.gltf"), baked);
  fs::copy_file(test::testdata("demo.bin"), dir / "demo.bin");
  const json report = {{"files", {{{"input", {{"path", "/elsewhere/demo.gltf"}}},
                                   {"output", {{"path", "/elsewhere/b.gltf"}}},
                                   {"diagnostics", nullptr},
                                   {"nodes", {{{"name", "A"}, {"plot", "/elsewhere/b.A.svg"}}, {{"name", "B"}, {"plot", nullptr}}}}}}}};
  write_file_atomic((dir / "b.report.json").string(), report.dump());
  const PageSources s = view_page_sources(baked, "", "");
  EXPECT_EQ(s.file["nodes"].size(), 2u);
  EXPECT_TRUE(s.original.empty());  // no demo.gltf beside the report
  EXPECT_TRUE(s.diagnostics.empty());
  const PageSources with = view_page_sources(baked, test::testdata("demo.gltf").string(), "");
  EXPECT_EQ(with.original, test::testdata("demo.gltf").string());
}

TEST(ViewSources, NoReportGivesAnEmptyTable) {
  test::TempDir dir;
  const std::string baked = (dir / "b.glb").string();
  write_file_atomic(baked, demo_glb());
  const PageSources s = view_page_sources(baked, "", "");
  EXPECT_TRUE(s.file["nodes"].empty());
  EXPECT_THROW(view_page_sources(baked, "", (dir / "missing.json").string()), Error);
}

// `bake --html` builds its page from memory; it gets what `view` reads back from the files that bake
// wrote (glTFs as GLB, the EXR's layers, the report's entry), for either output format.
void expect_bake_sources_are_view_sources(const std::string& output_name, bool keep_original) {
  SCOPED_TRACE(output_name);
  test::TempDir dir;
  BakeOptions o;
  o.output = (dir / output_name).string();
  o.html = (dir / "page.html").string();
  o.plots = (dir / "plots").string();
  o.keep_original = keep_original;
  o.jobs = 1;
  const std::string in = test::testdata("demo.gltf").string();
  FileResult r = bake_file(in, o.output, o, Config{});
  write_report((dir / fs::path(output_name).stem()).string() + ".report.json", {r});
  const PageSources mem = bake_page_sources(r);
  const PageSources files = view_page_sources(o.output, "", "");
  EXPECT_EQ(mem.baked, files.baked);
  EXPECT_EQ(mem.original, files.original);
  EXPECT_EQ(mem.baked_glb, files.baked_glb);
  EXPECT_EQ(mem.original_glb, files.original_glb);
  EXPECT_EQ(mem.file, files.file);
  ASSERT_EQ(mem.losses.size(), 3u);  // demo: three sprung nodes
  ASSERT_EQ(mem.losses.size(), files.losses.size());
  for (std::size_t i = 0; i < mem.losses.size(); ++i) {
    EXPECT_EQ(mem.losses[i].layer, files.losses[i].layer);
    EXPECT_EQ(mem.losses[i].times, files.losses[i].times);
    ASSERT_EQ(mem.losses[i].terms.size(), files.losses[i].terms.size());
    for (std::size_t t = 0; t < mem.losses[i].terms.size(); ++t) {
      EXPECT_EQ(mem.losses[i].terms[t].waterfall, files.losses[i].terms[t].waterfall);
      EXPECT_EQ(mem.losses[i].terms[t].history, files.losses[i].terms[t].history);
    }
  }
}

TEST(BakeSources, AreWhatViewReadsBack) {
  expect_bake_sources_are_view_sources("b.glb", false);
  expect_bake_sources_are_view_sources("b.gltf", true);
}

// The linked branch end to end: the page names the file beside it and holds no copy of it.
TEST(WritePage, OverTheLimitThePageLinksTheGltf) {
  PINNBAKE_SKIP_UNLESS(!diag::three_modules().empty(), "built without three.js");
  test::TempDir dir;
  PageSources s;
  s.baked = test::testdata("demo.gltf").string();
  s.baked_glb = demo_glb();
  s.file = {{"nodes", json::array()}};
  const std::string page = (dir / "p.html").string();
  write_page(s, page, 0);
  const std::string html = test::slurp(page);
  const std::string link = page_model(s.baked, s.baked_glb, page, 0).link;
  EXPECT_NE(html.find("\"link\":\"" + link + "\""), std::string::npos);
  EXPECT_EQ(html.find("\"glb\":"), std::string::npos);
  write_page(s, page, 1 << 20);
  EXPECT_NE(test::slurp(page).find("\"glb\":\"" + diag::base64(s.baked_glb) + "\""), std::string::npos);
}

}  // namespace
}  // namespace pinnbake::bake
