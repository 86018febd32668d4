#include "diag/html.h"

#include <gtest/gtest.h>

#include <cctype>
#include <cfloat>
#include <map>

#include "core/fs.h"
#include "diag/report_fields.h"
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
          {"keys", 4}, {"max_key_miss", 1.5e-8}, {"rms_residual", 0.25}, {"parameters", {{"omega", {{"value", omega}, {"unit", "rad/s"}, {"source", "learned"}}}}},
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

TEST(HtmlPage, OneRowPerNodeStatusesColouredParametersAndIterations) {
  Page p;
  p.title = "demo.glb";
  json trained = node("Fast", "missed-keys", 12.25);
  trained["iterations"] = {{"adam", 0}, {"lbfgs", 0}, {"varpro", 7}, {"evaluations", 40}};
  trained["stop"] = "optimality";
  p.file = {{"input", {{"path", "demo.gltf"}}}, {"nodes", {node("Slow", "ok", 3.5), trained}}};
  const std::string page = html_page(p);
  const auto body = page.substr(page.find("<tbody>"), page.find("</tbody>") - page.find("<tbody>"));
  EXPECT_EQ(count(body, "<tr data-row="), 2u);
  EXPECT_NE(body.find("class=\"status s-ok\" data-v=\"ok\">ok</td>"), std::string::npos);
  EXPECT_NE(body.find("class=\"status s-missed-keys\""), std::string::npos);
  EXPECT_NE(body.find(">omega=12.25 rad/s (learned)</td>"), std::string::npos);
  EXPECT_NE(body.find(">345</td>"), std::string::npos);    // adam + lbfgs
  EXPECT_NE(body.find(">7</td>"), std::string::npos);      // variable projection's
  EXPECT_NE(body.find("data-v=\"optimality\">optimality</td>"), std::string::npos);
  EXPECT_EQ(count(body, "data-v=\"-\">-</td>"), 3u);  // both rows' solver (none given) and Slow's stop (none)
  EXPECT_NE(body.find(">125.0</td>"), std::string::npos);  // ms
  EXPECT_NE(body.find(">1.5e-08</td>"), std::string::npos);
  EXPECT_EQ(count(page, "<article class=\"node\" id=\"row-"), 2u);
  EXPECT_EQ(count(page, "<canvas class=\"plot\""), 2u);
}

// The table says per track how it was solved, how far it strays from the original and which physics was
// not simply given; the header does not count kept tracks as baked.
TEST(HtmlPage, SolverDeviationAndParametersNotGiven) {
  json a = node("Top", "ok", 2);
  a["solver"] = "trained";
  a["max_deviation"] = {{"value", 0.125}, {"unit", "deg"}, {"extent", 10}, {"fraction", 0.0125}};
  a["parameters"] = {{"omega", {{"value", 2.5}, {"unit", "rad/s"}, {"source", "learned"}}},
                     {"zeta", {{"value", 0.25}, {"unit", ""}, {"source", "held"}, {"why", "too few keys"}}},
                     {"mass", {{"value", 1}, {"unit", "kg"}, {"source", "given"}}}};
  json b = node("", "kept", 1);
  b["node"] = 7;
  b["parameters"] = nullptr;
  Page p;
  p.file = {{"nodes", {a, b}}};
  const std::string page = html_page(p);
  const auto body = page.substr(page.find("<tbody>"), page.find("</tbody>") - page.find("<tbody>"));
  EXPECT_NE(body.find(">trained</td>"), std::string::npos);
  EXPECT_NE(body.find(">0.125 deg (1.25 %)</td>"), std::string::npos);
  EXPECT_NE(body.find(">omega=2.5 rad/s (learned), zeta=0.25 (held)</td>"), std::string::npos);
  EXPECT_NE(body.find("title=\"zeta: too few keys\""), std::string::npos);
  EXPECT_EQ(body.find("mass="), std::string::npos);
  EXPECT_NE(body.find(">#7</td>"), std::string::npos);  // unnamed: #index, in the table and the plots' data
  EXPECT_EQ(page_data(page)["tracks"][1]["label"], "#7");
  EXPECT_EQ(page_data(page)["tracks"][0]["label"], "Top");
  EXPECT_NE(page.find("2 tracks: 1 baked, 1 kept as keyed"), std::string::npos);
}

// The losses go into the page's data, a canvas per track draws them; no images are embedded per node.
TEST(HtmlPage, LossesAreDataForTheCanvasNotImages) {
  Page p;
  p.file = {{"nodes", {node("A", "ok", 1), node("B", "kept", 1)}}};
  p.nodes = {{json{{"terms", json::array({json::object(), json::object()})}, {"chain", json::array()}}}, {}};
  const std::string page = html_page(p);
  EXPECT_EQ(count(page, "<canvas class=\"losses\" data-row=\"0\" width=\"600\" height=\"" + std::to_string(3 * 190 + 24) + "\">"), 1u);
  EXPECT_EQ(count(page, "<canvas class=\"losses\""), 1u);  // B has none
  EXPECT_EQ(page_data(page)["tracks"][0]["losses"]["terms"].size(), 2u);
  EXPECT_TRUE(page_data(page)["tracks"][1]["losses"].is_null());
  EXPECT_EQ(page.find("data:image/"), std::string::npos);
}

// A fit solved in closed form trained nothing: its loss canvas is a one-line note saying so with the final
// loss (the script draws data-note), not panels of one row repeated; a trained fit keeps its panels.
TEST(HtmlPage, ClosedFormFitsLossesAreANote) {
  json closed = node("Spring", "ok", 2), trained = node("Bounce", "ok", 2);
  closed["solver"] = "closed-form";
  closed["final_loss"] = {{"momentum", 2.5e-8}, {"keys", 0}};
  trained["solver"] = "trained";
  Page p;
  p.file = {{"nodes", {closed, trained}}};
  const json losses{{"terms", json::array({json::object(), json::object()})}, {"chain", json::array()}};
  p.nodes = {{losses}, {losses}};
  const std::string page = html_page(p);
  EXPECT_EQ(count(page, "<canvas class=\"losses closed-form\" data-row=\"0\" width=\"600\" height=\"40\" "
                        "data-note=\"closed form: no training; final loss keys 0, momentum 2.5e-08\""),
            1u) << page.substr(page.find("<article"), 2000);
  EXPECT_EQ(count(page, "<canvas class=\"losses\" data-row=\"1\" width=\"600\" height=\"" + std::to_string(3 * 190 + 24) + "\">"), 1u);
  EXPECT_EQ(count(page, "closed form: no training"), 2u);  // the note and its aria-label; none for the trained fit
  EXPECT_NE(page.find("canvas.dataset.note"), std::string::npos);  // the script draws the note
}

// The report's field names are defined once (diag/report_fields.h): the page's data gives the script the
// names its rows are keyed by (data.fields), each row holds the report's value under that name, and the
// script reads a row's report fields only through them (row[F.node], never row.node), naming no field the
// data does not give. A script that spelled a field itself fails the last loop.
TEST(HtmlPage, ScriptReadsTheReportsFieldsByTheNamesThePageGives) {
  json n = node("Top", "ok", 2);
  n["animation"] = 3;
  n["solver"] = "trained";
  Page p;
  p.file = {{"nodes", {n}}};
  const std::string page = html_page(p);
  const json data = page_data(page);
  const json& row = data["tracks"][0];
  ASSERT_TRUE(data["fields"].is_object());
  EXPECT_EQ(data["fields"].size(), std::size(field::kPageFields));
  for (const char* f : field::kPageFields) {
    EXPECT_EQ(data["fields"][f], f);
    EXPECT_EQ(row[f], n.contains(f) ? n[f] : json()) << f;
  }
  EXPECT_EQ(row[field::kNode], 1);
  EXPECT_EQ(row[field::kAnimation], 3);
  const auto a = page.find("<script type=\"module\">");
  ASSERT_NE(a, std::string::npos);
  const std::string script = page.substr(a, page.find("</script>", a) - a);
  for (const char* f : field::kPageFields)
    for (const std::string& direct : {std::string("row.") + f, std::string("]?.") + f + " "})
      EXPECT_EQ(script.find(direct), std::string::npos) << direct;
  for (std::size_t at = script.find("F."); at != std::string::npos; at = script.find("F.", at + 1)) {
    if (at > 0 && (std::isalnum(static_cast<unsigned char>(script[at - 1])) || script[at - 1] == '_')) continue;  // not F
    std::size_t end = at + 2;
    while (end < script.size() && (std::isalnum(static_cast<unsigned char>(script[end])) || script[end] == '_')) ++end;
    const std::string name = script.substr(at + 2, end - at - 2);
    EXPECT_TRUE(data["fields"].contains(name)) << "the script reads F." << name << ", which the page does not give";
  }
}

// One byte per cell on whole decades, at least 6 of them: 1e-3 and 1e-1 in a [1e-7, 1e-1] scale; zero is
// 0 and a clamped non-finite value 255; the planes inflate (zlib) to terms then chain terms.
TEST(LossesJson, QuantisesOnWholeDecadesAndCompresses) {
  LayerLosses l;
  l.rows = 1;
  l.columns = 4;
  l.iterations = {0};
  l.times = {0, 0.5, 1, 1.5};
  l.terms = {{"keys", {1e-3f, 1e-1f, 0.f, FLT_MAX}, {0.25f}}};
  l.u = {0};
  l.chain_terms = {{"tu.x", {1.f, 10.f, 100.f, 1000.f}, {}}};
  const json j = losses_json(l);
  EXPECT_EQ(j["terms"][0]["lo"], -7);
  EXPECT_EQ(j["terms"][0]["hi"], -1);
  EXPECT_EQ(j["terms"][0]["history"], json::array({0.25}));
  EXPECT_EQ(j["chain"][0]["lo"], -3);  // 0..3 decades widened to 6 below the top
  EXPECT_EQ(j["chain"][0]["hi"], 3);
  // Inflated by python's zlib (an independent inflater).
  const test::RunResult r = test::run("python3 -c \"import sys,zlib,base64;sys.stdout.write(zlib.decompress(base64.b64decode(sys.argv[1])).hex())\" " +
                                      test::quote(j["z"].get<std::string>()));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  // keys: 1 + 253 * 4/6 = 170 (0xaa), 1 + 253 = 254 (0xfe), 0, 255; chain: 1 + 253 * {3,4,5,6}/6 rounded.
  EXPECT_EQ(r.out, "aafe00ff80aad4fe");
  // One scale for all terms: beside a term reaching 1e2, keys at rounding level sit at the bottom.
  l.terms.push_back({"momentum", {1e2f, 1e1f, 1e1f, 1e1f}, {}});
  l.terms[0].waterfall = {1e-30f, 1e-31f, 0.f, 0.f};
  const json shared = losses_json(l);
  EXPECT_EQ(shared["terms"][0]["hi"], 2);
  EXPECT_EQ(shared["terms"][0]["lo"], -14);
  EXPECT_EQ(shared["terms"][1]["lo"], -14);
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
