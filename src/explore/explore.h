// `pinnbake explore`: the thesis's parameter study (sections 2.3, 3, 4.1), run on pinnbake's own spring
// fit (fit/spring_fit.h) in minutes instead of hours of PyTorch training.
//
//   weights  study 1 (section 2.3.1): w_m, w_e, w_b each in {1e-3, 1e-1, 0, 1e1, 1e2}, soft keys, on
//            appendix A (x0 = (3, 5) m, v0 = (5, 3) m/s at t = 0, m = k = 100, T = 3 s, 100 points,
//            stiffness fixed as in appendix A).
//   grid     study 2 (section 2.3.2): collocation points {1, 10, 100} x key type {position, velocity,
//            both} x placement {start, end, 2, 3, 7, 15, 31} x realism {physical, perturbed,
//            nonsensical}, stiffness learned (omega^2, started at the thesis's k / m = 100 / 100), in both
//            key modes (soft = the thesis's penalty, exact = pinnbake's hard constraints).
//   node     the settings of study 2 that apply to real keys (points, key mode, weights, damping on/off)
//            on one node's translation track of the user's scene, ranked by key miss and residual.
//
// Which fit path runs: by default the one `bake` takes (FitSettings::baseline on: the keys' closed-form
// free oscillation under the network where it meets them, so a node whose keys lie on a spring is answered
// in closed form with no training); with network_alone (`--network-alone`) the network alone, the
// closed-form start off, as the thesis trains it. FINDINGS.md and the ranking say which.
//
// Every study runs over `seeds` base seeds (seed, seed + 1, ...; at least 3): each setting has one row per
// seed. FINDINGS.md and the ranking give each figure as its median over the seeds with the min and max,
// and a verdict ("holds", "does not hold", a ranking "the same on every seed") only where every seed gives
// it; where the seeds disagree they say "varies".
//
// Every run is one row (ExploreRow): its settings, its error against the analytic trajectory (studies 1
// and 2), its worst key miss, the learned omega, iterations, seconds and a status. Runs whose problem is
// not defined (w_m = w_e = 0; w_b = 0 with soft keys) are recorded as `undefined` without fitting. The
// `velocity` key type gives velocity-only keys (fit/problem.h), which only explore makes: glTF keys
// always have a position.
//
// Deterministic: each run's seed is derived from the base seed and the run's own settings, never from
// the job order, and fits are single-threaded, so any --jobs gives the same rows (`seconds` aside).
// Resumable: explore() reads OUT/runs.csv first and skips the runs already in it (matched by id, which
// covers every setting, the base seed and the iteration cap).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "bake/options.h"
#include "fit/problem.h"

namespace pinnbake::explore {

enum class Study { weights, grid, all };

struct ExploreOptions {
  std::string output;                // folder: runs.csv, runs.json, FINDINGS.md, *.svg
  Study study = Study::all;
  bool quick = false;                // a subset for CI: a few dozen runs
  std::string scene;                 // non-empty: node mode on this glTF
  std::vector<std::string> nodes;    // node mode: name globs or indices (default every animated node)
  int jobs = 0;                      // 0: all hardware threads
  std::uint64_t seed = 1;            // the first base seed
  int seeds = 3;                     // base seeds seed .. seed + seeds - 1, each a full set of runs
  bool network_alone = false;        // false: the bake's path (closed-form start on); true: the network alone
  int iterations = fit::FitSettings{}.lbfgs_iterations;  // L-BFGS cap per run: a bake's default
  double fit_seconds = fit::FitSettings{}.max_seconds;   // wall clock per run (reaching it: not reproducible)
};

// One option of `pinnbake explore` with its default (from ExploreOptions{}) and range.
struct ExploreSpec {
  std::string name, value;
  bake::Range range;
  std::string help;
  std::function<void(ExploreOptions&, double)> store;  // a value already checked against `range`
  std::function<std::string(const ExploreOptions&)> show;
  // Parses and range-checks a CLI string, then stores it; Error(usage) naming the option.
  void set(ExploreOptions& o, const std::string& text) const;
};
const std::vector<ExploreSpec>& explore_specs();
// Markdown table of explore's numeric options with default and range (docs/explore.md, `explore --help` shows the same).
std::string explore_markdown();
Study parse_study(const std::string& text);  // weights|grid|all; Error(usage)

// The settings of one run.
struct ExploreRun {
  std::string study;      // "weights" | "grid" | "node"
  std::string target;     // "appendix-a", or the node's label
  fit::KeyMode keys = fit::KeyMode::soft;
  double w_m = 1e-3, w_e = 0, w_b = 1e-1;
  int collocation = 100;
  std::string key_type = "both";     // position | velocity | both (node: file)
  std::string placement = "start";   // start | end | 2 | 3 | 7 | 15 | 31 (node: file)
  std::string realism = "physical";  // physical | perturbed | nonsensical (node: file)
  bool learn_stiffness = false;
  bool learn_damping = false;
  bool baseline = true;              // the bake's path: the closed-form start (FitSettings::baseline)
  std::uint64_t base_seed = 1;
  int iterations = fit::FitSettings{}.lbfgs_iterations;

  std::string setting() const;       // every field but base_seed: the same setting on another seed
  std::string id() const;            // every field: the resume key
  std::uint64_t seed() const;        // the run's own seed, from id()
};

struct ExploreRow {
  ExploreRun run;
  int points = 0;        // collocation points used (pinnbake raises them to 8 per key interval)
  int key_count = 0;
  double scale = 0;      // scene scale: the largest key distance from the anchor, scene units (0: no position key)
  double velocity_scale = 0;  // the largest key speed, scene units/s (0: no velocity key)
  double max_error = 0, rms_error = 0;  // vs the analytic trajectory over the clip, scene units (NaN: none)
  // Over the keys with a position / with a velocity; NaN without such keys. Scene units, scene units/s.
  double max_key_miss = 0, max_velocity_miss = 0;
  double rms_residual = 0;                         // nondimensional momentum residual
  double omega = 0;                                // rad/s, learned or fixed
  int iterations = 0;
  double seconds = 0;
  std::string status;    // ok | capped | dense-keys | diverged | undefined
  std::string message;
};

// The runs of a study, in table order: every setting on base seed `seed`, then on seed + 1, ... (`seeds`
// of them); `baseline` as ExploreRun::baseline.
std::vector<ExploreRun> plan_runs(Study study, bool quick, std::uint64_t seed, int iterations, int seeds = 3, bool baseline = true);

// Appendix A's keys for a grid run (times; positions for key types position and both, velocities for
// velocity and both), with the deterministic perturbation or random values of the realism classes.
fit::Problem study_problem(const ExploreRun& run);
// The analytic appendix-A trajectory x(t) = x0 cos(wt) + (v0 / w) sin(wt), w = 1 rad/s.
Eigen::Vector3d appendix_a(double t);

// Runs one fit (or records why it is not defined). problem: node mode's keys; null for the studies.
ExploreRow run_one(const ExploreRun& run, const fit::Problem* problem = nullptr,
                   double fit_seconds = fit::FitSettings{}.max_seconds);

// CSV (header + one row per run, RFC 4180 quoting) and back; parse throws Error(bad_input) naming `where`.
std::string rows_csv(const std::vector<ExploreRow>& rows);
std::vector<ExploreRow> parse_rows_csv(const std::string& text, const std::string& where);
std::string rows_json(const std::vector<ExploreRow>& rows);

// FINDINGS.md: each of the thesis's findings, with the measured numbers (median over the seeds, min and
// max), per key mode, and a verdict where every seed agrees ("varies" where they do not).
std::string findings_markdown(const std::vector<ExploreRow>& rows);

// Heat maps of the weights grid and of points x placement x realism: file name -> SVG.
std::vector<std::pair<std::string, std::string>> heatmaps(const std::vector<ExploreRow>& rows);

struct ExploreSummary {
  std::vector<ExploreRow> rows;
  int ran = 0, reused = 0;
  std::vector<std::string> written;
  std::string ranking;  // node mode: the ranked settings per node over the seeds, as a text table
};
using ExploreProgress = std::function<void(int done, int total)>;
ExploreSummary explore(const ExploreOptions& options, const ExploreProgress& progress = {});

}  // namespace pinnbake::explore
