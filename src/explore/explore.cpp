#include "explore/explore.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <random>
#include <set>
#include <sstream>

#include "bake/problem.h"
#include "bake/select.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/text.h"
#include "core/parallel.h"
#include "diag/svg.h"
#include "fit/spring_fit.h"
#include "gltf/extract.h"
#include "gltf/load.h"
#include "gltf/validate.h"

namespace pinnbake::explore {

using bake::cli_value;
using bake::kJobsRange;
using bake::kMaxSeed;
using bake::NodeSettings;
using bake::Range;

namespace {

// Appendix A (thesis): m = 100 kg, k = 100 N/m, so omega = 1 rad/s; x0 = (3, 5) m, v0 = (5, 3) m/s; 3 s.
constexpr double kMass = 100;       // kg
constexpr double kStiffness = 100;  // N/m; also the thesis's initial k when learned (appendix B)
constexpr double kOmega = 1;        // rad/s = sqrt(kStiffness / kMass)
constexpr double kClip = 3;         // s
const Eigen::Vector3d kX0(3, 5, 0), kV0(5, 3, 0);
// Amplitude of each coordinate of the appendix-A motion, m: sqrt(3^2 + 5^2).
const double kAmplitude = std::sqrt(34.0);
// "Approximately physical": each key coordinate moved by up to this fraction of the amplitude
// (velocities: of the speed amplitude, the same number at omega = 1).
constexpr double kPerturbation = 0.05;
// "Nonsensical": uniform in [-kAmplitude, kAmplitude] per coordinate, positions and velocities alike.
constexpr int kTruthSamples = 301;  // error against the analytic trajectory on this many times over the clip
// Floor of log10 plots of key misses, relative to the scene scale (rounding of doubles).
constexpr double kMissFloor = 1e-16;
// A key counts as hit when it is missed by at most this fraction of the scene scale (FINDINGS, ranking):
// under a pixel of a 1000-pixel view of the whole motion.
constexpr double kHitFraction = 1e-3;
constexpr double kCheckpointSeconds = 2;          // rewrite runs.csv at most this often while running
// A verdict over fewer seeds says little about the seed's part in it.
constexpr double kMinSeeds = 3;

const std::vector<double> kWeights{0, 1e-3, 1e-1, 1e1, 1e2};  // thesis section 2.3.1, ascending
const std::vector<int> kPoints{1, 10, 100};
const std::vector<std::string> kKeyTypes{"position", "velocity", "both"};
const std::vector<std::string> kPlacements{"start", "end", "2", "3", "7", "15", "31"};
const std::vector<std::string> kRealism{"physical", "perturbed", "nonsensical"};
// The shortest text that reads back as the same double: a resumed study computes its findings and
// figures from the CSV, and they must be the bytes a fresh run writes.
std::string num(double v) {
  if (!std::isfinite(v)) return "";
  char buf[40];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}
std::string on_off(bool b) { return b ? "on" : "off"; }

std::uint64_t fnv1a(const std::string& s) {
  std::uint64_t h = 1469598103934665603ull;
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ull;
  return h;
}

// Uniform in [-1, 1] from a 64-bit generator, the same on every platform (std distributions are not).
double symmetric_unit(std::mt19937_64& g) { return 2 * uniform01(g) - 1; }

std::vector<double> placement_times(const std::string& p) {
  if (p == "start") return {0};
  if (p == "end") return {kClip};
  const int n = std::stoi(p);
  std::vector<double> t;
  for (int i = 0; i < n; ++i) t.push_back(kClip * i / (n - 1));
  return t;
}

Eigen::Vector3d appendix_velocity(double t) { return -kX0 * kOmega * std::sin(kOmega * t) + kV0 * std::cos(kOmega * t); }

fit::FitSettings fit_settings(const ExploreRun& r) {
  fit::FitSettings s;
  s.keys = r.keys;
  s.collocation = r.collocation;
  s.w_momentum = r.w_m;
  s.w_energy = r.w_e;
  s.w_keys = r.w_b;
  if (r.study != "node") {
    s.mass = kMass;
    s.stiffness = kStiffness;
    s.damping = 0;
  }
  s.learn_stiffness = r.learn_stiffness;
  s.learn_damping = r.learn_damping;
  s.seed = r.seed();
  s.lbfgs_iterations = r.iterations;
  s.diagnostics = false;
  // The bake's path (the keys' free oscillation under the network where it meets them), or the network
  // alone as the thesis trains it (--network-alone): the baseline alone already solves a problem whose
  // keys lie on a spring, whatever the setting under study.
  s.baseline = r.baseline;
  // The network alone is the thesis's network and optimiser; the bake's path takes the bake's (whose
  // trained fits are variable projection, which an L-BFGS iteration budget does not bound).
  if (!r.baseline) s.optimizer = fit::Optimizer::lbfgs;
  return s;
}

// Why a run has no defined fit, "" when it has one.
std::string undefined_reason(const ExploreRun& r) {
  if (r.w_m == 0 && r.w_e == 0) return "w_m = w_e = 0: no physics, any curve through the keys is a minimum";
  if (r.keys == fit::KeyMode::soft && r.w_b == 0) return "w_b = 0 with soft keys: the keys do not enter the loss";
  return "";
}

struct Fitted {
  ExploreRow row;
  std::shared_ptr<const fit::Curve> curve;
  fit::Problem problem;
};

Fitted fit_run(const ExploreRun& r, const fit::Problem* given, double fit_seconds) {
  Fitted out;
  ExploreRow& row = out.row;
  row.run = r;
  row.max_error = row.rms_error = row.max_key_miss = row.max_velocity_miss = row.rms_residual = row.omega = NAN;
  out.problem = given ? *given : study_problem(r);
  const fit::Problem& p = out.problem;
  row.key_count = static_cast<int>(p.keys.size());
  bool positions = false, velocities = false;
  for (const fit::Key& k : p.keys) {
    if (k.position) row.scale = std::max(row.scale, k.position->norm()), positions = true;
    if (k.velocity) row.velocity_scale = std::max(row.velocity_scale, k.velocity->norm()), velocities = true;
  }
  row.points = std::min(fit::kMaxCollocation, std::max(r.collocation, fit::kCollocationPerInterval * (row.key_count - 1) + 1));
  if (const std::string why = undefined_reason(r); !why.empty()) {
    row.status = "undefined";
    row.message = why;
    return out;
  }
  fit::FitSettings s = fit_settings(r);
  s.max_seconds = fit_seconds;
  const fit::Fit f = fit::fit_spring(p, s);
  const fit::FitReport& rep = f.report;
  row.seconds = rep.seconds;
  row.iterations = rep.adam_iterations + rep.lbfgs_iterations + rep.lm_iterations + rep.varpro_iterations;
  row.message = rep.message;
  if (rep.status == fit::FitStatus::diverged) {
    row.status = "diverged";
    return out;
  }
  // Keys denser than the network's reach are their own interpolant: nothing was trained.
  row.status = rep.status == fit::FitStatus::dense_keys ? "dense-keys" : rep.capped ? "capped" : "ok";
  // The report's misses are 0 over no keys; here that would read as a hit.
  row.max_key_miss = positions ? rep.max_key_miss : NAN;
  row.max_velocity_miss = velocities ? rep.max_velocity_miss : NAN;
  row.rms_residual = rep.rms_residual;
  row.omega = rep.value("omega");
  out.curve = f.curve;
  if (r.study != "node") {
    std::vector<double> times;
    for (int i = 0; i < kTruthSamples; ++i) times.push_back(kClip * i / (kTruthSamples - 1));
    std::vector<Eigen::Vector3d> pos;
    f.curve->evaluate(times, &pos);
    double worst = 0, sum = 0;
    for (std::size_t i = 0; i < times.size(); ++i) {
      const double e = (pos[i] - appendix_a(times[i])).norm();
      worst = std::max(worst, e);
      sum += e * e;
    }
    row.max_error = worst;
    row.rms_error = std::sqrt(sum / kTruthSamples);
  }
  return out;
}

// --- CSV ------------------------------------------------------------------------------------------

std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
  return q + "\"";
}

std::vector<std::vector<std::string>> csv_records(const std::string& text, const std::string& where) {
  std::vector<std::vector<std::string>> out;
  std::vector<std::string> rec;
  std::string field;
  bool quoted = false, any = false;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (quoted) {
      if (c == '"' && i + 1 < text.size() && text[i + 1] == '"') field += '"', ++i;
      else if (c == '"') quoted = false;
      else field += c;
      continue;
    }
    if (c == '"') quoted = any = true;
    else if (c == ',') rec.push_back(field), field.clear(), any = true;
    else if (c == '\n') {
      if (any || !field.empty()) rec.push_back(field), out.push_back(rec);
      rec.clear(), field.clear(), any = false;
    } else if (c != '\r') field += c, any = true;
  }
  if (quoted) fail(Exit::bad_input, where + ": unterminated quoted field");
  if (any || !field.empty()) rec.push_back(field), out.push_back(rec);
  return out;
}

double parse_num(const std::string& s, const std::string& where) {
  if (s.empty()) return NAN;
  std::size_t used = 0;
  double v = 0;
  try {
    v = std::stod(s, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != s.size()) fail(Exit::bad_input, where + ": '" + s + "' is not a number");
  return v;
}

// --- the columns of runs.csv and runs.json ---------------------------------------------------------

// Per field type: its CSV text (num: the shortest that reads back as the same double), its JSON value
// (non-finite: null) and its read-back from the CSV text (`where` names the field in messages).
std::string cell_text(const std::string& s) { return s; }
std::string cell_text(double v) { return num(v); }
std::string cell_text(int v) { return std::to_string(v); }
std::string cell_text(std::uint64_t v) { return std::to_string(v); }
std::string cell_text(bool b) { return on_off(b); }
std::string cell_text(fit::KeyMode m) { return fit::to_string(m); }

nlohmann::json cell_json(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }
nlohmann::json cell_json(fit::KeyMode m) { return fit::to_string(m); }
template <class T>
nlohmann::json cell_json(const T& v) {
  return v;
}

void cell_read(std::string& v, const std::string& s, const std::string&) { v = s; }
void cell_read(double& v, const std::string& s, const std::string& where) { v = parse_num(s, where); }
void cell_read(int& v, const std::string& s, const std::string& where) { v = static_cast<int>(parse_num(s, where)); }
void cell_read(std::uint64_t& v, const std::string& s, const std::string& where) {
  v = static_cast<std::uint64_t>(parse_num(s, where));
}
void cell_read(bool& v, const std::string& s, const std::string&) { v = s == "on"; }
void cell_read(fit::KeyMode& v, const std::string& s, const std::string&) { v = s == "exact" ? fit::KeyMode::exact : fit::KeyMode::soft; }

// One column of a run's row. `read` is null for a column computed from the others (id, seed): written,
// not read back (a resumed row's id is checked against its settings instead).
struct RunColumn {
  std::string name;
  std::function<std::string(const ExploreRow&)> text;
  std::function<nlohmann::json(const ExploreRow&)> json;
  std::function<void(ExploreRow&, const std::string& text, const std::string& where)> read;
};

// A column holding one field: `field(row)` is a reference to it (const for a const row).
template <class F>
RunColumn stored(std::string name, F field) {
  return {std::move(name), [field](const ExploreRow& r) { return cell_text(field(r)); },
          [field](const ExploreRow& r) { return cell_json(field(r)); },
          [field](ExploreRow& r, const std::string& s, const std::string& where) { cell_read(field(r), s, where); }};
}
template <class F>
RunColumn derived(std::string name, F value) {
  return {std::move(name), [value](const ExploreRow& r) { return cell_text(value(r)); },
          [value](const ExploreRow& r) { return cell_json(value(r)); }, nullptr};
}

// The columns in CSV order (runs.json's objects sort their keys): a new column is one line here.
const std::vector<RunColumn>& run_columns() {
  static const std::vector<RunColumn> columns{
      derived("id", [](const ExploreRow& r) { return r.run.id(); }),
      stored("study", [](auto& r) -> auto& { return r.run.study; }),
      stored("target", [](auto& r) -> auto& { return r.run.target; }),
      stored("keys", [](auto& r) -> auto& { return r.run.keys; }),
      stored("w_m", [](auto& r) -> auto& { return r.run.w_m; }),
      stored("w_e", [](auto& r) -> auto& { return r.run.w_e; }),
      stored("w_b", [](auto& r) -> auto& { return r.run.w_b; }),
      stored("collocation", [](auto& r) -> auto& { return r.run.collocation; }),
      stored("key_type", [](auto& r) -> auto& { return r.run.key_type; }),
      stored("placement", [](auto& r) -> auto& { return r.run.placement; }),
      stored("realism", [](auto& r) -> auto& { return r.run.realism; }),
      stored("learn_stiffness", [](auto& r) -> auto& { return r.run.learn_stiffness; }),
      stored("learn_damping", [](auto& r) -> auto& { return r.run.learn_damping; }),
      stored("baseline", [](auto& r) -> auto& { return r.run.baseline; }),
      stored("base_seed", [](auto& r) -> auto& { return r.run.base_seed; }),
      stored("iterations_cap", [](auto& r) -> auto& { return r.run.iterations; }),
      derived("seed", [](const ExploreRow& r) { return r.run.seed(); }),
      stored("points", [](auto& r) -> auto& { return r.points; }),
      stored("key_count", [](auto& r) -> auto& { return r.key_count; }),
      stored("scale", [](auto& r) -> auto& { return r.scale; }),
      stored("velocity_scale", [](auto& r) -> auto& { return r.velocity_scale; }),
      stored("max_error", [](auto& r) -> auto& { return r.max_error; }),
      stored("rms_error", [](auto& r) -> auto& { return r.rms_error; }),
      stored("max_key_miss", [](auto& r) -> auto& { return r.max_key_miss; }),
      stored("max_velocity_miss", [](auto& r) -> auto& { return r.max_velocity_miss; }),
      stored("rms_residual", [](auto& r) -> auto& { return r.rms_residual; }),
      stored("omega", [](auto& r) -> auto& { return r.omega; }),
      stored("iterations", [](auto& r) -> auto& { return r.iterations; }),
      stored("seconds", [](auto& r) -> auto& { return r.seconds; }),
      stored("status", [](auto& r) -> auto& { return r.status; }),
      stored("message", [](auto& r) -> auto& { return r.message; }),
  };
  return columns;
}

// --- findings -------------------------------------------------------------------------------------

bool fitted(const ExploreRow& r) { return r.status == "ok" || r.status == "capped"; }

double median(std::vector<double> v) {
  std::erase_if(v, [](double x) { return !std::isfinite(x); });
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

std::string g3(double v) { return std::isfinite(v) ? format_number("%.3g", v) : "n/a"; }

std::string weights_text(double m, double e, double b) { return "w_m " + g3(m) + ", w_e " + g3(e) + ", w_b " + g3(b); }

template <class Pred>
std::vector<const ExploreRow*> select(const std::vector<ExploreRow>& rows, Pred pred) {
  std::vector<const ExploreRow*> out;
  for (const ExploreRow& r : rows)
    if (fitted(r) && pred(r)) out.push_back(&r);
  return out;
}

template <class F>
std::vector<double> column(const std::vector<const ExploreRow*>& rows, F f) {
  std::vector<double> v;
  for (const ExploreRow* r : rows) v.push_back(f(*r));
  return v;
}

// Enough key values to pin omega: per coordinate x(t) = A cos(wt) + B sin(wt) has 2 unknowns and the
// shared omega one more, so at least 3 values per coordinate (3 position or 3 velocity-only keys, or 2
// keys with both).
// With fewer, a learned stiffness is not identifiable and its error says nothing about the settings.
bool identifiable(const ExploreRow& r) { return r.key_count * (r.run.key_type == "both" ? 2 : 1) >= 3; }
// Where 10 and 100 collocation points differ: pinnbake raises them to 8 per key interval.
bool points_differ(const ExploreRow& r) { return fit::kCollocationPerInterval * (r.key_count - 1) + 1 < 100; }

double rel_miss(const ExploreRow& r) { return r.max_key_miss / std::max(r.scale, 1e-300); }
double rel_velocity_miss(const ExploreRow& r) { return r.max_velocity_miss / std::max(r.velocity_scale, 1e-300); }
double max_of(const std::vector<double>& v) {
  double m = NAN;
  for (double x : v)
    if (std::isfinite(x)) m = std::isfinite(m) ? std::max(m, x) : x;
  return m;
}

// "Soft" | "Exact", as a FINDINGS verdict starts.
std::string mode_title(fit::KeyMode m) { return m == fit::KeyMode::soft ? "Soft" : "Exact"; }


// --- over the seeds -------------------------------------------------------------------------------

// The base seeds the rows hold, ascending.
std::vector<std::uint64_t> seeds_of(const std::vector<ExploreRow>& rows) {
  std::set<std::uint64_t> s;
  for (const ExploreRow& r : rows) s.insert(r.run.base_seed);
  return {s.begin(), s.end()};
}

std::string seeds_text(const std::vector<std::uint64_t>& seeds) {
  std::string out;
  for (std::uint64_t s : seeds) out += (out.empty() ? "" : ", ") + std::to_string(s);
  return std::to_string(seeds.size()) + (seeds.size() == 1 ? " seed (" : " seeds (") + out + ")";
}

// A figure over the seeds: "median (min to max)", or one number when they agree; "n/a" with none.
std::string spread(std::vector<double> v) {
  std::erase_if(v, [](double x) { return !std::isfinite(x); });
  if (v.empty()) return "n/a";
  const auto [lo, hi] = std::minmax_element(v.begin(), v.end());
  if (g3(*lo) == g3(*hi)) return g3(*lo);
  return g3(median(v)) + " (" + g3(*lo) + " to " + g3(*hi) + ")";
}

// A verdict over the seeds: one per seed (-1 not measured, 0 does not hold, 1 holds). It is stated only
// when every seed that measured it gives it; otherwise "varies".
std::string verdict_over(const std::vector<int>& per_seed) {
  int measured = 0, holds = 0;
  for (int v : per_seed) measured += v >= 0, holds += v == 1;
  if (measured == 0) return "not measured";
  const std::string of = " on " + std::to_string(holds) + " of " + std::to_string(measured) + " seeds";
  if (holds == measured) return "holds" + std::string(measured == 1 ? " (one seed)" : "");
  if (holds == 0) return "does not hold" + std::string(measured == 1 ? " (one seed)" : "");
  return "varies (holds" + of + ")";
}
int seed_state(bool measured, bool holds) { return !measured ? -1 : holds ? 1 : 0; }

// The path the runs took, as FINDINGS and the ranking say it.
std::string path_text(const std::vector<ExploreRow>& rows) {
  bool bake = false, network = false;
  for (const ExploreRow& r : rows) (r.run.baseline ? bake : network) = true;
  if (bake && network) return "mixed: some runs on the bake's path, some on the network alone (runs.csv `baseline`)";
  return network ? "the network alone (`--network-alone`: the closed-form start off, as the thesis trains it)"
                 : "the bake's (the keys' closed-form free oscillation under the network where it meets them, as `bake` "
                   "does; `--network-alone` ranks the network alone)";
}

// --- node mode ------------------------------------------------------------------------------------

std::vector<ExploreRun> node_runs(const std::string& target, const ExploreOptions& o) {
  std::vector<ExploreRun> out;
  for (int k = 0; k < o.seeds; ++k)
    for (fit::KeyMode mode : {fit::KeyMode::exact, fit::KeyMode::soft})
      for (double w_b : mode == fit::KeyMode::exact ? std::vector<double>{1e-1} : std::vector<double>{1e-1, 1e1})
        for (int n : kPoints)
          for (bool damping : {true, false}) {
            ExploreRun r;
            r.study = "node";
            r.target = target;
            r.keys = mode;
            r.w_b = w_b;
            r.collocation = n;
            r.key_type = r.placement = r.realism = "file";
            r.learn_stiffness = true;
            r.learn_damping = damping;
            r.baseline = !o.network_alone;
            r.base_seed = o.seed + static_cast<std::uint64_t>(k);
            r.iterations = o.iterations;
            out.push_back(r);
          }
  return out;
}

// One seed's runs of a node, ranked: hits first (every key within kHitFraction of the scale), by
// residual; then the misses by key miss.
std::vector<const ExploreRow*> ranked(const std::vector<ExploreRow>& rows, const std::string& target, std::uint64_t seed) {
  std::vector<const ExploreRow*> out =
      select(rows, [&](const ExploreRow& r) { return r.run.study == "node" && r.run.target == target && r.run.base_seed == seed; });
  std::stable_sort(out.begin(), out.end(), [](const ExploreRow* a, const ExploreRow* b) {
    const bool ha = rel_miss(*a) <= kHitFraction, hb = rel_miss(*b) <= kHitFraction;
    if (ha != hb) return ha;
    return ha ? a->rms_residual < b->rms_residual : a->max_key_miss < b->max_key_miss;
  });
  return out;
}

// A node's setting over the seeds: its row and rank on each (null and 0 where it did not fit).
struct SettingRank {
  std::string setting;
  std::vector<const ExploreRow*> rows;  // per seed
  std::vector<int> ranks;               // per seed, from 1
  double median_rank = 0;
  const ExploreRow& any() const {
    for (const ExploreRow* r : rows)
      if (r) return *r;
    std::abort();  // a setting is listed because one of its rows ranked
  }
};

struct NodeRanking {
  std::vector<std::uint64_t> seeds;
  std::vector<SettingRank> settings;  // by median rank, ties by the first seed's
  bool same_order = true;             // every seed ranks the settings alike
  bool same_best = true;              // every seed ranks the same setting first
};

NodeRanking rank_node(const std::vector<ExploreRow>& rows, const std::string& target) {
  NodeRanking out;
  std::vector<ExploreRow> mine;
  for (const ExploreRow& r : rows)
    if (r.run.study == "node" && r.run.target == target) mine.push_back(r);
  out.seeds = seeds_of(mine);
  std::map<std::string, std::size_t> at;  // setting -> index in out.settings
  std::vector<std::vector<std::string>> orders;
  for (std::size_t k = 0; k < out.seeds.size(); ++k) {
    const auto r = ranked(rows, target, out.seeds[k]);
    orders.emplace_back();
    for (std::size_t i = 0; i < r.size(); ++i) {
      const std::string s = r[i]->run.setting();
      orders.back().push_back(s);
      if (!at.count(s)) {
        at[s] = out.settings.size();
        out.settings.push_back({s, std::vector<const ExploreRow*>(out.seeds.size(), nullptr), std::vector<int>(out.seeds.size(), 0)});
      }
      out.settings[at[s]].rows[k] = r[i];
      out.settings[at[s]].ranks[k] = static_cast<int>(i) + 1;
    }
  }
  for (SettingRank& s : out.settings) {
    std::vector<double> ranks;
    for (int r : s.ranks) ranks.push_back(r > 0 ? r : static_cast<double>(out.settings.size()) + 1);  // unranked: last
    s.median_rank = median(ranks);
  }
  std::stable_sort(out.settings.begin(), out.settings.end(),
                   [](const SettingRank& a, const SettingRank& b) { return a.median_rank < b.median_rank; });
  for (const auto& o : orders) {
    out.same_order = out.same_order && o == orders.front();
    out.same_best = out.same_best && !o.empty() && !orders.front().empty() && o.front() == orders.front().front();
  }
  return out;
}

std::string setting_text(const ExploreRun& r) {
  return std::string(fit::to_string(r.keys)) + (r.keys == fit::KeyMode::soft ? " w_b " + g3(r.w_b) : "") + ", " +
         std::to_string(r.collocation) + " points, damping " + (r.learn_damping ? "learned" : "fixed");
}

std::string ranking_text(const std::vector<ExploreRow>& rows) {
  std::vector<std::string> targets;
  std::vector<ExploreRow> node_rows;
  for (const ExploreRow& r : rows)
    if (r.run.study == "node") {
      node_rows.push_back(r);
      if (std::find(targets.begin(), targets.end(), r.run.target) == targets.end()) targets.push_back(r.run.target);
    }
  std::string out;
  for (const std::string& t : targets) {
    const NodeRanking nr = rank_node(rows, t);
    auto per_seed = [&](const SettingRank& s, auto f) {
      std::vector<double> v;
      for (const ExploreRow* r : s.rows)
        if (r) v.push_back(f(*r));
      return spread(v);
    };
    out += "## " + t + "\n\nPath: " + path_text(node_rows) + ". Over " + seeds_text(nr.seeds) +
           ". Each seed ranks its runs: those that hit every key (within " + g3(kHitFraction) +
           " of the scene scale) first, by RMS momentum residual; then by worst key miss. Settings are listed by their "
           "median rank; figures are the median over the seeds (min to max).\n\n";
    out += "| rank | keys | w_b | collocation (used) | learn damping | rank per seed | max key miss | RMS residual | omega (rad/s) | iterations | "
           "status |\n|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (const SettingRank& s : nr.settings) {
      const ExploreRow& r = s.any();
      std::string ranks, statuses;
      std::set<std::string> seen;
      for (std::size_t k = 0; k < s.ranks.size(); ++k) {
        ranks += (k ? ", " : "") + (s.ranks[k] ? std::to_string(s.ranks[k]) : std::string("-"));
        if (s.rows[k] && seen.insert(s.rows[k]->status).second) statuses += (statuses.empty() ? "" : ", ") + s.rows[k]->status;
      }
      out += "| " + g3(s.median_rank) + " | " + fit::to_string(r.run.keys) + " | " + (r.run.keys == fit::KeyMode::soft ? g3(r.run.w_b) : "-") +
             " | " + std::to_string(r.run.collocation) + " (" + std::to_string(r.points) + ") | " + on_off(r.run.learn_damping) + " | " +
             ranks + " | " + per_seed(s, [](const ExploreRow& x) { return x.max_key_miss; }) + " | " +
             per_seed(s, [](const ExploreRow& x) { return x.rms_residual; }) + " | " + per_seed(s, [](const ExploreRow& x) { return x.omega; }) +
             " | " + per_seed(s, [](const ExploreRow& x) { return static_cast<double>(x.iterations); }) + " | " + statuses + " |\n";
    }
    if (!nr.settings.empty()) {
      const std::string best = setting_text(nr.settings.front().any().run);
      out += std::string("\n**Ranking: ") + (nr.same_order ? "the same on every seed" : "varies") + "**" +
             (nr.same_order ? "" : " (the seeds order the settings differently: read the ranks per seed)") + ". **Best: " +
             (nr.same_best ? best + " on every seed" : "varies") + "**" +
             (nr.same_best ? "" : " (lowest median rank: " + best + ")") + ".\n";
    }
    out += "\n";
  }
  return out;
}

// "nodes[1] 'Slow' animations[0].channels[0]" -> "nodes_1_Slow_animations_0_channels_0".
std::string file_stem(const std::string& s) {
  std::string out;
  for (char c : s)
    if (std::isalnum(static_cast<unsigned char>(c))) out += c;
    else if (!out.empty() && out.back() != '_') out += '_';
  while (!out.empty() && out.back() == '_') out.pop_back();
  return out;
}

// --- trajectories ---------------------------------------------------------------------------------

std::string trajectory_svg(const Fitted& f, const std::string& title) {
  diag::PlotData d;
  d.title = title;
  const double t0 = f.problem.start, t1 = f.problem.end;
  constexpr int kSamples = 241;
  for (int i = 0; i < kSamples; ++i) d.times.push_back(t0 + (t1 - t0) * i / (kSamples - 1));
  std::vector<Eigen::Vector3d> pos;
  f.curve->evaluate(d.times, &pos);
  for (std::size_t i = 0; i < pos.size(); ++i) {
    d.baked.push_back({pos[i][0], pos[i][1], pos[i][2]});
    if (f.row.run.study != "node") {
      const Eigen::Vector3d x = appendix_a(d.times[i]);
      d.original.push_back({x[0], x[1], x[2]});
    }
  }
  // A velocity-only key has no position to draw.
  for (const fit::Key& k : f.problem.keys)
    if (k.position) {
      d.keys.push_back({(*k.position)[0], (*k.position)[1], (*k.position)[2]});
      d.key_times.push_back(k.time);
    }
  const std::string miss = std::isfinite(f.row.max_key_miss) ? "max key miss " + g3(f.row.max_key_miss)
                                                              : "max velocity miss " + g3(f.row.max_velocity_miss) + " m/s";
  d.subtitle = std::string(fit::to_string(f.row.run.keys)) + "  " + std::to_string(f.row.points) + " pts  " + miss + "  omega " +
               g3(f.row.omega) + " rad/s" +
               (f.row.run.study != "node" ? "  RMS error " + g3(f.row.rms_error) + " (dashed: analytic)" : "");
  return diag::plot_svg(d);
}

struct Representative {
  std::string file, title;
  std::function<bool(const ExploreRun&)> pick;
};

std::vector<Representative> representatives() {
  auto grid = [](fit::KeyMode m, int n, const std::string& type, const std::string& place, const std::string& real) {
    return [=](const ExploreRun& r) {
      return r.study == "grid" && r.keys == m && r.collocation == n && r.key_type == type && r.placement == place && r.realism == real;
    };
  };
  std::vector<Representative> out{
      {"trajectory-weights-thesis.svg", "Study 1: thesis weights (w_m 1e-3, w_e 0, w_b 1e-1)",
       [](const ExploreRun& r) { return r.study == "weights" && r.w_m == 1e-3 && r.w_e == 0 && r.w_b == 1e-1; }},
      {"trajectory-weights-keys-heavy.svg", "Study 1: keys outweigh physics (w_m 1e-3, w_e 0, w_b 1e2)",
       [](const ExploreRun& r) { return r.study == "weights" && r.w_m == 1e-3 && r.w_e == 0 && r.w_b == 1e2; }},
  };
  for (fit::KeyMode m : {fit::KeyMode::soft, fit::KeyMode::exact}) {
    const std::string k = fit::to_string(m);
    out.push_back({"trajectory-" + k + "-physical-3.svg", "Study 2, " + k + ": 3 position keys on the physical path",
                   grid(m, 100, "position", "3", "physical")});
    out.push_back({"trajectory-" + k + "-perturbed-7.svg", "Study 2, " + k + ": 7 perturbed position keys",
                   grid(m, 100, "position", "7", "perturbed")});
    out.push_back({"trajectory-" + k + "-nonsensical-7.svg", "Study 2, " + k + ": 7 nonsensical position keys",
                   grid(m, 100, "position", "7", "nonsensical")});
    out.push_back({"trajectory-" + k + "-points-10.svg", "Study 2, " + k + ": x0 and v0, 10 points (preview)",
                   grid(m, 10, "both", "start", "physical")});
    out.push_back({"trajectory-" + k + "-velocity-7.svg", "Study 2, " + k + ": 7 velocity-only keys on the physical path",
                   grid(m, 100, "velocity", "7", "physical")});
  }
  return out;
}

std::map<std::string, int> canonical_order(const ExploreOptions& o) {
  std::map<std::string, int> order;
  int i = 0;
  for (const ExploreRun& r : plan_runs(Study::all, false, o.seed, o.iterations, o.seeds, !o.network_alone)) order[r.id()] = i++;
  return order;
}

}  // namespace

// --- options --------------------------------------------------------------------------------------

void ExploreSpec::set(ExploreOptions& o, const std::string& text) const {
  nlohmann::json v;
  try {
    v = cli_value(text);
  } catch (const Error&) {
  }
  const bool ok = v.is_number() && range.contains(v.get<double>()) && v.get<double>() == std::floor(v.get<double>());
  if (!ok) fail(Exit::usage, "--" + name + ": expected an integer in " + range.text() + ", got '" + text + "'");
  store(o, v.get<double>());
}

const std::vector<ExploreSpec>& explore_specs() {
  static const std::vector<ExploreSpec> specs{
      {"jobs", "N", kJobsRange, "parallel runs, 0: all hardware threads",
       [](ExploreOptions& o, double x) { o.jobs = static_cast<int>(x); }, [](const ExploreOptions& o) { return std::to_string(o.jobs); }},
      {"seed", "N", Range{0, kMaxSeed}, "first base seed; each run's seed is derived from its base seed and its settings",
       [](ExploreOptions& o, double x) { o.seed = static_cast<std::uint64_t>(x); },
       [](const ExploreOptions& o) { return std::to_string(o.seed); }},
      {"seeds", "N", Range{kMinSeeds, 100}, "base seeds (seed, seed + 1, ...): every setting runs on each; verdicts need all to agree",
       [](ExploreOptions& o, double x) { o.seeds = static_cast<int>(x); },
       [](const ExploreOptions& o) { return std::to_string(o.seeds); }},
      {"iterations", "N", Range{1, 100000}, "L-BFGS iteration cap per run (bake: --lbfgs-iterations)",
       [](ExploreOptions& o, double x) { o.iterations = static_cast<int>(x); },
       [](const ExploreOptions& o) { return std::to_string(o.iterations); }},
      {"fit-seconds", "S", Range{1, 1e6}, "wall clock per run; a run that reaches it is no longer reproducible",
       [](ExploreOptions& o, double x) { o.fit_seconds = x; },
       [](const ExploreOptions& o) { return num(o.fit_seconds); }},
  };
  return specs;
}

std::string explore_markdown() {
  const ExploreOptions defaults;
  std::string out = "| option | value | default | range | meaning |\n|---|---|---|---|---|\n";
  for (const ExploreSpec& e : explore_specs())
    out += "| `--" + e.name + "` | `" + e.value + "` | `" + e.show(defaults) + "` | " + e.range.text() + " | " + e.help + " |\n";
  return out;
}

Study parse_study(const std::string& t) {
  if (t == "weights") return Study::weights;
  if (t == "grid") return Study::grid;
  if (t == "all") return Study::all;
  fail(Exit::usage, "--study: expected weights, grid or all, got '" + t + "'");
}

// --- runs -----------------------------------------------------------------------------------------

std::string ExploreRun::setting() const {
  return study + "|" + target + "|" + fit::to_string(keys) + "|" + num(w_m) + "|" + num(w_e) + "|" + num(w_b) + "|" +
         std::to_string(collocation) + "|" + key_type + "|" + placement + "|" + realism + "|" + on_off(learn_stiffness) + "|" +
         on_off(learn_damping) + "|" + (baseline ? "bake" : "network") + "|" + std::to_string(iterations);
}

std::string ExploreRun::id() const { return setting() + "|" + std::to_string(base_seed); }

std::uint64_t ExploreRun::seed() const { return fnv1a(id()) & ((1ull << 53) - 1); }

namespace {
// One base seed's runs of a study (plan_runs), appended to `out`.
void seed_runs(Study study, bool quick, const ExploreRun& base, std::vector<ExploreRun>& out);
}  // namespace

std::vector<ExploreRun> plan_runs(Study study, bool quick, std::uint64_t seed, int iterations, int seeds, bool baseline) {
  std::vector<ExploreRun> out;
  for (int k = 0; k < seeds; ++k) {
    ExploreRun base;
    base.target = "appendix-a";
    base.base_seed = seed + static_cast<std::uint64_t>(k);
    base.iterations = iterations;
    base.baseline = baseline;
    seed_runs(study, quick, base, out);
  }
  return out;
}

namespace {

void seed_runs(Study study, bool quick, const ExploreRun& base, std::vector<ExploreRun>& out) {
  if (study != Study::grid) {
    const std::vector<double> wm = quick ? std::vector<double>{1e-3, 1e1} : kWeights;
    const std::vector<double> we = quick ? std::vector<double>{0, 1e-1} : kWeights;
    const std::vector<double> wb = quick ? std::vector<double>{0, 1e-1} : kWeights;
    for (double m : wm)
      for (double e : we)
        for (double b : wb) {
          ExploreRun r = base;
          r.study = "weights";
          r.w_m = m, r.w_e = e, r.w_b = b;
          out.push_back(r);
        }
  }
  if (study != Study::weights) {
    const std::vector<int> pts = quick ? std::vector<int>{10, 100} : kPoints;
    const std::vector<std::string> types = kKeyTypes;
    const std::vector<std::string> places = quick ? std::vector<std::string>{"start", "3"} : kPlacements;
    const std::vector<std::string> real = quick ? std::vector<std::string>{"physical", "nonsensical"} : kRealism;
    for (fit::KeyMode m : {fit::KeyMode::soft, fit::KeyMode::exact})
      for (int n : pts)
        for (const std::string& t : types)
          for (const std::string& p : places)
            for (const std::string& q : real) {
              ExploreRun r = base;
              r.study = "grid";
              r.keys = m;
              r.collocation = n;
              r.key_type = t, r.placement = p, r.realism = q;
              r.learn_stiffness = true;
              out.push_back(r);
            }
  }
}

}  // namespace

Eigen::Vector3d appendix_a(double t) { return kX0 * std::cos(kOmega * t) + kV0 / kOmega * std::sin(kOmega * t); }

fit::Problem study_problem(const ExploreRun& r) {
  fit::Problem p;
  p.start = 0, p.end = kClip;
  // The same keys for every mode and point count of a placement and realism: they are compared.
  std::mt19937_64 g(fnv1a(std::to_string(r.base_seed) + "|" + r.placement + "|" + r.realism));
  const bool position = r.key_type != "velocity", velocity = r.key_type != "position";
  for (double t : placement_times(r.placement)) {
    fit::Key k;
    k.time = t;
    Eigen::Vector3d x = appendix_a(t), v = appendix_velocity(t);
    for (int i = 0; i < 2; ++i) {  // the thesis's motion is planar: z stays 0
      const double dx = symmetric_unit(g), dv = symmetric_unit(g);
      if (r.realism == "perturbed") x[i] += kPerturbation * kAmplitude * dx, v[i] += kPerturbation * kAmplitude * dv;
      if (r.realism == "nonsensical") x[i] = kAmplitude * dx, v[i] = kAmplitude * dv;
    }
    if (position) k.position = x;
    if (velocity) k.velocity = v;
    p.keys.push_back(k);
  }
  return p;
}

ExploreRow run_one(const ExploreRun& run, const fit::Problem* problem, double fit_seconds) {
  return fit_run(run, problem, fit_seconds).row;
}

std::string rows_csv(const std::vector<ExploreRow>& rows) {
  std::string out;
  for (const RunColumn& c : run_columns()) out += (out.empty() ? "" : ",") + c.name;
  out += "\n";
  for (const ExploreRow& r : rows) {
    bool first = true;
    for (const RunColumn& c : run_columns()) out += (first ? "" : ",") + csv_field(c.text(r)), first = false;
    out += "\n";
  }
  return out;
}

std::vector<ExploreRow> parse_rows_csv(const std::string& text, const std::string& where) {
  const auto recs = csv_records(text, where);
  if (recs.empty()) return {};
  std::map<std::string, std::size_t> col;
  for (std::size_t i = 0; i < recs[0].size(); ++i) col[recs[0][i]] = i;
  for (const RunColumn& c : run_columns())
    if (!col.count(c.name)) fail(Exit::bad_input, where + ": no column '" + c.name + "' (not a runs.csv of this pinnbake explore: use a new folder)");
  std::vector<ExploreRow> out;
  for (std::size_t n = 1; n < recs.size(); ++n) {
    const auto& f = recs[n];
    const std::string at = where + ": row " + std::to_string(n);
    if (f.size() != recs[0].size()) fail(Exit::bad_input, at + ": " + std::to_string(f.size()) + " fields, the header has " + std::to_string(recs[0].size()));
    ExploreRow r;
    for (const RunColumn& c : run_columns())
      if (c.read) c.read(r, f[col.at(c.name)], at + ": " + c.name);
    const std::string& id = f[col.at("id")];
    if (r.run.id() != id) fail(Exit::bad_input, at + ": id '" + id + "' does not match its settings");
    out.push_back(r);
  }
  return out;
}

std::string rows_json(const std::vector<ExploreRow>& rows) {
  nlohmann::json a = nlohmann::json::array();
  for (const ExploreRow& r : rows) {
    nlohmann::json o = nlohmann::json::object();
    for (const RunColumn& c : run_columns()) o[c.name] = c.json(r);
    a.push_back(std::move(o));
  }
  return nlohmann::json{{"runs", a}}.dump(1) + "\n";
}

std::string findings_markdown(const std::vector<ExploreRow>& rows) {
  if (!rows.empty() && std::all_of(rows.begin(), rows.end(), [](const ExploreRow& r) { return r.run.study == "node"; }))
    return "# pinnbake explore: settings ranked per node\n\n" + ranking_text(rows);
  std::vector<ExploreRow> study_rows;
  for (const ExploreRow& r : rows)
    if (r.run.study != "node") study_rows.push_back(r);
  const std::vector<std::uint64_t> seeds = seeds_of(study_rows);
  // The rows of each seed, in the seeds' order.
  std::vector<std::vector<ExploreRow>> by_seed(seeds.size());
  for (const ExploreRow& r : study_rows)
    by_seed[static_cast<std::size_t>(std::find(seeds.begin(), seeds.end(), r.run.base_seed) - seeds.begin())].push_back(r);
  // One number per seed, then its spread.
  auto over = [&](auto per_seed) {
    std::vector<double> v;
    for (const auto& rs : by_seed) v.push_back(per_seed(rs));
    return v;
  };
  auto runs_per_seed = [&](auto pred) {
    return spread(over([&](const std::vector<ExploreRow>& rs) { return static_cast<double>(select(rs, pred).size()); }));
  };

  std::ostringstream o;
  o << "# pinnbake explore: the thesis's findings, measured\n\n"
       "Path: "
    << path_text(study_rows) << ". Over " << seeds_text(seeds)
    << ": every setting ran once per seed (the seed sets the network's start and the perturbed and nonsensical keys). "
       "Each figure is its median over the seeds, with the min and max over the seeds in brackets where they differ; a "
       "verdict is stated only where every seed gives it, else it says \"varies\".\n\n"
       "Errors are against the analytic appendix-A trajectory x(t) = x0 cos t + v0 sin t over [0, 3] s "
       "(scene scale: the largest key distance from the anchor, ~5.8 m on the physical path). "
       "Medians within a seed are over the runs named; every run is a row of runs.csv.\n\n";
  std::map<std::string, int> status;
  for (const ExploreRow& r : study_rows) ++status[r.run.study + " " + r.status];
  o << "Runs (all seeds):";
  for (const auto& [k, v] : status) o << " " << k << " " << v << ";";
  o << "\n\n";

  // 1. Weights.
  const bool any_weights = std::any_of(study_rows.begin(), study_rows.end(), [](const ExploreRow& r) { return r.run.study == "weights"; });
  o << "## 1. Best loss weights (thesis: w_b 1e-1, w_m 1e-3, w_e 0; study 1, soft keys)\n\n";
  if (!any_weights) {
    o << "Not measured in this run (`--study weights` or `all`).\n\n";
  } else {
    // Per seed: the weights ranked by RMS error; the thesis's rank; whether it is within 2x of the best (a
    // factor 2 is well inside the spread of the grid, which spans decades).
    std::vector<int> states;
    std::vector<double> thesis_rank, thesis_error, best_error, capped, defined;
    std::map<std::string, std::vector<double>> errors, max_errors, misses, ranks;  // weights -> per seed
    std::vector<std::string> order;                                                // weights, first seen
    for (const auto& rs : by_seed) {
      auto w = select(rs, [](const ExploreRow& r) { return r.run.study == "weights"; });
      std::stable_sort(w.begin(), w.end(), [](const ExploreRow* a, const ExploreRow* b) { return a->rms_error < b->rms_error; });
      const ExploreRow* thesis = nullptr;
      for (std::size_t i = 0; i < w.size(); ++i) {
        const ExploreRow& r = *w[i];
        const std::string k = weights_text(r.run.w_m, r.run.w_e, r.run.w_b);
        if (!errors.count(k)) order.push_back(k);
        errors[k].push_back(r.rms_error), max_errors[k].push_back(r.max_error), misses[k].push_back(r.max_key_miss);
        ranks[k].push_back(static_cast<double>(i) + 1);
        if (r.run.w_m == 1e-3 && r.run.w_e == 0 && r.run.w_b == 1e-1) thesis = &r, thesis_rank.push_back(static_cast<double>(i) + 1);
      }
      if (w.empty()) {
        states.push_back(-1);
        continue;
      }
      best_error.push_back(w.front()->rms_error);
      thesis_error.push_back(thesis ? thesis->rms_error : NAN);
      capped.push_back(static_cast<double>(std::count_if(w.begin(), w.end(), [](const ExploreRow* r) { return r->status == "capped"; })));
      defined.push_back(static_cast<double>(w.size()));
      states.push_back(seed_state(thesis != nullptr, thesis && thesis->rms_error <= 2 * w.front()->rms_error));
    }
    std::stable_sort(order.begin(), order.end(), [&](const std::string& a, const std::string& b) { return median(ranks[a]) < median(ranks[b]); });
    const std::string thesis_key = weights_text(1e-3, 0, 1e-1);
    o << "Ranked by median rank over the seeds (rank 1: the lowest RMS error on that seed).\n\n"
         "| median rank | weights | rank per seed | RMS error (m) | max error (m) | max key miss (m) |\n|---|---|---|---|---|---|\n";
    auto line = [&](std::size_t i, const std::string& k, const std::string& label) {
      std::string per;
      for (double r : ranks[k]) per += (per.empty() ? "" : ", ") + g3(r);
      o << "| " << (i ? std::to_string(i) : g3(median(ranks[k]))) << " | " << label << " | " << per << " | " << spread(errors[k]) << " | "
        << spread(max_errors[k]) << " | " << spread(misses[k]) << " |\n";
    };
    for (std::size_t i = 0; i < order.size() && i < 5; ++i) line(i + 1, order[i], order[i]);
    if (errors.count(thesis_key)) line(0, thesis_key, "thesis: " + thesis_key);
    std::string rank_list;
    for (double r : thesis_rank) rank_list += (rank_list.empty() ? "" : ", ") + g3(r);
    o << "\n**Soft: " << verdict_over(states) << "** (" << spread(defined) << " defined runs per seed, " << spread(capped)
      << " stopped by the iteration cap; thesis weights rank " << (rank_list.empty() ? "n/a" : rank_list) << " over the seeds, RMS error "
      << spread(thesis_error) << " m vs the best " << spread(best_error) << " m; holds = within 2x of the best on the seed). "
      << "**Exact: not applicable**: w_b weighs only the soft key penalty; exact keys hold whatever the weights, "
         "so only w_m : w_e matters there. w_e is the energy residual L_e (thesis eq. 12), a real term in pinnbake.\n\n";
  }

  // 2. Points.
  o << "## 2. 10 collocation points preview, 100 final (study 2, physical keys)\n\n"
       "Over the physical runs with enough keys to identify the stiffness (3 or more key values per coordinate; see "
       "section 6) and where the point counts differ (pinnbake raises them to 8 per key interval: with 13 or more "
       "keys 10 and 100 points are the same; runs.csv `points`).\n\n";
  o << "| keys | points | runs per seed | median RMS error (m) | worst RMS error (m) | median seconds |\n|---|---|---|---|---|---|\n";
  std::string verdicts;
  for (fit::KeyMode m : {fit::KeyMode::soft, fit::KeyMode::exact}) {
    auto group = [=](int n) {
      return [=](const ExploreRow& r) {
        return r.run.study == "grid" && r.run.keys == m && r.run.collocation == n && r.run.realism == "physical" && identifiable(r) &&
               points_differ(r);
      };
    };
    auto med_error = [&](int n) {
      return over([&](const std::vector<ExploreRow>& rs) { return median(column(select(rs, group(n)), [](const ExploreRow& r) { return r.rms_error; })); });
    };
    for (int n : kPoints) {
      const std::vector<double> e = med_error(n);
      if (std::none_of(e.begin(), e.end(), [](double x) { return std::isfinite(x); })) continue;
      o << "| " << fit::to_string(m) << " | " << n << " | " << runs_per_seed(group(n)) << " | " << spread(e) << " | "
        << spread(over([&](const std::vector<ExploreRow>& rs) { return max_of(column(select(rs, group(n)), [](const ExploreRow& r) { return r.rms_error; })); }))
        << " | "
        << spread(over([&](const std::vector<ExploreRow>& rs) { return median(column(select(rs, group(n)), [](const ExploreRow& r) { return r.seconds; })); }))
        << " |\n";
    }
    const std::vector<double> e10 = med_error(10), e100 = med_error(100);
    std::vector<int> states;
    for (std::size_t k = 0; k < seeds.size(); ++k)
      states.push_back(seed_state(std::isfinite(e10[k]) && std::isfinite(e100[k]), e100[k] < e10[k]));
    verdicts += "**" + mode_title(m) + ": " + verdict_over(states) + "** (100 points " + spread(e100) + " m vs 10 points " + spread(e10) +
                " m median RMS error; holds = 100 points lower on the seed). ";
  }
  o << "\n" << verdicts << "\n\n";

  // 3. Keys off physical paths.
  o << "## 3. Keys off a physical path are missed (soft) / hit (exact)\n\n"
       "Position misses over the runs with position keys, velocity misses over the runs with velocity keys (speed "
       "scale: the largest key speed).\n\n"
       "| keys | realism | runs per seed | median max key miss (m) | worst key miss (m) | worst / scene scale | median max velocity miss (m/s) | "
       "worst / speed scale |\n|---|---|---|---|---|---|---|---|\n";
  verdicts.clear();
  for (fit::KeyMode m : {fit::KeyMode::soft, fit::KeyMode::exact}) {
    std::vector<int> states;
    std::vector<double> off_median, off_velocity, worst_rel, worst_velocity;
    for (const auto& rs : by_seed) {
      double om = NAN, ov = NAN, wr = NAN, wv = NAN;
      bool measured = false;
      for (const std::string& q : kRealism) {
        const auto g = select(rs, [&](const ExploreRow& r) { return r.run.study == "grid" && r.run.keys == m && r.run.realism == q; });
        if (g.empty()) continue;
        const double rel = max_of(column(g, rel_miss)), vrel = max_of(column(g, rel_velocity_miss));
        if (q == "nonsensical") om = median(column(g, rel_miss)), ov = median(column(g, rel_velocity_miss)), measured = true;
        wr = std::isfinite(wr) ? std::max(wr, rel) : rel;
        wv = std::isfinite(wv) ? std::max(wv, vrel) : vrel;
      }
      off_median.push_back(om), off_velocity.push_back(ov), worst_rel.push_back(wr), worst_velocity.push_back(wv);
      states.push_back(m == fit::KeyMode::soft ? seed_state(measured, om > kHitFraction)
                                               : seed_state(measured, wr <= 1e-9 && !(wv > 1e-9)));
    }
    for (const std::string& q : kRealism) {
      auto pred = [&](const ExploreRow& r) { return r.run.study == "grid" && r.run.keys == m && r.run.realism == q; };
      auto stat = [&](auto reduce, auto metric) {
        return spread(over([&](const std::vector<ExploreRow>& rs) { return reduce(column(select(rs, pred), metric)); }));
      };
      const auto med = [](const std::vector<double>& v) { return median(v); };
      if (std::all_of(by_seed.begin(), by_seed.end(), [&](const std::vector<ExploreRow>& rs) { return select(rs, pred).empty(); })) continue;
      o << "| " << fit::to_string(m) << " | " << q << " | " << runs_per_seed(pred) << " | "
        << stat(med, [](const ExploreRow& r) { return r.max_key_miss; }) << " | " << stat(max_of, [](const ExploreRow& r) { return r.max_key_miss; })
        << " | " << stat(max_of, rel_miss) << " | " << stat(med, [](const ExploreRow& r) { return r.max_velocity_miss; }) << " | "
        << stat(max_of, rel_velocity_miss) << " |\n";
    }
    if (m == fit::KeyMode::soft)
      verdicts += std::string("**Soft: ") + verdict_over(states) + "** (nonsensical keys: median miss " + spread(off_median) +
                  " of the scene scale, velocities " + spread(off_velocity) + " of the speed scale; holds = above " + g3(kHitFraction) + "). ";
    else
      verdicts += std::string("**Exact: keys are hit**: ") + verdict_over(states) + " (worst miss " + spread(worst_rel) +
                  " of the scene scale, velocities " + spread(worst_velocity) +
                  " of the speed scale, over every realism; the thesis's limitation is gone). ";
  }
  o << "\n" << verdicts << "\n\n";

  // 4. Key type.
  o << "## 4. Key type (position, velocity, both) has little effect (physical keys)\n\n"
       "Over the physical runs with 3 or more keys (where every key type identifies the stiffness). Velocity keys are "
       "velocity-only: the analytic velocity at the placement's times, no position; the spring's anchor sets the "
       "position level.\n\n"
       "| keys | key type | runs per seed | median RMS error (m) |\n|---|---|---|---|\n";
  verdicts.clear();
  for (fit::KeyMode m : {fit::KeyMode::soft, fit::KeyMode::exact}) {
    std::map<std::string, std::vector<double>> med;  // key type -> per seed
    for (const std::string& t : kKeyTypes) {
      auto pred = [&](const ExploreRow& r) {
        return r.run.study == "grid" && r.run.keys == m && r.run.key_type == t && r.run.realism == "physical" && r.key_count >= 3;
      };
      med[t] = over([&](const std::vector<ExploreRow>& rs) { return median(column(select(rs, pred), [](const ExploreRow& r) { return r.rms_error; })); });
      if (std::none_of(med[t].begin(), med[t].end(), [](double x) { return std::isfinite(x); })) continue;
      o << "| " << fit::to_string(m) << " | " << t << " | " << runs_per_seed(pred) << " | " << spread(med[t]) << " |\n";
    }
    // "Little effect": the medians within a factor 2 of each other, on the seed.
    std::vector<int> states;
    std::vector<double> ratio;
    for (std::size_t k = 0; k < seeds.size(); ++k) {
      double lo = INFINITY, hi = 0;
      bool measured = true;
      for (const std::string& t : kKeyTypes) {
        const double e = med[t][k];
        if (!std::isfinite(e)) measured = false;
        else lo = std::min(lo, e), hi = std::max(hi, e);
      }
      ratio.push_back(measured ? hi / lo : NAN);
      states.push_back(seed_state(measured, hi / lo <= 2));
    }
    verdicts += "**" + mode_title(m) + ": " + verdict_over(states) + "** (position " + spread(med["position"]) + " m, velocity " +
                spread(med["velocity"]) + " m, both " + spread(med["both"]) + " m: largest / smallest median " + spread(ratio) +
                "; holds = within 2x on the seed). ";
  }
  o << "\n" << verdicts << "\n\n";

  // 5. One to three position keys.
  o << "## 5. One to three position keys are reliable (met by the fit)\n\n"
       "| keys | realism | runs per seed | worst key miss (m) | worst / scene scale |\n|---|---|---|---|---|\n";
  verdicts.clear();
  for (fit::KeyMode m : {fit::KeyMode::soft, fit::KeyMode::exact}) {
    auto pred = [&](const std::string& q) {
      return [&, q](const ExploreRow& r) {
        return r.run.study == "grid" && r.run.keys == m && r.run.key_type == "position" && r.key_count <= 3 && r.run.realism == q;
      };
    };
    std::vector<double> worst(seeds.size(), NAN);
    for (const std::string& q : kRealism) {
      const std::vector<double> rel = over([&](const std::vector<ExploreRow>& rs) { return max_of(column(select(rs, pred(q)), rel_miss)); });
      if (std::none_of(rel.begin(), rel.end(), [](double x) { return std::isfinite(x); })) continue;
      if (q != "nonsensical")
        for (std::size_t k = 0; k < seeds.size(); ++k)
          if (std::isfinite(rel[k])) worst[k] = std::isfinite(worst[k]) ? std::max(worst[k], rel[k]) : rel[k];
      o << "| " << fit::to_string(m) << " | " << q << " | " << runs_per_seed(pred(q)) << " | "
        << spread(over([&](const std::vector<ExploreRow>& rs) { return max_of(column(select(rs, pred(q)), [](const ExploreRow& r) { return r.max_key_miss; })); }))
        << " | " << spread(rel) << " |\n";
    }
    std::vector<int> states;
    for (double w : worst) states.push_back(seed_state(std::isfinite(w), w <= kHitFraction));
    verdicts += "**" + mode_title(m) + ": " + verdict_over(states) + "** (worst miss " + spread(worst) +
                " of the scene scale over 1-3 physical or perturbed position keys; holds = within " + g3(kHitFraction) +
                " on the seed; nonsensical keys are listed, the thesis's claim is about plausible ones). ";
  }
  o << "\n" << verdicts << "\n\n";

  // 6. Identifiability: only omega^2 = k/m shows in the motion, and only with enough keys.
  o << "## 6. Learned stiffness needs enough keys (pinnbake's finding, not the thesis's)\n\n"
       "| keys | key values per coordinate | runs per seed | median abs(omega - 1 rad/s) | median RMS error (m) |\n|---|---|---|---|---|\n";
  verdicts.clear();
  for (fit::KeyMode m : {fit::KeyMode::soft, fit::KeyMode::exact}) {
    std::vector<double> few, enough;
    for (bool id : {false, true}) {
      auto pred = [&, id](const ExploreRow& r) {
        return r.run.study == "grid" && r.run.keys == m && r.run.realism == "physical" && identifiable(r) == id;
      };
      const std::vector<double> dw = over([&](const std::vector<ExploreRow>& rs) {
        return median(column(select(rs, pred), [](const ExploreRow& r) { return std::abs(r.omega - kOmega); }));
      });
      if (std::none_of(dw.begin(), dw.end(), [](double x) { return std::isfinite(x); })) continue;
      (id ? enough : few) = dw;
      o << "| " << fit::to_string(m) << " | " << (id ? ">= 3" : "< 3 (one key, or two keys without both position and velocity)") << " | "
        << runs_per_seed(pred) << " | " << spread(dw) << " | "
        << spread(over([&](const std::vector<ExploreRow>& rs) { return median(column(select(rs, pred), [](const ExploreRow& r) { return r.rms_error; })); }))
        << " |\n";
    }
    verdicts += "**" + mode_title(m) + "**: omega off by " + spread(few) + " rad/s (median) with fewer than 3 key values per coordinate, " +
                spread(enough) + " rad/s with 3 or more. ";
  }
  o << "\n" << verdicts
    << "With one key (x0 and v0 included) every omega has an exact solution through it, so the loss cannot tell "
       "them apart: omega ends wherever the fit leaves it, and every run here starts at the true k / m = 100 / 100 "
       "(as the thesis's did), so a small error with fewer than 3 key values says nothing about a real node's keys. "
       "Give a node with one key a fixed stiffness (`--learn-stiffness off --stiffness K`).\n";
  if (std::any_of(rows.begin(), rows.end(), [](const ExploreRow& r) { return r.run.study == "node"; }))
    o << "\n# Node settings\n\n" << ranking_text(rows);
  return o.str();
}

std::vector<std::pair<std::string, std::string>> heatmaps(const std::vector<ExploreRow>& rows) {
  std::vector<std::pair<std::string, std::string>> out;
  auto finite_any = [](const std::vector<double>& v) { return std::any_of(v.begin(), v.end(), [](double x) { return std::isfinite(x); }); };
  auto wlabel = [](double v) { return v == 0 ? std::string("0") : g3(v); };
  {
    diag::HeatMap m;
    m.title = "Study 1: loss weights (soft keys, appendix A)";
    m.subtitle = "log10 RMS position error (m) vs the analytic trajectory over [0, 3] s, median over the seeds; grey: undefined";
    m.row_title = "w_m, w_e";
    m.column_title = "w_b";
    m.value_label = "log10 RMS error (m)";
    for (double b : kWeights) m.columns.push_back(wlabel(b));
    for (double wm : kWeights)
      for (double we : kWeights) {
        m.rows.push_back(wlabel(wm) + ", " + wlabel(we));
        for (double b : kWeights) {
          std::vector<double> v;  // one per seed: the cell is their median
          for (const ExploreRow& r : rows)
            if (r.run.study == "weights" && fitted(r) && r.run.w_m == wm && r.run.w_e == we && r.run.w_b == b) v.push_back(std::log10(r.rms_error));
          m.values.push_back(median(v));
        }
      }
    if (finite_any(m.values)) out.emplace_back("weights-rms-error.svg", diag::heatmap_svg(m));
  }
  for (fit::KeyMode mode : {fit::KeyMode::soft, fit::KeyMode::exact})
    for (const std::string& type : kKeyTypes)
      for (bool miss : {false, true}) {
        diag::HeatMap m;
        const std::string k = fit::to_string(mode);
        // Velocity-only keys have no position to miss: their map shows the velocity miss.
        const bool velocity = type == "velocity";
        const std::string what = velocity ? "velocity miss" : "key miss";
        m.title = "Study 2, " + k + " keys, " + type + " keys: " + (miss ? "worst " + what : std::string("RMS error"));
        m.subtitle = miss ? "log10 (worst " + what + " / " + (velocity ? "speed" : "scene") + " scale), floored at 1e-16, median over the seeds"
                          : "log10 RMS position error (m) vs the analytic trajectory, median over the seeds";
        m.row_title = "realism, points";
        m.column_title = "key placement";
        m.value_label = miss ? "log10 " + what + " / scale" : "log10 RMS error (m)";
        m.columns = kPlacements;
        for (const std::string& q : kRealism)
          for (int n : kPoints) {
            m.rows.push_back(q + ", " + std::to_string(n));
            for (const std::string& p : kPlacements) {
              std::vector<double> v;  // one per seed: the cell is their median
              for (const ExploreRow& r : rows)
                if (r.run.study == "grid" && fitted(r) && r.run.keys == mode && r.run.key_type == type && r.run.realism == q &&
                    r.run.collocation == n && r.run.placement == p)
                  v.push_back(miss ? std::log10(std::max(velocity ? rel_velocity_miss(r) : rel_miss(r), kMissFloor)) : std::log10(r.rms_error));
              m.values.push_back(median(v));
            }
          }
        if (finite_any(m.values)) out.emplace_back("grid-" + k + "-" + type + (miss ? "-key-miss.svg" : "-rms-error.svg"), diag::heatmap_svg(m));
      }
  return out;
}

ExploreSummary explore(const ExploreOptions& o, const ExploreProgress& progress) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::create_directories(o.output, ec);
  if (ec) fail(Exit::io, o.output + ": cannot create the folder: " + ec.message());
  const std::string csv_path = (fs::path(o.output) / "runs.csv").string();

  // The runs, and node mode's keys.
  std::vector<ExploreRun> plan;
  std::map<std::string, fit::Problem> problems;  // node mode: target -> keys
  if (!o.scene.empty()) {
    const gltf::Asset asset = gltf::load(o.scene);
    gltf::require_valid(asset);
    const std::vector<gltf::Track> tracks = gltf::extract_tracks(asset);
    Diagnostics diag;
    for (int i : bake::select_tracks(asset, tracks, o.nodes, {gltf::Path::translation}, diag)) {
      NodeSettings s;
      const gltf::Track& t = tracks[static_cast<std::size_t>(i)];
      const std::string target = bake::node_label(asset, t.node) + " " + t.where();
      problems[target] = bake::make_problem(asset, t, s, diag);
      for (const ExploreRun& r : node_runs(target, o)) plan.push_back(r);
    }
    if (plan.empty()) fail(Exit::usage, o.scene + ": no translation track with two or more keys selected");
  } else {
    plan = plan_runs(o.study, o.quick, o.seed, o.iterations, o.seeds, !o.network_alone);
  }

  ExploreSummary sum;
  std::map<std::string, ExploreRow> done;
  if (fs::exists(csv_path))
    for (ExploreRow& r : parse_rows_csv(read_file(csv_path), csv_path)) done[r.run.id()] = std::move(r);
  std::vector<ExploreRun> todo;
  for (const ExploreRun& r : plan)
    if (done.count(r.id())) ++sum.reused;
    else todo.push_back(r);

  const std::map<std::string, int> order = canonical_order(o);
  auto sorted_rows = [&] {
    std::vector<ExploreRow> rows;
    for (const auto& [id, r] : done) rows.push_back(r);
    auto rank = [&](const ExploreRow& r) {
      const auto it = order.find(r.run.id());
      return it == order.end() ? static_cast<int>(order.size()) : it->second;
    };
    std::stable_sort(rows.begin(), rows.end(), [&](const ExploreRow& a, const ExploreRow& b) { return rank(a) < rank(b); });
    return rows;
  };

  std::mutex mu;
  int finished = 0;
  auto last_write = std::chrono::steady_clock::now();
  if (progress) progress(0, static_cast<int>(todo.size()));
  parallel_for(o.jobs > 0 ? o.jobs : hardware_jobs(), static_cast<int>(todo.size()), [&](int i) {
    const ExploreRun& r = todo[static_cast<std::size_t>(i)];
    const auto it = problems.find(r.target);
    ExploreRow row = run_one(r, r.study == "node" ? &it->second : nullptr, o.fit_seconds);
    const std::lock_guard<std::mutex> lock(mu);
    done[r.id()] = std::move(row);
    ++finished;
    if (progress) progress(finished, static_cast<int>(todo.size()));
    // A checkpoint, so an interrupted study resumes where it stopped.
    if (std::chrono::steady_clock::now() - last_write > std::chrono::duration<double>(kCheckpointSeconds)) {
      write_file_atomic(csv_path, rows_csv(sorted_rows()));
      last_write = std::chrono::steady_clock::now();
    }
  });
  sum.ran = static_cast<int>(todo.size());
  sum.rows = sorted_rows();

  auto write = [&](const std::string& name, const std::string& bytes) {
    const std::string path = (fs::path(o.output) / name).string();
    write_file_atomic(path, bytes);
    sum.written.push_back(path);
  };
  write("runs.csv", rows_csv(sum.rows));
  write("runs.json", rows_json(sum.rows));
  // The findings, figures and ranking are this plan's: rows an earlier explore left in the folder with other
  // settings (another path, iteration cap or seeds) stay in runs.csv but are not mixed into them.
  std::set<std::string> planned;
  for (const ExploreRun& r : plan) planned.insert(r.id());
  std::vector<ExploreRow> mine;
  for (const ExploreRow& r : sum.rows)
    if (planned.count(r.run.id())) mine.push_back(r);
  write("FINDINGS.md", findings_markdown(mine));
  for (const auto& [name, svg] : heatmaps(mine)) write(name, svg);

  // Trajectories of representative runs, fitted again (deterministic: the same row) for their curves.
  std::vector<std::pair<std::string, ExploreRun>> picks;
  if (problems.empty()) {
    for (const Representative& rep : representatives())
      for (const ExploreRow& r : mine)
        if (rep.pick(r.run) && fitted(r)) {
          picks.emplace_back(rep.file + "\n" + rep.title, r.run);
          break;
        }
  } else {
    for (const auto& [target, p] : problems) {
      const NodeRanking nr = rank_node(mine, target);
      if (!nr.settings.empty())
        picks.emplace_back("trajectory-" + file_stem(target) + ".svg\n" + target + ": best settings (seed " +
                               std::to_string(nr.settings.front().any().run.base_seed) + ")",
                           nr.settings.front().any().run);
    }
  }
  std::vector<std::string> svgs(picks.size());
  parallel_for(o.jobs > 0 ? o.jobs : hardware_jobs(), static_cast<int>(picks.size()), [&](int i) {
    const auto& [label, run] = picks[static_cast<std::size_t>(i)];
    const auto it = problems.find(run.target);
    const Fitted f = fit_run(run, it == problems.end() ? nullptr : &it->second, o.fit_seconds);
    if (f.curve) svgs[static_cast<std::size_t>(i)] = trajectory_svg(f, label.substr(label.find('\n') + 1));
  });
  for (std::size_t i = 0; i < picks.size(); ++i)
    if (!svgs[i].empty()) write(picks[i].first.substr(0, picks[i].first.find('\n')), svgs[i]);
  if (!problems.empty()) sum.ranking = ranking_text(mine);
  return sum;
}

}  // namespace pinnbake::explore
