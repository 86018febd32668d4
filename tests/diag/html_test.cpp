#include "diag/html.h"

#include <gtest/gtest.h>

#include <map>

#include "core/fs.h"
#include "test_util.h"

namespace pinnbake::diag {
namespace {

using nlohmann::json;

std::size_t count(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (std::size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

// The text of the page's data element, as the browser's JSON.parse gets it.
json page_data(const std::string& page) {
  const std::string open = "<script type=\"application/json\" id=\"pinnbake-data\">";
  const auto a = page.find(open);
  const auto b = page.find("</script>", a);
  EXPECT_NE(a, std::string::npos);
  return json::parse(page.substr(a + open.size(), b - a - open.size()));
}

json node(const std::string& name, const std::string& status, double omega) {
  return {{"name", name}, {"node", 1}, {"path", "translation"}, {"model", "spring"}, {"status", status},
          {"keys", 4}, {"max_key_miss", 1.5e-8}, {"rms_residual", 0.25}, {"parameters", {{"omega", {{"value", omega}}}}},
          {"iterations", {{"adam", 300}, {"lbfgs", 45}}}, {"seconds", 0.125}, {"layer", "L"}};
}

// RFC 4648 section 10.
TEST(Base64, Rfc4648Vectors) {
  const std::map<std::string, std::string> vectors{{"", ""},         {"f", "Zg=="},         {"fo", "Zm8="},
                                                   {"foo", "Zm9v"},  {"foob", "Zm9vYg=="},  {"fooba", "Zm9vYmE="},
                                                   {"foobar", "Zm9vYmFy"}};
  for (const auto& [in, out] : vectors) EXPECT_EQ(base64(in), out) << in;
  EXPECT_EQ(base64(std::string("\xff\xfe\x00\x01", 4)), "//4AAQ==");  // the top of the alphabet, and NUL
}

TEST(HtmlPage, OneRowPerNodeStatusesColouredOmegaAndIterations) {
  Page p;
  p.title = "demo.glb";
  p.file = {{"input", {{"path", "demo.gltf"}}}, {"nodes", {node("Slow", "ok", 3.5), node("Fast", "missed-keys", 12.25)}}};
  const std::string page = html_page(p);
  const auto body = page.substr(page.find("<tbody>"), page.find("</tbody>") - page.find("<tbody>"));
  EXPECT_EQ(count(body, "<tr>"), 2u);
  EXPECT_NE(body.find("class=\"status s-ok\" data-v=\"ok\">ok</td>"), std::string::npos);
  EXPECT_NE(body.find("class=\"status s-missed-keys\""), std::string::npos);
  EXPECT_NE(body.find(">12.25</td>"), std::string::npos);  // omega
  EXPECT_NE(body.find(">345</td>"), std::string::npos);    // adam + lbfgs
  EXPECT_NE(body.find(">125.0</td>"), std::string::npos);  // ms
  EXPECT_NE(body.find(">1.5e-08</td>"), std::string::npos);
  EXPECT_EQ(count(page, "<article class=\"node\">"), 2u);
}

TEST(HtmlPage, EmbedsPlotsAndWaterfallsAsDataUris) {
  Page p;
  p.file = {{"nodes", {node("A", "ok", 1)}}};
  p.nodes = {{"<svg xmlns=\"http://www.w3.org/2000/svg\"/>", std::string("\x89PNG\r\n", 6)}};
  const std::string page = html_page(p);
  EXPECT_NE(page.find("data:image/svg+xml;base64," + base64(p.nodes[0].svg) + "\""), std::string::npos);
  EXPECT_NE(page.find("data:image/png;base64," + base64(p.nodes[0].png) + "\""), std::string::npos);
}

TEST(HtmlPage, MarkupInNamesCannotEscapeTheTableOrTheScript) {
  Page p;
  p.title = "</title><script>";
  p.file = {{"nodes", {node("</script><b>x", "ok", 1)}}};
  p.baked = {"</script><!--", "glb bytes", ""};
  const std::string page = html_page(p);
  EXPECT_EQ(count(page, "</script>"), 2u);  // the data element's and the program's own
  EXPECT_EQ(count(page, "<!--"), 0u);
  EXPECT_NE(page.find("&lt;/script&gt;&lt;b&gt;x"), std::string::npos);
  EXPECT_EQ(page_data(page)["baked"]["label"], "</script><!--");  // the same string after JSON.parse
}

TEST(HtmlPage, EmbeddedOrLinkedModel) {
  Page p;
  p.baked = {"baked.glb", std::string("glTF\x02\0\0\0", 8), ""};
  p.original = {"scene.gltf", "", "../in/scene.gltf"};
  const std::string page = html_page(p);
  const json data = page_data(page);
  EXPECT_EQ(data["baked"]["glb"], base64(p.baked.glb));
  EXPECT_FALSE(data["baked"].contains("link"));
  EXPECT_EQ(data["original"]["link"], "../in/scene.gltf");
  EXPECT_FALSE(data["original"].contains("glb"));
  EXPECT_NE(page.find("<a href=\"../in/scene.gltf\">"), std::string::npos);
  p.original = {};
  EXPECT_TRUE(page_data(html_page(p))["original"].is_null());
}

// The embedded modules are the npm package's files: gunzip (an independent inflater) gives them back.
TEST(ThreeModules, AreTheNpmPackagesFilesGzipped) {
  PINNBAKE_SKIP_UNLESS(!three_modules().empty(), "built without the npm package three (cmake/setup.sh, re-run cmake)");
  const std::map<std::string, std::string> files{{"three.core.js", "build/three.core.js"},
                                                 {"three.module.js", "build/three.module.js"},
                                                 {"GLTFLoader.js", "examples/jsm/loaders/GLTFLoader.js"},
                                                 {"BufferGeometryUtils.js", "examples/jsm/utils/BufferGeometryUtils.js"},
                                                 {"SkeletonUtils.js", "examples/jsm/utils/SkeletonUtils.js"},
                                                 {"OrbitControls.js", "examples/jsm/controls/OrbitControls.js"}};
  ASSERT_EQ(three_modules().size(), files.size());
  const std::filesystem::path three = std::filesystem::path(PINNBAKE_JS_DIR) / "node_modules" / "three";
  test::TempDir dir;
  for (const EmbeddedModule& m : three_modules()) {
    ASSERT_TRUE(files.count(m.name)) << m.name;
    ASSERT_GE(m.size, 2u);
    EXPECT_EQ(m.gz[0], 0x1f);
    EXPECT_EQ(m.gz[1], 0x8b);
    const auto gz = dir / (std::string(m.name) + ".gz");
    write_file_atomic(gz.string(), std::string(reinterpret_cast<const char*>(m.gz), m.size));
    const test::RunResult r = test::run("gzip -dc " + test::quote(gz.string()));
    EXPECT_EQ(r.exit_code, 0);
    EXPECT_TRUE(r.out == test::slurp(three / files.at(m.name))) << m.name << " differs from the npm package's file";
  }
  const json data = page_data(html_page(Page{}));
  EXPECT_EQ(data["modules"].size(), files.size());
  EXPECT_NE(std::string(kThreeVersion), "");
}

}  // namespace
}  // namespace pinnbake::diag
