// `pinnbake explore`: the --quick study as CI runs it, over its 3 default seeds, on the network alone (the
// thesis's findings are about training the network; on the bake's path appendix A's physical keys are
// answered in closed form, whatever the points), at 300 L-BFGS iterations. The CSV the CLI wrote is read back
// with this file's own CSV reader and checked for its structure and for the facts that must hold:
// exact keys miss no key by more than 1e-9 of the scene scale in any run (key velocities: of the speed
// scale, velocity-only keys included), and 100 collocation points beat 10 on appendix A's physical keys
// in both key modes. Then: a rerun reuses every row (resume),
// another --jobs gives the same rows and figures, bad options are exit 1, and node mode ranks settings.
#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <set>

#include "cli_util.h"

namespace pinnbake::test::cli {
namespace {

using Table = std::vector<std::map<std::string, std::string>>;

const std::string kQuick = "explore --quick --network-alone --iterations 300 ";

// RFC 4180: quoted fields may hold commas, quotes ("") and newlines.
Table read_csv(const std::string& text, std::vector<std::string>* header) {
  std::vector<std::vector<std::string>> recs(1);
  std::string field;
  bool quoted = false;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (quoted) {
      if (c == '"' && i + 1 < text.size() && text[i + 1] == '"') field += '"', ++i;
      else if (c == '"') quoted = false;
      else field += c;
    } else if (c == '"') {
      quoted = true;
    } else if (c == ',') {
      recs.back().push_back(field), field.clear();
    } else if (c == '\n') {
      recs.back().push_back(field), field.clear();
      recs.emplace_back();
    } else {
      field += c;
    }
  }
  if (recs.back().empty()) recs.pop_back();
  *header = recs.front();
  Table t;
  for (std::size_t r = 1; r < recs.size(); ++r) {
    EXPECT_EQ(recs[r].size(), header->size()) << "row " << r;
    std::map<std::string, std::string> row;
    for (std::size_t i = 0; i < header->size() && i < recs[r].size(); ++i) row[(*header)[i]] = recs[r][i];
    t.push_back(row);
  }
  return t;
}

double number(const std::map<std::string, std::string>& row, const std::string& col) {
  const std::string& s = row.at(col);
  return s.empty() ? NAN : std::stod(s);
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n == 0 ? NAN : n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

bool fitted(const std::map<std::string, std::string>& r) { return r.at("status") == "ok" || r.at("status") == "capped"; }

class ExploreQuick : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir;
    run_ = new RunResult(pinnbake(kQuick + "--jobs 2 -o " + quote((dir_->path / "q").string())));
  }
  static void TearDownTestSuite() {
    delete run_;
    delete dir_;
  }
  void SetUp() override { ASSERT_EQ(run_->exit_code, 0) << run_->err; }
  static fs::path out(const std::string& name) { return dir_->path / "q" / name; }
  static TempDir* dir_;
  static RunResult* run_;
};
TempDir* ExploreQuick::dir_ = nullptr;
RunResult* ExploreQuick::run_ = nullptr;

TEST_F(ExploreQuick, CsvHasEverySettingAndMetricPerRun) {
  std::vector<std::string> header;
  const Table t = read_csv(slurp(out("runs.csv")), &header);
  for (const char* c : {"id", "study", "keys", "w_m", "w_e", "w_b", "collocation", "key_type", "placement", "realism",
                        "learn_stiffness", "baseline", "base_seed", "seed", "points", "scale", "max_error", "rms_error",
                        "max_key_miss", "omega", "iterations", "seconds", "status"})
    EXPECT_NE(std::find(header.begin(), header.end(), c), header.end()) << c;
  ASSERT_GE(t.size(), 3 * 24u);
  EXPECT_LE(t.size(), 3 * 60u);
  std::map<std::string, int> per_seed;
  for (const auto& r : t) {
    ++per_seed[r.at("base_seed")];
    EXPECT_EQ(r.at("baseline"), "off") << r.at("id");  // --network-alone
  }
  EXPECT_EQ(per_seed.size(), 3u);
  EXPECT_EQ(per_seed["1"], per_seed["2"]);
  EXPECT_EQ(per_seed["1"], per_seed["3"]);
  EXPECT_NE(std::find(header.begin(), header.end(), "max_velocity_miss"), header.end());
  std::set<std::string> ids, studies, modes;
  for (const auto& r : t) {
    EXPECT_TRUE(ids.insert(r.at("id")).second) << r.at("id");
    studies.insert(r.at("study"));
    modes.insert(r.at("keys"));
    const std::string& s = r.at("status");
    EXPECT_TRUE(s == "ok" || s == "capped" || s == "undefined" || s == "diverged" || s == "dense-keys") << s;
    if (fitted(r)) {
      for (const char* c : {"max_error", "rms_error", "omega", "scale", "velocity_scale"}) EXPECT_TRUE(std::isfinite(number(r, c))) << c << " " << r.at("id");
      // A miss over no keys is empty, not 0: velocity-only keys have no position miss, position keys no velocity miss.
      const std::string& type = r.at("key_type");
      if (r.at("study") == "grid") {
        EXPECT_EQ(std::isfinite(number(r, "max_key_miss")), type != "velocity") << r.at("id");
        EXPECT_EQ(std::isfinite(number(r, "max_velocity_miss")), type != "position") << r.at("id");
      }
    }
    // Weight 0 on the keys with soft keys, or on both physics terms, leaves the fit undefined: recorded, not run.
    if (r.at("keys") == "soft" && r.at("w_b") == "0") {
      EXPECT_EQ(s, "undefined");
    }
  }
  EXPECT_EQ(studies, (std::set<std::string>{"weights", "grid"}));
  EXPECT_EQ(modes, (std::set<std::string>{"exact", "soft"}));
  const nlohmann::json j = read_json(out("runs.json"));
  EXPECT_EQ(j["runs"].size(), t.size());
  for (const char* f : {"FINDINGS.md", "weights-rms-error.svg", "grid-exact-position-key-miss.svg", "trajectory-weights-thesis.svg"})
    EXPECT_TRUE(fs::exists(out(f))) << f;
}

TEST_F(ExploreQuick, ExactKeysAreNeverMissed) {
  std::vector<std::string> header;
  int exact = 0;
  for (const auto& r : read_csv(slurp(out("runs.csv")), &header))
    if (r.at("keys") == "exact" && fitted(r) && r.at("key_type") != "velocity") {  // velocity-only: no position to miss
      ++exact;
      EXPECT_LE(number(r, "max_key_miss"), 1e-9 * number(r, "scale")) << r.at("id");
    }
  EXPECT_GE(exact, 8);
}

// Study 2's velocity key type (velocity-only keys) runs for real in both key modes, and exact mode hits
// every key velocity: the correction sets f'(t_k) = N'(t_k) + (v_k - N'(t_k)), so the miss is rounding
// of the network's and the key's slopes (unit problem, then times S / T), a few 1e-16 of the speed scale;
// 1e-9 leaves the same seven decades of headroom as the position check.
TEST_F(ExploreQuick, VelocityKeysRunAndExactHitsEveryKeyVelocity) {
  std::vector<std::string> header;
  std::map<std::string, int> fitted_velocity;  // key mode -> fitted velocity-only runs
  int exact_velocity_keys = 0;
  for (const auto& r : read_csv(slurp(out("runs.csv")), &header)) {
    if (r.at("study") != "grid") continue;
    if (r.at("key_type") == "velocity") {
      EXPECT_TRUE(fitted(r) || r.at("status") == "diverged") << r.at("id") << " " << r.at("status");
      if (fitted(r)) ++fitted_velocity[r.at("keys")];
    }
    if (r.at("keys") == "exact" && r.at("key_type") != "position" && fitted(r)) {
      ++exact_velocity_keys;
      EXPECT_LE(number(r, "max_velocity_miss"), 1e-9 * number(r, "velocity_scale")) << r.at("id");
    }
  }
  EXPECT_GE(fitted_velocity["soft"], 4);
  EXPECT_GE(fitted_velocity["exact"], 4);
  EXPECT_GE(exact_velocity_keys, 12);
  const std::string findings = slurp(out("FINDINGS.md"));
  EXPECT_EQ(findings.find("n/a: a pinnbake key"), std::string::npos);
  EXPECT_NE(findings.find("| exact | velocity |"), std::string::npos) << findings;
}

// Appendix A's physical keys with enough key values to pin omega (3 per coordinate) and where the point
// counts differ (pinnbake raises points to 8 per key interval): median RMS error vs the analytic path.
TEST_F(ExploreQuick, HundredPointsBeatTenOnAppendixA) {
  std::vector<std::string> header;
  std::map<std::string, std::vector<double>> err;  // "mode points" -> RMS errors
  for (const auto& r : read_csv(slurp(out("runs.csv")), &header)) {
    if (r.at("study") != "grid" || r.at("realism") != "physical" || !fitted(r)) continue;
    const double keys = number(r, "key_count");
    if (keys * (r.at("key_type") == "both" ? 2 : 1) < 3 || 8 * (keys - 1) + 1 >= 100) continue;
    err[r.at("keys") + " " + r.at("collocation")].push_back(number(r, "rms_error"));
  }
  for (const std::string mode : {"soft", "exact"}) {
    ASSERT_FALSE(err[mode + " 10"].empty()) << mode;
    ASSERT_FALSE(err[mode + " 100"].empty()) << mode;
    EXPECT_LT(median(err[mode + " 100"]), median(err[mode + " 10"])) << mode;
  }
  const std::string findings = slurp(out("FINDINGS.md"));
  EXPECT_NE(findings.find("## 2. 10 collocation points"), std::string::npos);
  EXPECT_NE(findings.find("**Exact: keys are hit**: holds"), std::string::npos) << findings;
  EXPECT_NE(findings.find("Path: the network alone"), std::string::npos) << findings;
  EXPECT_NE(findings.find("Over 3 seeds (1, 2, 3)"), std::string::npos) << findings;
}

// A rerun finds every run in runs.csv and fits nothing; every file comes out byte-identical (the
// findings and figures are made from the CSV's numbers then, which read back exactly).
TEST_F(ExploreQuick, RerunReusesEveryRow) {
  std::map<std::string, std::string> before;
  for (const auto& e : fs::directory_iterator(out(""))) before[e.path().filename().string()] = slurp(e.path());
  const RunResult again = pinnbake(kQuick + "--jobs 2 -o " + quote(out("").string()));
  ASSERT_EQ(again.exit_code, 0) << again.err;
  EXPECT_NE(again.err.find(" 0 runs fitted, "), std::string::npos) << again.err;
  EXPECT_GE(before.size(), 10u);
  for (const auto& [name, bytes] : before) EXPECT_EQ(slurp(out(name)), bytes) << name;
}

// One job instead of two: the same rows (seconds aside) and the same figure bytes.
TEST_F(ExploreQuick, SameRowsWhateverTheJobs) {
  const fs::path other = dir_->path / "one";
  const RunResult r = pinnbake(kQuick + "--study weights --jobs 1 -o " + quote(other.string()));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::vector<std::string> header;
  std::map<std::string, std::map<std::string, std::string>> two;
  for (auto row : read_csv(slurp(out("runs.csv")), &header)) {
    row.erase("seconds");
    two[row.at("id")] = row;
  }
  const Table one = read_csv(slurp(other / "runs.csv"), &header);
  ASSERT_FALSE(one.empty());
  for (auto row : one) {
    row.erase("seconds");
    ASSERT_TRUE(two.count(row.at("id"))) << row.at("id");
    EXPECT_EQ(row, two.at(row.at("id")));
  }
  EXPECT_EQ(slurp(other / "weights-rms-error.svg"), slurp(out("weights-rms-error.svg")));
  EXPECT_EQ(slurp(other / "trajectory-weights-thesis.svg"), slurp(out("trajectory-weights-thesis.svg")));
}

TEST(CliExplore, BadOptionsAreUsageErrors) {
  TempDir dir;
  for (const char* args : {"--jobs 999", "--study both", "--iterations 0", "--seed -1", "--seeds 2", "--nodes Slow"}) {
    const RunResult r = pinnbake("explore -o " + quote(dir.path.string()) + " " + std::string(args));
    EXPECT_EQ(r.exit_code, 1) << args;
    EXPECT_TRUE(one_line(r.err)) << r.err;
  }
  const RunResult none = pinnbake("explore --quick");
  EXPECT_EQ(none.exit_code, 1);
}

// Node mode on the demo's Spring node (5 keys on one spring): every setting ranked over 3 seeds, exact runs
// on the keys. By default on the bake's path, where keys on a spring are answered in closed form (0
// iterations, as `bake` does); --network-alone trains the network for them, and the output says which.
TEST(CliExplore, NodeModeRanksTheBakesPathOverSeeds) {
  TempDir dir;
  const std::string node = "explore " + quote(testdata("demo.gltf").string()) + " --nodes Spring --jobs 2 --iterations 200 ";
  const RunResult r = pinnbake(node + "-o " + quote(dir.path.string()));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("| rank | keys |"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("Spring"), std::string::npos);
  EXPECT_NE(r.out.find("Path: the bake's"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("Over 3 seeds (1, 2, 3)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("**Ranking: "), std::string::npos) << r.out;
  std::vector<std::string> header;
  const Table t = read_csv(slurp(dir / "runs.csv"), &header);
  EXPECT_EQ(t.size(), 3 * 18u);  // per seed exact: 3 point counts x damping on/off; soft: also 2 key weights
  for (const auto& row : t) {
    EXPECT_EQ(row.at("study"), "node");
    EXPECT_EQ(row.at("max_error"), "");  // no analytic truth for a user's node
    EXPECT_EQ(row.at("baseline"), "on");
    if (row.at("keys") == "exact" && fitted(row)) {
      EXPECT_LE(number(row, "max_key_miss"), 1e-9 * number(row, "scale"));
      EXPECT_EQ(row.at("iterations"), "0") << row.at("id");  // closed form
    }
  }
  TempDir alone;
  const RunResult n = pinnbake(node + "--network-alone -o " + quote(alone.path.string()));
  ASSERT_EQ(n.exit_code, 0) << n.err;
  EXPECT_NE(n.out.find("Path: the network alone"), std::string::npos) << n.out;
  int trained = 0;
  for (const auto& row : read_csv(slurp(alone / "runs.csv"), &header)) {
    EXPECT_EQ(row.at("baseline"), "off");
    trained += row.at("keys") == "exact" && number(row, "iterations") > 0;
  }
  EXPECT_EQ(trained, 3 * 6);
  const RunResult quick = pinnbake("explore " + quote(testdata("demo.gltf").string()) + " --quick -o " + quote(dir.path.string()));
  EXPECT_EQ(quick.exit_code, 1);
}

}  // namespace
}  // namespace pinnbake::test::cli
