// The bake's bookkeeping through the CLI: the JSON report (fields, analytic values, sha256 checked with
// sha256sum), the EXR diagnostics seen by `pinnbake diag --json`, determinism over --jobs and runs,
// --shard coverage, and the precedence of the settings sources (CLI > node extras > config globs >
// config defaults > built-in) with errors naming key and source.
#include <gtest/gtest.h>

#include <iterator>
#include <map>
#include <sstream>

#include "cli_util.h"

namespace pinnbake::test::cli {
namespace {

namespace td = pinnbake::testdata;

constexpr int kUsage = 1, kBadInput = 2;
constexpr int kMinExrSide = 64;  // rows (iterations) and columns (collocation times) of a node's waterfall

// What the demo's nodes must show, from testdata_motions.h alone. Spring's keys lie on a free spring, so
// the closed form answers it with its own frequency (to rounding: 1e-6 relative is far above float32 keys'
// effect and fails on any other omega). Bounce's keys are a damped spring's, each moved by hand by up to
// 8 cm: the network trains and the frequency and damping it learns stay near that spring's (within 10 % and
// a factor 2: a fit that ignored the physics, or learned nothing, lands outside). Sway's keys are the sum
// of two springs: the one frequency learned lies between theirs.
struct DemoNode {
  const char* name;
  int keys;
  const char* solver;
  double omega_lo, omega_hi;  // rad/s
  double zeta_lo, zeta_hi;    // damping ratio c / (2 m omega)
};
const DemoNode kDemo[] = {
    {td::demo_spring.name, td::demo_spring.keys.count, "closed-form", td::demo_spring.spring.omega * (1 - 1e-6),
     td::demo_spring.spring.omega * (1 + 1e-6), 0.0, 1e-3},
    {"Bounce", td::demo_bounce_keys.count, "trained", 0.9 * td::demo_bounce_spring.omega, 1.1 * td::demo_bounce_spring.omega,
     td::demo_bounce_spring.zeta / 2, td::demo_bounce_spring.zeta * 2},
    {"Sway", td::demo_sway_keys.count, "trained", td::demo_sway[0].omega, td::demo_sway[1].omega, 0.0, 0.2},
};

// demo.gltf baked once with default spring settings and --jobs 2, shared by the report, EXR and
// determinism tests.
class DemoBake : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir;
    // Not quiet: the summary table is checked against the report.
    result_ = new RunResult(pinnbake("bake --jobs 2 " + quote(testdata("demo.gltf").string()) + " -o " + quote(out().string())));
  }
  static void TearDownTestSuite() {
    delete result_;
    delete dir_;
    result_ = nullptr;
    dir_ = nullptr;
  }
  static fs::path out() { return *dir_ / "demo.glb"; }
  static fs::path exr() { return *dir_ / "demo.loss.exr"; }
  static fs::path report() { return *dir_ / "demo.report.json"; }
  void SetUp() override { ASSERT_EQ(result_->exit_code, 0) << result_->err; }

  static TempDir* dir_;
  static RunResult* result_;
};
TempDir* DemoBake::dir_ = nullptr;
RunResult* DemoBake::result_ = nullptr;

TEST_F(DemoBake, ReportSaysHowEachCurveWasMade) {
  const nlohmann::json rep = read_json(report());
  ASSERT_EQ(rep["files"].size(), 1u);
  const nlohmann::json& nodes = rep["files"][0]["nodes"];
  ASSERT_EQ(nodes.size(), std::size(kDemo));
  const Loaded in = load(testdata("demo.gltf"));
  for (size_t i = 0; i < std::size(kDemo); ++i) {
    const DemoNode& m = kDemo[i];
    const nlohmann::json& n = nodes[i];
    SCOPED_TRACE(m.name);
    for (const char* field : {"name", "node", "animation", "model", "solver", "mode", "keys", "holds", "max_key_miss",
                              "rms_key_miss", "max_deviation", "parameters", "iterations", "seconds", "status", "settings"})
      EXPECT_TRUE(n.contains(field)) << field;
    auto param = [&](const char* name) { return n["parameters"][name]["value"].get<double>(); };
    EXPECT_EQ(n["name"], m.name);
    EXPECT_EQ(n["node"].get<int>(), node_index(in, m.name));
    EXPECT_EQ(n["animation"], 0);
    EXPECT_EQ(n["model"], "spring");
    EXPECT_EQ(n["mode"], "exact");
    EXPECT_EQ(n["status"], "ok");  // every fit stops on its own, at its optimality test
    EXPECT_EQ(n["keys"].get<int>(), m.keys);
    EXPECT_EQ(n["holds"], 0);
    EXPECT_LE(n["rms_key_miss"].get<double>(), n["max_key_miss"].get<double>());
    EXPECT_LE(n["max_key_miss"].get<double>(), 1e-4);  // the built-in --key-tolerance
    EXPECT_EQ(n["solver"], m.solver);
    const bool trained = std::string(m.solver) == "trained";
    // The closed form runs no iteration; training does (variable projection: a linear solve and a few
    // Gauss-Newton steps in the physics).
    const int iterations = n["iterations"].value("varpro", 0) + n["iterations"]["lbfgs"].get<int>();
    EXPECT_EQ(iterations > 0, trained);
    EXPECT_LT(iterations, 100);
    // Every node has keys enough for the frequency and the damping (>= 5 per axis): the closed form
    // estimates them, training learns them.
    for (const char* p : {"omega", "stiffness", "damping"}) EXPECT_EQ(n["parameters"][p]["source"], trained ? "learned" : "estimated") << p;
    EXPECT_GE(param("omega"), m.omega_lo);
    EXPECT_LE(param("omega"), m.omega_hi);
    EXPECT_EQ(param("mass"), 1.0);  // built-in --mass
    // k = m omega^2 for the reported numbers themselves.
    EXPECT_NEAR(param("stiffness"), param("mass") * std::pow(param("omega"), 2), 1e-9 * param("stiffness"));
    const double zeta = param("damping") / (2 * param("mass") * param("omega"));
    EXPECT_GE(zeta, m.zeta_lo);
    EXPECT_LE(zeta, m.zeta_hi);
    // The baked curve stays near the keyed one (well inside --max-deviation's 0.75 of the extent).
    EXPECT_LT(n["max_deviation"]["fraction"].get<double>(), 0.75);
    EXPECT_TRUE(n["seconds"].is_number());
    EXPECT_GE(n["seconds"].get<double>(), 0.0);
    ASSERT_TRUE(n["settings"].is_object());
    EXPECT_EQ(n["settings"]["method"], "spring");
    EXPECT_EQ(std::stod(n["settings"]["fps"].get<std::string>()), 60.0);
  }
  // The totals count each status and add up to the nodes, in the file's totals and the run's.
  for (const nlohmann::json& totals : {rep["totals"], rep["files"][0]["totals"]}) {
    EXPECT_EQ(totals["nodes"], 3);
    EXPECT_EQ(totals["ok"], 3);
    for (const char* k : {"capped", "kept", "fell_back", "missed_keys"}) EXPECT_EQ(totals[k], 0) << k;
  }
}

// The baked keys are the input's own key values (exact keys), for the trained nodes too.
TEST_F(DemoBake, TrainedNodesMeetTheirKeys) {
  const Loaded baked = load(out());
  auto expect_keys = [&](const char* node, const td::Keys& keys, auto key) {
    SCOPED_TRACE(node);
    const gltf::Track* t = find_track(baked, node, gltf::Path::translation);
    ASSERT_NE(t, nullptr);
    for (int i = 0; i < keys.count; ++i) {
      const td::Vec3 want = key(i);
      EXPECT_LE(distance(gltf::evaluate(*t, keys.time(i)), vec(want)), 1e-6) << "key " << i;
    }
  };
  expect_keys("Bounce", td::demo_bounce_keys, [](int i) { return td::demo_bounce_key(i); });
  expect_keys("Sway", td::demo_sway_keys, [](int i) { return td::demo_sway_position(td::demo_sway_keys.time(i)); });
}

// The summary table on stderr gives each node's status as the report does, and the totals line counts them.
TEST_F(DemoBake, TableShowsCappedWhereTheReportDoes) {
  const nlohmann::json rep = read_json(report());
  std::map<std::string, int> count;
  for (const nlohmann::json& n : rep["files"][0]["nodes"]) {
    const std::string name = n["name"], status = n["status"];
    ++count[status];
    bool found = false;
    std::istringstream lines(result_->err);
    for (std::string line; std::getline(lines, line);) {
      std::istringstream words(line);
      std::vector<std::string> w{std::istream_iterator<std::string>(words), {}};
      if (w.size() < 12 || w[0] != name) continue;
      found = true;
      EXPECT_EQ(w[2], n["model"]) << line;
      EXPECT_EQ(w[3], n["solver"]) << line;
      EXPECT_EQ(w[10], status) << line;
    }
    EXPECT_TRUE(found) << name << " not in\n" << result_->err;
  }
  char totals[128];
  std::snprintf(totals, sizeof totals, "3 tracks: %d ok, %d capped, 0 kept, 0 missed keys, 0 fell back", count["ok"],
                count["capped"]);
  EXPECT_NE(result_->err.find(totals), std::string::npos) << result_->err;
}

TEST_F(DemoBake, ReportHashesAreTheFilesSha256) {
  const nlohmann::json f = read_json(report())["files"][0];
  EXPECT_EQ(f["input"]["path"], testdata("demo.gltf").string());
  EXPECT_EQ(f["input"]["sha256"], sha256sum(testdata("demo.gltf")));
  EXPECT_EQ(f["input"]["bytes"].get<std::uintmax_t>(), fs::file_size(testdata("demo.gltf")));
  EXPECT_EQ(f["output"]["path"], out().string());
  EXPECT_EQ(f["output"]["sha256"], sha256sum(out()));
  EXPECT_EQ(f["output"]["bytes"].get<std::uintmax_t>(), fs::file_size(out()));  // a .glb is one file
  EXPECT_EQ(f["diagnostics"], exr().string());
  expect_validator_clean(out(), testdata("demo.gltf"));
}

TEST_F(DemoBake, DiagJsonListsEveryBakedNodeWithAWaterfall) {
  const RunResult r = pinnbake("diag --json " + quote(exr().string()));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json d = nlohmann::json::parse(r.out);
  EXPECT_EQ(d["model"], "spring");
  EXPECT_EQ(d["input"], "demo.gltf");
  ASSERT_EQ(d["nodes"].size(), std::size(kDemo));
  const nlohmann::json rep = read_json(report())["files"][0]["nodes"];
  for (size_t i = 0; i < std::size(kDemo); ++i) {
    const nlohmann::json& n = d["nodes"][i];
    EXPECT_EQ(n["name"], kDemo[i].name);
    EXPECT_EQ(n["node"], rep[i]["node"]);
    EXPECT_EQ(n["layer"], rep[i]["layer"]);
    EXPECT_EQ(n["status"], rep[i]["status"]);  // the EXR header tells what the report does
    EXPECT_EQ(n["model"], rep[i]["model"]);
    EXPECT_EQ(n["solver"], rep[i]["solver"]);
    EXPECT_GE(n["rows"].get<int>(), kMinExrSide);
    EXPECT_GE(n["columns"].get<int>(), kMinExrSide);
  }
  // A file that is not an EXR is bad input, one line.
  const RunResult bad = pinnbake("diag --json " + quote(report().string()));
  EXPECT_EQ(bad.exit_code, 2) << bad.err;
  EXPECT_TRUE(one_line(bad.err)) << bad.err;
}

// Everything in the report but wall time and the paths of this run.
nlohmann::json reproducible(nlohmann::json j) {
  if (j.is_object()) {
    for (const char* k : {"seconds", "path", "files", "plot", "diagnostics", "report"}) j.erase(k);
    for (auto& [k, v] : j.items()) v = reproducible(v);
  } else if (j.is_array()) {
    for (auto& v : j) v = reproducible(v);
  }
  return j;
}

// Two of the demo's nodes train (ReportSaysHowEachCurveWasMade), so this covers the trainer's determinism,
// not only the closed form's; a fit that read a thread-dependent value would differ between --jobs 1 and 2.
TEST_F(DemoBake, JobsAndRepeatedRunsGiveIdenticalBytes) {
  int trained = 0;
  const nlohmann::json rep = read_json(report());
  for (const nlohmann::json& n : rep["files"][0]["nodes"]) trained += n["iterations"].value("varpro", 0) + n["iterations"]["lbfgs"].get<int>() > 0;
  ASSERT_GE(trained, 2);
  TempDir tmp;
  for (const char* jobs : {"1", "2"}) {
    SCOPED_TRACE(std::string("--jobs ") + jobs);
    const fs::path o = tmp / (std::string("jobs") + jobs + ".glb");
    const RunResult r = pinnbake("bake -q --jobs " + std::string(jobs) + " " + quote(testdata("demo.gltf").string()) +
                                 " -o " + quote(o.string()));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_TRUE(slurp(o) == slurp(out())) << "glb differs";
    EXPECT_TRUE(slurp(tmp / (std::string("jobs") + jobs + ".loss.exr")) == slurp(exr())) << "EXR differs";
    EXPECT_EQ(reproducible(read_json(tmp / (std::string("jobs") + jobs + ".report.json"))), reproducible(read_json(report())));
  }
}

TEST(Shard, SharesOfFiveInputsCoverEachExactlyOnce) {
  const std::vector<std::string> names = {"spring_linear.gltf", "spring_keys5.gltf", "spring_sparse.gltf",
                                          "spring_embedded.gltf", "demo.gltf"};
  TempDir tmp;
  for (int n = 1; n <= 4; ++n) {
    std::map<std::string, int> seen;
    for (int i = 0; i < n; ++i) {
      // Shares follow the sorted input list, not the command-line order: alternate the order.
      std::string args;
      for (size_t k = 0; k < names.size(); ++k)
        args += " " + quote(testdata(names[(i % 2) ? names.size() - 1 - k : k]).string());
      const fs::path dir = tmp / ("n" + std::to_string(n) + "_i" + std::to_string(i));
      const RunResult r = bake(args + " -o " + quote(dir.string() + "/") + " --method resample --no-diagnostics --shard " +
                               std::to_string(i) + "/" + std::to_string(n));
      ASSERT_EQ(r.exit_code, 0) << r.err;
      for (const std::string& f : files_in(dir))
        if (fs::path(f).extension() == ".gltf") {
          ++seen[f];
          if (n == 1) expect_validator_clean(dir / f, testdata(f));
        }
    }
    SCOPED_TRACE("N = " + std::to_string(n));
    ASSERT_EQ(seen.size(), names.size());
    for (const std::string& name : names) EXPECT_EQ(seen[name], 1) << name;
  }
}

// ---- settings precedence ------------------------------------------------------------------------

// demo.gltf + .bin in `dir`, with extras.pinnbake on node `node` (its name is kept).
fs::path demo_with_extras(const fs::path& dir, int node, const nlohmann::json& extras) {
  nlohmann::json j = read_json(testdata("demo.gltf"));
  j["nodes"][node]["extras"]["pinnbake"] = extras;
  fs::copy_file(testdata("demo.bin"), dir / "demo.bin");
  spit(dir / "demo.gltf", j.dump(1));
  return dir / "demo.gltf";
}

double setting(const nlohmann::json& node, const char* key) { return std::stod(node["settings"][key].get<std::string>()); }

TEST(Config, PrecedenceCliOverExtrasOverGlobsOverDefaultsOverBuiltIn) {
  TempDir tmp;
  const fs::path in = demo_with_extras(tmp.path, 1, {{"fps", 30}, {"tolerance", 0.001}});  // node 1 = Spring
  // Globs apply in file order, later wins: "*" after "B*" gives Bounce seed 8, "Sw*" after "*" Sway seed 10.
  spit(tmp / "config.json", R"({
    "defaults": {"fps": 24, "key-tolerance": 0.006, "tolerance": 0.003, "w-keys": 0.2},
    "nodes": {
      "S*": {"fps": 25, "key-tolerance": 0.005},
      "B*": {"seed": 9},
      "*":  {"seed": 8},
      "Sw*": {"fps": 26, "seed": 10}
    }
  })");
  const fs::path out = tmp / "out.glb";
  const RunResult r = bake(quote(in.string()) + " -o " + quote(out.string()) + " --method resample --config " +
                           quote((tmp / "config.json").string()) + " --tolerance 0.002");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json nodes = read_json(tmp / "out.report.json")["files"][0]["nodes"];
  ASSERT_EQ(nodes.size(), 3u);
  struct Want {
    const char* name;
    double fps, tolerance, key_tolerance, seed;
    int samples;  // frames k/fps over the key range plus the key times that are not frames (hand-counted)
  };
  const Want want[] = {
      {"Spring", 30, 0.002, 0.005, 8, 93},   // extras fps; glob key-tolerance; 91 frames over [0, 3] + keys 0.75, 2.25
      {"Bounce", 24, 0.002, 0.006, 8, 121},  // defaults fps; 121 frames over [0, 5], every key (k 5/8 s) a frame
      {"Sway", 26, 0.002, 0.005, 10, 113},   // 105 frames over [0, 4] + the 8 keys i/3 s, i not a multiple of 3
  };
  const Loaded baked = load(out);
  for (size_t i = 0; i < 3; ++i) {
    SCOPED_TRACE(want[i].name);
    EXPECT_EQ(nodes[i]["name"], want[i].name);
    EXPECT_EQ(setting(nodes[i], "fps"), want[i].fps);
    EXPECT_EQ(setting(nodes[i], "tolerance"), want[i].tolerance);  // CLI beats Spring's extras and the defaults
    EXPECT_EQ(setting(nodes[i], "key-tolerance"), want[i].key_tolerance);
    EXPECT_EQ(setting(nodes[i], "seed"), want[i].seed);
    EXPECT_EQ(setting(nodes[i], "w-keys"), 0.2);          // config defaults
    EXPECT_EQ(setting(nodes[i], "lbfgs-history"), 20.0);  // built-in
    EXPECT_EQ(nodes[i]["samples"].get<int>(), want[i].samples);
    const gltf::Track* t = find_track(baked, want[i].name, gltf::Path::translation);
    ASSERT_NE(t, nullptr);
    EXPECT_EQ(t->key_count(), want[i].samples);
  }
  expect_validator_clean(out, testdata("demo.gltf"));
}

struct BadConfig {
  std::string name;
  std::string config;      // config.json text ("" none)
  nlohmann::json extras;   // Spring's extras.pinnbake (null none)
  std::vector<std::string> mentions;
};
// ctest shows the parameter: its name, not a byte dump.
void PrintTo(const BadConfig& c, std::ostream* os) { *os << c.name; }

class BadConfigTest : public ::testing::TestWithParam<BadConfig> {};

// Config and command line are usage (exit 1); what the input's extras get wrong is bad input (exit 2).
TEST_P(BadConfigTest, ExitsOneOrTwoNamingKeyAndSource) {
  const BadConfig& c = GetParam();
  TempDir tmp;
  const fs::path in = c.extras.is_null() ? testdata("demo.gltf") : demo_with_extras(tmp.path, 1, c.extras);
  std::string args = quote(in.string()) + " -o " + quote((tmp / "out.glb").string()) + " --method resample";
  if (!c.config.empty()) {
    spit(tmp / "config.json", c.config);
    args += " --config " + quote((tmp / "config.json").string());
  }
  const RunResult r = bake(args);
  EXPECT_EQ(r.exit_code, c.extras.is_null() ? kUsage : kBadInput) << r.err;
  EXPECT_TRUE(one_line(r.err)) << r.err;
  for (const std::string& m : c.mentions) EXPECT_NE(r.err.find(m), std::string::npos) << "'" << m << "' not in: " << r.err;
  EXPECT_FALSE(fs::exists(tmp / "out.glb"));
}

INSTANTIATE_TEST_SUITE_P(
    Config, BadConfigTest,
    ::testing::Values(
        BadConfig{"UnknownDefaultsKey", R"({"defaults": {"fsp": 30}})", nullptr, {"config.json", "defaults", "fsp"}},
        BadConfig{"UnknownGlobKey", R"({"nodes": {"S*": {"stifness": 3}}})", nullptr, {"config.json", "nodes.S*", "stifness"}},
        // A typo in a glob that matches no node of this file is still an error.
        BadConfig{"UnknownKeyInUnmatchedGlob", R"({"nodes": {"Nobody": {"sed": 3}}})", nullptr, {"config.json", "Nobody", "sed"}},
        BadConfig{"BadDefaultsValue", R"({"defaults": {"fps": -1}})", nullptr, {"config.json", "defaults", "fps"}},
        BadConfig{"BadGlobValue", R"({"nodes": {"M*": {"keys": "maybe"}}})", nullptr, {"config.json", "nodes.M*", "keys"}},
        BadConfig{"UnknownTopLevelKey", R"({"default": {}})", nullptr, {"config.json", "default"}},
        BadConfig{"UnknownExtrasKey", "", {{"fsp", 30}}, {"demo.gltf", "nodes[1].extras.pinnbake", "fsp"}},
        BadConfig{"BadExtrasValue", "", {{"fps", "fast"}}, {"demo.gltf", "nodes[1].extras.pinnbake", "fps"}}),
    [](const ::testing::TestParamInfo<BadConfig>& i) { return i.param.name; });

}  // namespace
}  // namespace pinnbake::test::cli
