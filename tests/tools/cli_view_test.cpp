// `bake --html` and `pinnbake view` through the CLI: the page is written with one table row and one
// waterfall per baked node, embeds both glTFs under the limit and links them over it, and bad input to
// `view` is one line naming the file with exit 2. The page in a browser: tests/js/page.test.mjs.
#include <gtest/gtest.h>

#include "cli_util.h"
#include "diag/html.h"

namespace pinnbake::test::cli {
namespace {

constexpr int kUsage = 1, kBadInput = 2;
constexpr std::size_t kMaxDemoPage = 2 * 1024 * 1024;  // bytes: the acceptance bound for the demo's page

std::size_t count(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (std::size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}
std::size_t table_rows(const std::string& page) {
  const auto a = page.find("<tbody>"), b = page.find("</tbody>");
  return a == std::string::npos ? 0 : count(page.substr(a, b - a), "<tr ");
}

class ViewTest : public ::testing::Test {
 protected:
  void SetUp() override {
    PINNBAKE_SKIP_UNLESS(!diag::three_modules().empty(), "built without three.js (cmake/setup.sh, re-run cmake)");
  }
  TempDir dir;
};

TEST_F(ViewTest, BakeHtmlWritesOnePageUnderTwoMegabytes) {
  const RunResult r = pinnbake("bake --jobs 2 " + quote(testdata("demo.gltf").string()) + " -o " + quote((dir / "demo.glb").string()) +
                               " --html " + quote((dir / "demo.html").string()));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("wrote " + (dir / "demo.html").string()), std::string::npos) << r.err;
  const std::string page = slurp(dir / "demo.html");
  EXPECT_GT(page.size(), 0u);
  EXPECT_LT(page.size(), kMaxDemoPage);
  const nlohmann::json report = read_json(dir / "demo.report.json");
  EXPECT_EQ(table_rows(page), report["files"][0]["nodes"].size());
  EXPECT_EQ(count(page, "<canvas class=\"losses\""), 2u);   // a waterfall per trained spring (Bounce, Sway)
  EXPECT_EQ(count(page, "<canvas class=\"losses closed-form\""), 1u);  // Spring, solved in closed form: a note
  EXPECT_EQ(count(page, "<canvas class=\"plot\""), 3u);     // a plot per node, drawn by the page
  EXPECT_EQ(count(page, "data:image/"), 0u);                  // no image embedded per node
  EXPECT_EQ(count(page, "\"glb\":\""), 2u);                    // original and baked embedded
  EXPECT_FALSE(fs::exists(dir / "plots"));
}

TEST_F(ViewTest, ViewOfAnExistingBakeMatchesTheReportAndLinksOverTheLimit) {
  ASSERT_EQ(bake(quote(testdata("demo.gltf").string()) + " -o " + quote((dir / "demo.glb").string()) + " --plots " +
                 quote((dir / "plots").string())).exit_code, 0);
  const RunResult r = pinnbake("view " + quote((dir / "demo.glb").string()) + " -o " + quote((dir / "page/demo.html").string()));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string page = slurp(dir / "page/demo.html");
  EXPECT_EQ(table_rows(page), 3u);
  EXPECT_EQ(count(page, "<canvas class=\"losses"), 3u);  // the EXR the report names
  EXPECT_EQ(count(page, "<canvas class=\"losses closed-form\""), 1u);  // Spring: a note, no training to draw
  EXPECT_EQ(count(page, "<canvas class=\"plot\""), 3u);
  EXPECT_EQ(count(page, "\"glb\":\""), 2u);                   // the original: the report's input
  const RunResult linked = pinnbake("view " + quote((dir / "demo.glb").string()) + " --html-embed-bytes 0 -o " +
                                    quote((dir / "page/linked.html").string()));
  ASSERT_EQ(linked.exit_code, 0) << linked.err;
  const std::string l = slurp(dir / "page/linked.html");
  EXPECT_EQ(count(l, "\"glb\":\""), 0u);
  // The bake lies outside the page's folder: its GLB form is copied beside the page and linked there, as
  // is the original's (testdata/demo.gltf and its .bin as one GLB); the bake itself is untouched.
  EXPECT_NE(l.find("\"link\":\"linked.baked.glb\""), std::string::npos);
  EXPECT_NE(l.find("\"link\":\"linked.original.glb\""), std::string::npos);
  EXPECT_EQ(slurp(dir / "page/linked.baked.glb"), slurp(dir / "demo.glb"));
  EXPECT_EQ(slurp(dir / "page/linked.original.glb").substr(0, 4), "glTF");
  EXPECT_EQ(pinnbake("view " + quote((dir / "demo.glb").string()) + " --html-embed-bytes -1 -o x.html").exit_code, kUsage);
}

TEST_F(ViewTest, BadInputIsOneLineNamingTheFileExitTwo) {
  const std::string missing = (dir / "missing.glb").string();
  RunResult r = pinnbake("view " + quote(missing) + " -o " + quote((dir / "p.html").string()));
  EXPECT_EQ(r.exit_code, kBadInput);
  EXPECT_TRUE(one_line(r.err)) << r.err;
  EXPECT_NE(r.err.find(missing), std::string::npos) << r.err;
  spit(dir / "junk.glb", "this is not glTF");
  r = pinnbake("view " + quote((dir / "junk.glb").string()) + " -o " + quote((dir / "p.html").string()));
  EXPECT_EQ(r.exit_code, kBadInput);
  EXPECT_TRUE(one_line(r.err)) << r.err;
  EXPECT_NE(r.err.find("junk.glb"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "p.html"));
  EXPECT_EQ(pinnbake("view " + quote(missing)).exit_code, kUsage);  // no -o
}

TEST_F(ViewTest, HtmlWithSeveralInputsIsAUsageError) {
  const RunResult r = bake(quote(testdata("demo.gltf").string()) + " " + quote(testdata("spring_linear.gltf").string()) + " -o " +
                           quote((dir / "out/").string()) + " --html " + quote((dir / "p.html").string()));
  EXPECT_EQ(r.exit_code, kUsage);
  EXPECT_TRUE(one_line(r.err)) << r.err;
  EXPECT_NE(r.err.find("--html"), std::string::npos);
}

}  // namespace
}  // namespace pinnbake::test::cli
