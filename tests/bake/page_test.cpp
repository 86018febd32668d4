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

// At the limit the glTF is embedded, one byte below it linked: from another folder by its GLB form copied
// beside the page (a relative link out of the page's folder, and the .bin and images the .gltf's URIs name
// relative to it, are not there for a server rooted at the page or a copied folder).
TEST(PageModel, EmbedsUpToTheLimitAndAboveCopiesItsGlbBesideThePage) {
  test::TempDir dir;
  fs::create_directories(dir / "sub");
  const std::string page = (dir / "sub/page.html").string();
  const std::string glb = demo_glb();
  const long long n = static_cast<long long>(glb.size());
  PageFile copy;
  const diag::PageModel in = page_model(test::testdata("demo.gltf").string(), glb, page, n, "original", copy);
  EXPECT_EQ(in.label, "demo.gltf");
  EXPECT_EQ(in.glb, glb);
  EXPECT_EQ(in.glb.substr(0, 4), "glTF");  // the .gltf and its .bin as one GLB
  EXPECT_TRUE(in.link.empty());
  EXPECT_TRUE(copy.path.empty());
  const diag::PageModel out = page_model(test::testdata("demo.gltf").string(), glb, page, n - 1, "original", copy);
  EXPECT_TRUE(out.glb.empty());
  EXPECT_EQ(out.link, "page.original.glb");
  EXPECT_EQ(fs::path(copy.path), dir / "sub" / "page.original.glb");
  EXPECT_EQ(copy.bytes, glb);
}

// A glTF in the page's folder is linked where it lies, by its file name: its .bin (and images) resolve
// beside it as its own URIs name them; nothing is copied.
TEST(PageModel, AGltfBesideThePageIsLinkedWhereItLies) {
  test::TempDir dir;
  fs::copy_file(test::testdata("demo.gltf"), dir / "demo.gltf");
  PageFile copy;
  const diag::PageModel m = page_model((dir / "demo.gltf").string(), demo_glb(), (dir / "p.html").string(), 0, "baked", copy);
  EXPECT_EQ(m.link, "demo.gltf");
  EXPECT_TRUE(m.glb.empty());
  EXPECT_TRUE(copy.path.empty());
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

// The linked branch end to end: over the limit the page links a copy of each glTF's GLB form beside it
// (the glTFs lie in another folder), written before the page, and embeds neither; within the limit it
// embeds them. The GLB copy is the whole asset: the checker texture the .gltf references by URI is inside.
TEST(WritePage, OverTheLimitThePageLinksCopiesBesideIt) {
  PINNBAKE_SKIP_UNLESS(!diag::three_modules().empty(), "built without three.js");
  test::TempDir dir;
  PageSources s;
  s.baked = test::testdata("passthrough.gltf").string();
  s.baked_glb = page_glb(gltf::load(s.baked));
  s.original = test::testdata("demo.gltf").string();
  s.original_glb = demo_glb();
  s.file = {{"nodes", json::array()}};
  const std::string page = (dir / "p.html").string();
  write_page(s, page, 0);
  const std::string html = test::slurp(page);
  EXPECT_NE(html.find("\"link\":\"p.baked.glb\""), std::string::npos);
  EXPECT_NE(html.find("\"link\":\"p.original.glb\""), std::string::npos);
  EXPECT_EQ(html.find("\"glb\":"), std::string::npos);
  EXPECT_EQ(test::slurp(dir / "p.baked.glb"), s.baked_glb);
  EXPECT_EQ(test::slurp(dir / "p.original.glb"), s.original_glb);
  EXPECT_NE(test::slurp(dir / "p.baked.glb").find(test::slurp(test::testdata("checker.png"))), std::string::npos);
  write_page(s, page, 1 << 20);
  EXPECT_NE(test::slurp(page).find("\"glb\":\"" + diag::base64(s.baked_glb) + "\""), std::string::npos);
}

// The page's copy never replaces an input: an original beside the page named as the baked glTF's copy
// would be (p.baked.glb) is exit 2 naming it, stays as it was, and the page is not written. Checking only
// the input the copy is made of (the baked glTF, elsewhere) would overwrite the original.
TEST(WritePage, ACopyNeverOverwritesAnInput) {
  PINNBAKE_SKIP_UNLESS(!diag::three_modules().empty(), "built without three.js");
  test::TempDir dir;
  const fs::path input = dir / "p.baked.glb";
  gltf::write(gltf::load(test::testdata("demo.gltf").string()), {}, input.string());
  const std::string before = test::slurp(input);
  PageSources s;
  s.baked = test::testdata("passthrough.gltf").string();
  s.baked_glb = page_glb(gltf::load(s.baked));
  s.original = input.string();
  s.original_glb = before;
  s.file = {{"nodes", json::array()}};
  const std::string message = test::error_message([&] { write_page(s, (dir / "p.html").string(), 0); }, Exit::bad_input);
  EXPECT_NE(message.find(input.string()), std::string::npos) << message;
  EXPECT_EQ(test::slurp(input), before);
  EXPECT_FALSE(fs::exists(dir / "p.html"));
  // Elsewhere, the same page is written, the original linked where it lies (beside the page).
  write_page(s, (dir / "q.html").string(), 0);
  EXPECT_EQ(test::slurp(input), before);
  EXPECT_NE(test::slurp(dir / "q.html").find("\"link\":\"p.baked.glb\""), std::string::npos);
  EXPECT_TRUE(fs::exists(dir / "q.baked.glb"));
}

}  // namespace
}  // namespace pinnbake::bake
