#include "explore/explore.h"

#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <map>
#include <set>

#include "core/error.h"
#include "fit/spring_fit.h"
#include "testdata_motions.h"

namespace pinnbake::explore {
namespace {

ExploreRun grid_run(fit::KeyMode mode, int points, const std::string& type, const std::string& place, const std::string& real) {
  ExploreRun r;
  r.study = "grid";
  r.target = "appendix-a";
  r.keys = mode;
  r.collocation = points;
  r.key_type = type, r.placement = place, r.realism = real;
  r.learn_stiffness = true;
  return r;
}

// The study's truth against the independent one the testdata generator uses (tools/testdata_motions.h).
TEST(Explore, AppendixAIsTheAnalyticSpring) {
  for (double t : {0.0, 0.7, 1.5, 3.0}) {
    const testdata::Vec3 x = testdata::appendix_a.position(t);
    const Eigen::Vector3d y = appendix_a(t);
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(y[k], x[static_cast<std::size_t>(k)], 1e-14) << t;
  }
}

// Per base seed 125 weight runs and 3 x 3 x 7 x 3 x 2 = 378 grid runs, every id distinct; the default
// plan has 3 base seeds (seed, seed + 1, seed + 2), each with every setting; --quick is a subset of the
// full plan (so a quick folder resumes into a full one).
TEST(Explore, PlanHasTheThesisTableOnEverySeedAndQuickIsASubset) {
  EXPECT_EQ(plan_runs(Study::all, false, 1, 1000, 1).size(), 503u);
  EXPECT_EQ(plan_runs(Study::weights, false, 1, 1000, 1).size(), 125u);
  EXPECT_EQ(plan_runs(Study::grid, false, 1, 1000, 1).size(), 378u);
  const auto all = plan_runs(Study::all, false, 5, 1000);
  ASSERT_EQ(all.size(), 3 * 503u);
  std::set<std::string> ids;
  std::map<std::uint64_t, std::set<std::string>> settings;  // base seed -> its settings
  for (const ExploreRun& r : all) {
    ids.insert(r.id());
    settings[r.base_seed].insert(r.setting());
    EXPECT_TRUE(r.baseline);  // the bake's path unless asked otherwise
  }
  EXPECT_EQ(ids.size(), all.size());
  ASSERT_EQ(settings.size(), 3u);
  EXPECT_EQ(settings.begin()->first, 5u);
  EXPECT_EQ(settings[5].size(), 503u);
  EXPECT_EQ(settings[5], settings[6]);
  EXPECT_EQ(settings[5], settings[7]);
  const auto quick = plan_runs(Study::all, true, 5, 1000);
  EXPECT_GE(quick.size(), 3 * 24u);
  EXPECT_LE(quick.size(), 3 * 60u);
  for (const ExploreRun& r : quick) EXPECT_TRUE(ids.count(r.id())) << r.id();
  for (const ExploreRun& r : plan_runs(Study::all, true, 5, 1000, 3, false)) {
    EXPECT_FALSE(r.baseline);
    EXPECT_FALSE(ids.count(r.id())) << "the network alone is another setting: " << r.id();
  }
}

// The path is the bake's unless asked otherwise: appendix A's keys lie on a spring, so the bake's path
// answers them in closed form (no iteration, keys and path to rounding); the network alone trains. A
// fit_settings() that dropped ExploreRun::baseline (the path) fails the first or the second half.
TEST(Explore, BakePathIsTheClosedFormOnSpringKeysNetworkAloneTrains) {
  ExploreRun r = grid_run(fit::KeyMode::exact, 10, "both", "3", "physical");
  r.iterations = 50;
  const ExploreRow bake = run_one(r);
  ASSERT_TRUE(bake.status == "ok" || bake.status == "capped") << bake.message;
  EXPECT_EQ(bake.iterations, 0);
  EXPECT_LT(bake.rms_error, 1e-9);
  r.baseline = false;
  const ExploreRow network = run_one(r);
  ASSERT_TRUE(network.status == "ok" || network.status == "capped") << network.message;
  EXPECT_GT(network.iterations, 0);
  EXPECT_NE(r.id(), grid_run(fit::KeyMode::exact, 10, "both", "3", "physical").id());
}

// The seed follows the settings (and the base seed), not the position in the plan.
TEST(Explore, SeedComesFromTheSettings) {
  ExploreRun a = grid_run(fit::KeyMode::exact, 10, "both", "3", "physical"), b = a;
  EXPECT_EQ(a.seed(), b.seed());
  b.collocation = 100;
  EXPECT_NE(a.seed(), b.seed());
  b = a;
  b.base_seed = 2;
  EXPECT_NE(a.seed(), b.seed());
  EXPECT_LT(a.seed(), 1ull << 53);
}

TEST(Explore, KeysOfEachRealismClass) {
  const fit::Problem phys = study_problem(grid_run(fit::KeyMode::soft, 10, "both", "7", "physical"));
  ASSERT_EQ(phys.keys.size(), 7u);
  EXPECT_DOUBLE_EQ(phys.keys.back().time, 3.0);
  const double amplitude = std::sqrt(34.0);
  for (const fit::Key& k : phys.keys) {
    const testdata::Vec3 x = testdata::appendix_a.position(k.time), v = testdata::appendix_a.velocity(k.time);
    ASSERT_TRUE(k.velocity.has_value());
    for (int i = 0; i < 3; ++i) {
      EXPECT_NEAR((*k.position)[i], x[static_cast<std::size_t>(i)], 1e-12);
      EXPECT_NEAR((*k.velocity)[i], v[static_cast<std::size_t>(i)], 1e-12);
    }
  }
  const fit::Problem pert = study_problem(grid_run(fit::KeyMode::soft, 10, "position", "7", "perturbed"));
  double moved = 0;
  for (std::size_t i = 0; i < 7; ++i) {
    EXPECT_FALSE(pert.keys[i].velocity.has_value());
    const Eigen::Vector3d d = *pert.keys[i].position - *phys.keys[i].position;
    EXPECT_LE(d.cwiseAbs().maxCoeff(), 0.05 * amplitude + 1e-12);
    EXPECT_EQ(d[2], 0.0);
    moved = std::max(moved, d.norm());
  }
  EXPECT_GT(moved, 0.01 * amplitude);
  // The same keys whatever the mode and points: the runs compare like with like.
  const fit::Problem pert2 = study_problem(grid_run(fit::KeyMode::exact, 100, "position", "7", "perturbed"));
  for (std::size_t i = 0; i < 7; ++i) EXPECT_EQ(pert.keys[i].position, pert2.keys[i].position);
  const fit::Problem non = study_problem(grid_run(fit::KeyMode::soft, 10, "position", "start", "nonsensical"));
  ASSERT_EQ(non.keys.size(), 1u);
  EXPECT_LE(non.keys[0].position->cwiseAbs().maxCoeff(), amplitude);
  EXPECT_GT((*non.keys[0].position - *phys.keys[0].position).norm(), 0.0);
  // Velocity keys: velocity only, the same velocities as key type both (the runs compare like with like).
  const fit::Problem vel = study_problem(grid_run(fit::KeyMode::soft, 10, "velocity", "7", "perturbed"));
  const fit::Problem both = study_problem(grid_run(fit::KeyMode::soft, 10, "both", "7", "perturbed"));
  ASSERT_EQ(vel.keys.size(), 7u);
  for (std::size_t i = 0; i < 7; ++i) {
    EXPECT_FALSE(vel.keys[i].position.has_value());
    ASSERT_TRUE(vel.keys[i].velocity.has_value());
    EXPECT_EQ(*vel.keys[i].velocity, *both.keys[i].velocity);
    EXPECT_EQ(*both.keys[i].position, *pert.keys[i].position);
  }
}

TEST(Explore, UndefinedRunsAreRecordedNotFitted) {
  ExploreRun r;
  r.study = "weights";
  r.target = "appendix-a";
  r.w_m = 0, r.w_e = 0, r.w_b = 1;
  ExploreRow row = run_one(r);
  EXPECT_EQ(row.status, "undefined");
  EXPECT_EQ(row.iterations, 0);
  r.w_m = 1, r.w_b = 0;
  EXPECT_EQ(run_one(r).status, "undefined");
  r.keys = fit::KeyMode::exact;  // exact keys need no key weight
  r.iterations = 5;
  EXPECT_NE(run_one(r).status, "undefined");
}

// Velocity-only keys run in both key modes; exact mode hits every key velocity to rounding, even off any
// physical path; there is no position miss (NaN, an empty CSV field) and no position scale.
TEST(Explore, VelocityKeysAreFittedInBothModes) {
  for (fit::KeyMode mode : {fit::KeyMode::exact, fit::KeyMode::soft}) {
    ExploreRun r = grid_run(mode, 10, "velocity", "7", "nonsensical");
    r.iterations = 60;
    const ExploreRow row = run_one(r);
    ASSERT_TRUE(row.status == "ok" || row.status == "capped") << row.message;
    EXPECT_TRUE(std::isnan(row.max_key_miss));
    EXPECT_EQ(row.scale, 0.0);
    EXPECT_GT(row.velocity_scale, 0.0);
    ASSERT_TRUE(std::isfinite(row.max_velocity_miss));
    if (mode == fit::KeyMode::exact) {
      EXPECT_LE(row.max_velocity_miss, 1e-9 * row.velocity_scale);
    }
    EXPECT_TRUE(std::isfinite(row.rms_error));
  }
}

// Exact keys hold whatever the keys say; the soft penalty misses keys no spring passes through.
TEST(Explore, ExactHitsNonsensicalKeysSoftMissesThem) {
  ExploreRun r = grid_run(fit::KeyMode::exact, 10, "position", "7", "nonsensical");
  r.iterations = 60;
  const ExploreRow exact = run_one(r);
  ASSERT_TRUE(exact.status == "ok" || exact.status == "capped") << exact.message;
  EXPECT_LE(exact.max_key_miss, 1e-9 * exact.scale);
  EXPECT_EQ(exact.points, 8 * 6 + 1);  // raised to 8 per key interval
  r.keys = fit::KeyMode::soft;
  const ExploreRow soft = run_one(r);
  ASSERT_TRUE(soft.status == "ok" || soft.status == "capped") << soft.message;
  EXPECT_GT(soft.max_key_miss, 1e-2 * soft.scale);
}

// With the thesis's weights, appendix A (x0, v0, m = k = 100) is the analytic spring to a small error.
TEST(Explore, ThesisWeightsReproduceAppendixA) {
  ExploreRun r;
  r.study = "weights";
  r.target = "appendix-a";
  const ExploreRow row = run_one(r);
  ASSERT_TRUE(row.status == "ok" || row.status == "capped") << row.message;
  EXPECT_LT(row.rms_error, 0.05 * std::sqrt(34.0)) << row.rms_error;
  EXPECT_DOUBLE_EQ(row.omega, 1.0);  // fixed, as in appendix A
  EXPECT_LE(row.rms_error, row.max_error);
}

TEST(Explore, CsvRoundTripsQuotesAndMissingNumbers) {
  ExploreRow a;
  a.run = grid_run(fit::KeyMode::soft, 10, "both", "3", "perturbed");
  a.points = 17, a.key_count = 3, a.scale = 5.5;
  a.max_error = 0.25, a.rms_error = 0.125, a.max_key_miss = 1e-3, a.max_velocity_miss = NAN;
  a.rms_residual = 2e-5, a.omega = 1.0625, a.iterations = 77, a.seconds = 0.5;
  a.status = "ok";
  a.message = "a \"quoted\", comma\nand a line";
  ExploreRow b;
  b.run.study = "weights", b.run.target = "appendix-a";
  b.max_error = b.rms_error = b.max_key_miss = b.max_velocity_miss = b.rms_residual = b.omega = NAN;
  b.status = "undefined";
  const std::string csv = rows_csv({a, b});
  const auto back = parse_rows_csv(csv, "runs.csv");
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[0].run.id(), a.run.id());
  EXPECT_EQ(back[0].message, a.message);
  EXPECT_EQ(back[0].max_error, 0.25);
  EXPECT_TRUE(std::isnan(back[0].max_velocity_miss));
  EXPECT_EQ(back[0].iterations, 77);
  EXPECT_EQ(back[1].status, "undefined");
  EXPECT_EQ(rows_csv(back), csv);
  // Every number reads back as the same double (a resumed study's figures are a fresh one's bytes).
  ExploreRow c = a;
  c.rms_error = 0.1 + 0.2, c.omega = std::nextafter(1.0, 2.0), c.scale = 1.0 / 3.0, c.velocity_scale = 2.0 / 3.0;
  const ExploreRow cb = parse_rows_csv(rows_csv({c}), "runs.csv").at(0);
  EXPECT_EQ(cb.velocity_scale, c.velocity_scale);
  EXPECT_EQ(cb.rms_error, c.rms_error);
  EXPECT_EQ(cb.omega, c.omega);
  EXPECT_EQ(cb.scale, c.scale);
  EXPECT_EQ(csv.find("nan"), std::string::npos);
  const nlohmann::json j = nlohmann::json::parse(rows_json({a, b}));
  EXPECT_TRUE(j["runs"][0]["max_velocity_miss"].is_null());
  EXPECT_EQ(j["runs"][0]["max_error"], 0.25);
  EXPECT_EQ(j["runs"][0]["message"], a.message);
  EXPECT_TRUE(j["runs"][1]["omega"].is_null());
  try {
    parse_rows_csv("a,b\n1,2\n", "old/runs.csv");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), Exit::bad_input);
    EXPECT_NE(std::string(e.what()).find("old/runs.csv"), std::string::npos);
  }
}

ExploreRow weights_row(double m, double e, double b, double rms, std::uint64_t seed = 1) {
  ExploreRow r;
  r.run.study = "weights", r.run.target = "appendix-a";
  r.run.w_m = m, r.run.w_e = e, r.run.w_b = b;
  r.run.base_seed = seed;
  r.rms_error = rms, r.max_error = 2 * rms, r.max_key_miss = 0.1, r.scale = 5.8;
  r.status = "ok";
  return r;
}

// FINDINGS' verdicts follow the numbers: made-up rows where the thesis's weights win and where they lose.
TEST(Explore, FindingsVerdictsFollowTheNumbers) {
  const std::string win = findings_markdown({weights_row(1e-3, 0, 1e-1, 0.01), weights_row(1, 0, 1, 0.5)});
  EXPECT_NE(win.find("**Soft: holds (one seed)** (2 defined runs per seed, 0 stopped by the iteration cap; thesis weights rank 1 over"),
            std::string::npos) << win;
  const std::string lose = findings_markdown({weights_row(1e-3, 0, 1e-1, 0.5), weights_row(1, 0, 1, 0.01)});
  EXPECT_NE(lose.find("**Soft: does not hold (one seed)** (2 defined runs per seed, 0 stopped by the iteration cap; thesis weights rank 2 over"),
            std::string::npos) << lose;
  EXPECT_NE(lose.find("## 2."), std::string::npos);
  EXPECT_NE(lose.find("not measured"), std::string::npos);  // no grid rows
  EXPECT_NE(lose.find("Path: the bake's"), std::string::npos);
}

// A verdict holds only when every seed gives it: the thesis's weights win on seeds 1 and 2 and lose on 3,
// which "varies"; winning on all three "holds"; the figures are the median over the seeds (min to max).
// A verdict taken from one seed (verdict_over() reading only the first) fails the first check.
TEST(Explore, FindingsStateAVerdictOnlyWhenEverySeedAgrees) {
  std::vector<ExploreRow> rows;
  for (std::uint64_t s : {1, 2, 3}) {
    rows.push_back(weights_row(1e-3, 0, 1e-1, s == 3 ? 0.5 : 0.01 * static_cast<double>(s), s));
    rows.push_back(weights_row(1, 0, 1, 0.1, s));
  }
  const std::string varies = findings_markdown(rows);
  EXPECT_NE(varies.find("**Soft: varies (holds on 2 of 3 seeds)**"), std::string::npos) << varies;
  EXPECT_NE(varies.find("thesis weights rank 1, 1, 2 over the seeds"), std::string::npos) << varies;
  EXPECT_NE(varies.find("Over 3 seeds (1, 2, 3)"), std::string::npos) << varies;
  EXPECT_NE(varies.find("| 0.02 (0.01 to 0.5) |"), std::string::npos) << varies;  // the thesis's RMS error over the seeds
  rows[4].rms_error = 0.03;
  const std::string holds = findings_markdown(rows);
  EXPECT_NE(holds.find("**Soft: holds** (2 defined runs per seed"), std::string::npos) << holds;
  EXPECT_EQ(holds.find("Soft: varies"), std::string::npos) << holds;
}

// Node mode over seeds: settings by median rank, the ranks per seed, and a ranking verdict only when every
// seed orders them alike. Two settings; the second seed swaps them: "varies"; then it agrees.
TEST(Explore, NodeRankingSaysWhetherTheSeedsAgree) {
  auto node_row = [](bool damping, std::uint64_t seed, double residual) {
    ExploreRow r;
    r.run.study = "node", r.run.target = "nodes[0] 'A'";
    r.run.keys = fit::KeyMode::exact;
    r.run.learn_stiffness = true, r.run.learn_damping = damping;
    r.run.key_type = r.run.placement = r.run.realism = "file";
    r.run.base_seed = seed;
    r.scale = 1, r.max_key_miss = 1e-16, r.rms_residual = residual, r.omega = 2, r.points = 33, r.iterations = 0;
    r.status = "ok";
    return r;
  };
  std::vector<ExploreRow> rows;
  for (std::uint64_t s : {1, 2, 3}) rows.push_back(node_row(true, s, 1e-3)), rows.push_back(node_row(false, s, s == 2 ? 1e-2 : 1e-4));
  const std::string varies = findings_markdown(rows);
  EXPECT_NE(varies.find("Path: the bake's"), std::string::npos) << varies;
  EXPECT_NE(varies.find("**Ranking: varies**"), std::string::npos) << varies;
  EXPECT_NE(varies.find("| 1 | exact | - | 100 (33) | off | 1, 2, 1 | 1e-16 | 0.0001 (0.0001 to 0.01) |"), std::string::npos) << varies;
  EXPECT_NE(varies.find("**Best: varies**"), std::string::npos) << varies;
  rows[3].rms_residual = 1e-4;
  const std::string same = findings_markdown(rows);
  EXPECT_NE(same.find("**Ranking: the same on every seed**. **Best: exact, 100 points, damping fixed on every seed**"), std::string::npos) << same;
  for (ExploreRow& r : rows) r.run.baseline = false;
  EXPECT_NE(findings_markdown(rows).find("Path: the network alone"), std::string::npos);
}

TEST(Explore, OptionsAreRangeChecked) {
  ExploreOptions o;
  for (const ExploreSpec& s : explore_specs()) {
    EXPECT_THROW(s.set(o, "-1"), Error) << s.name;
    EXPECT_THROW(s.set(o, "x"), Error) << s.name;
  }
  const ExploreSpec& jobs = explore_specs()[0];
  jobs.set(o, "2");
  EXPECT_EQ(o.jobs, 2);
  EXPECT_THROW(parse_study("both"), Error);
  EXPECT_EQ(parse_study("grid"), Study::grid);
}

}  // namespace
}  // namespace pinnbake::explore
