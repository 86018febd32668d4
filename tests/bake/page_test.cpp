#include "bake/page.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "core/error.h"
#include "core/fs.h"
#include "gltf/load.h"
#include "gltf/write.h"
#include "test_util.h"

namespace pinnbake::bake {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

std::size_t demo_glb_bytes() {
  return gltf::serialize(gltf::load(test::testdata("demo.gltf").string()), {}, "x.glb").main.size();
}

// At the limit the glTF is embedded, one byte below it linked.
TEST(PageModel, EmbedsUpToTheLimitAndLinksAbove) {
  test::TempDir dir;
  fs::create_directories(dir / "sub");
  const std::string page = (dir / "sub/page.html").string();
  const long long n = static_cast<long long>(demo_glb_bytes());
  const diag::PageModel in = page_model(test::testdata("demo.gltf").string(), page, n);
  EXPECT_EQ(in.label, "demo.gltf");
  EXPECT_EQ(in.glb.size(), static_cast<std::size_t>(n));
  EXPECT_EQ(in.glb.substr(0, 4), "glTF");  // the .gltf and its .bin as one GLB
  EXPECT_TRUE(in.link.empty());
  const diag::PageModel out = page_model(test::testdata("demo.gltf").string(), page, n - 1);
  EXPECT_TRUE(out.glb.empty());
  ASSERT_FALSE(out.link.empty());
  EXPECT_TRUE(fs::path(out.link).is_relative()) << out.link;
  EXPECT_EQ(fs::path(out.link).filename(), "demo.gltf");
  EXPECT_TRUE(fs::equivalent(dir / "sub" / out.link, test::testdata("demo.gltf"))) << out.link;
}

TEST(PageModel, NotGltfIsBadInputNamingTheFile) {
  test::TempDir dir;
  write_file_atomic((dir / "x.gltf").string(), "not json");
  try {
    page_model((dir / "x.gltf").string(), (dir / "p.html").string(), 1 << 20);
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
  write_file_atomic((dir / "b.A.svg").string(), "<svg/>");
  const json report = {{"files", {{{"input", {{"path", "/elsewhere/demo.gltf"}}},
                                   {"output", {{"path", "/elsewhere/b.gltf"}}},
                                   {"diagnostics", nullptr},
                                   {"nodes", {{{"name", "A"}, {"plot", "/elsewhere/b.A.svg"}}, {{"name", "B"}, {"plot", nullptr}}}}}}}};
  write_file_atomic((dir / "b.report.json").string(), report.dump());
  const PageSources s = view_page_sources(baked, "", "");
  EXPECT_EQ(s.file["nodes"].size(), 2u);
  ASSERT_EQ(s.svgs.size(), 2u);
  EXPECT_EQ(s.svgs[0], "<svg/>");
  EXPECT_EQ(s.svgs[1], "");
  EXPECT_TRUE(s.original.empty());  // no demo.gltf beside the report
  EXPECT_TRUE(s.diagnostics.empty());
  const PageSources with = view_page_sources(baked, test::testdata("demo.gltf").string(), "");
  EXPECT_EQ(with.original, test::testdata("demo.gltf").string());
}

TEST(ViewSources, NoReportGivesAnEmptyTable) {
  test::TempDir dir;
  const std::string baked = (dir / "b.glb").string();
  write_file_atomic(baked, gltf::serialize(gltf::load(test::testdata("demo.gltf").string()), {}, baked).main);
  const PageSources s = view_page_sources(baked, "", "");
  EXPECT_TRUE(s.file["nodes"].empty());
  EXPECT_THROW(view_page_sources(baked, "", (dir / "missing.json").string()), Error);
}

// The linked branch end to end: the page names the file beside it and holds no copy of it.
TEST(WritePage, OverTheLimitThePageLinksTheGltf) {
  if (diag::three_modules().empty()) GTEST_SKIP() << "built without three.js";
  test::TempDir dir;
  PageSources s;
  s.baked = test::testdata("demo.gltf").string();
  s.file = {{"nodes", json::array()}};
  const std::string page = (dir / "p.html").string();
  write_page(s, page, 0);
  const std::string html = test::slurp(page);
  const std::string link = page_model(s.baked, page, 0).link;
  EXPECT_NE(html.find("\"link\":\"" + link + "\""), std::string::npos);
  EXPECT_EQ(html.find("\"glb\":"), std::string::npos);
  write_page(s, page, 1 << 20);
  EXPECT_NE(test::slurp(page).find("\"glb\":\"" + diag::base64(page_model(s.baked, page, 1 << 20).glb) + "\""), std::string::npos);
}

}  // namespace
}  // namespace pinnbake::bake
