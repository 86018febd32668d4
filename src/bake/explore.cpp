#include "bake/explore.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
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

namespace pinnbake::bake {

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
  // The study measures the network as the thesis trains it: the free-oscillation baseline alone already
  // solves its one-key problems exactly, whatever the setting under study.
  s.baseline = false;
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
  row.iterations = rep.adam_iterations + rep.lbfgs_iterations;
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

const char* verdict(bool measured, bool holds) { return !measured ? "not measured" : holds ? "holds" : "does not hold"; }

// --- node mode ------------------------------------------------------------------------------------

std::vector<ExploreRun> node_runs(const std::string& target, std::uint64_t seed, int iterations) {
  std::vector<ExploreRun> out;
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
          r.base_seed = seed;
          r.iterations = iterations;
          out.push_back(r);
        }
  return out;
}

// Hits first (every key within kHitFraction of the scale), by residual; then the misses by key miss.
std::vector<const ExploreRow*> ranked(const std::vector<ExploreRow>& rows, const std::string& target) {
  std::vector<const ExploreRow*> out = select(rows, [&](const ExploreRow& r) { return r.run.study == "node" && r.run.target == target; });
  std::stable_sort(out.begin(), out.end(), [](const ExploreRow* a, const ExploreRow* b) {
    const bool ha = rel_miss(*a) <= kHitFraction, hb = rel_miss(*b) <= kHitFraction;
    if (ha != hb) return ha;
    return ha ? a->rms_residual < b->rms_residual : a->max_key_miss < b->max_key_miss;
  });
  return out;
}

std::string ranking_text(const std::vector<ExploreRow>& rows) {
  std::vector<std::string> targets;
  for (const ExploreRow& r : rows)
    if (r.run.study == "node" && std::find(targets.begin(), targets.end(), r.run.target) == targets.end()) targets.push_back(r.run.target);
  std::string out;
  char buf[256];
  for (const std::string& t : targets) {
    out += "## " + t + "\n\nRanked: runs that hit every key (within " + g3(kHitFraction) +
           " of the scene scale) first, by RMS momentum residual; then by worst key miss.\n\n"
           "| rank | keys | w_b | collocation (used) | learn damping | max key miss | RMS residual | omega (rad/s) | iterations | seconds | status |\n"
           "|---|---|---|---|---|---|---|---|---|---|---|\n";
    int rank = 0;
    for (const ExploreRow* r : ranked(rows, t)) {
      std::snprintf(buf, sizeof buf, "| %d | %s | %s | %d (%d) | %s | %s | %s | %s | %d | %.2f | %s |\n", ++rank, fit::to_string(r->run.keys),
                    r->run.keys == fit::KeyMode::soft ? g3(r->run.w_b).c_str() : "-", r->run.collocation, r->points,
                    on_off(r->run.learn_damping).c_str(),
                    g3(r->max_key_miss).c_str(), g3(r->rms_residual).c_str(), g3(r->omega).c_str(), r->iterations, r->seconds,
                    r->status.c_str());
      out += buf;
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

std::map<std::string, int> canonical_order(std::uint64_t seed, int iterations) {
  std::map<std::string, int> order;
  int i = 0;
  for (const ExploreRun& r : plan_runs(Study::all, false, seed, iterations)) order[r.id()] = i++;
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
      {"seed", "N", Range{0, kMaxSeed}, "base seed; each run's seed is derived from it and the run's settings",
       [](ExploreOptions& o, double x) { o.seed = static_cast<std::uint64_t>(x); },
       [](const ExploreOptions& o) { return std::to_string(o.seed); }},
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

std::string ExploreRun::id() const {
  return study + "|" + target + "|" + fit::to_string(keys) + "|" + num(w_m) + "|" + num(w_e) + "|" + num(w_b) + "|" +
         std::to_string(collocation) + "|" + key_type + "|" + placement + "|" + realism + "|" + on_off(learn_stiffness) + "|" +
         on_off(learn_damping) + "|" + std::to_string(base_seed) + "|" + std::to_string(iterations);
}

std::uint64_t ExploreRun::seed() const { return fnv1a(id()) & ((1ull << 53) - 1); }

std::vector<ExploreRun> plan_runs(Study study, bool quick, std::uint64_t seed, int iterations) {
  std::vector<ExploreRun> out;
  ExploreRun base;
  base.target = "appendix-a";
  base.base_seed = seed;
  base.iterations = iterations;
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
  return out;
}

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
  std::ostringstream o;
  o << "# pinnbake explore: the thesis's findings, measured\n\n"
       "Errors are against the analytic appendix-A trajectory x(t) = x0 cos t + v0 sin t over [0, 3] s "
       "(scene scale: the largest key distance from the anchor, ~5.8 m on the physical path). "
       "Medians are over the runs named; every run is a row of runs.csv.\n\n";
  std::map<std::string, int> status;
  for (const ExploreRow& r : rows) ++status[r.run.study + " " + r.status];
  o << "Runs:";
  for (const auto& [k, v] : status) o << " " << k << " " << v << ";";
  o << "\n\n";

  // 1. Weights.
  const auto w = select(rows, [](const ExploreRow& r) { return r.run.study == "weights"; });
  o << "## 1. Best loss weights (thesis: w_b 1e-1, w_m 1e-3, w_e 0; study 1, soft keys)\n\n";
  if (w.empty()) {
    o << "Not measured in this run (`--study weights` or `all`).\n\n";
  } else {
    std::vector<const ExploreRow*> sorted = w;
    std::stable_sort(sorted.begin(), sorted.end(), [](const ExploreRow* a, const ExploreRow* b) { return a->rms_error < b->rms_error; });
    const ExploreRow* thesis = nullptr;
    for (const ExploreRow* r : w)
      if (r->run.w_m == 1e-3 && r->run.w_e == 0 && r->run.w_b == 1e-1) thesis = r;
    int rank = 0;
    for (std::size_t i = 0; i < sorted.size(); ++i)
      if (sorted[i] == thesis) rank = static_cast<int>(i) + 1;
    const double best = sorted.front()->rms_error;
    // "Holds" when the thesis's weights are within a factor 2 of the best RMS error (a factor 2 is
    // well inside the spread of the grid, which spans decades).
    const bool holds = thesis && thesis->rms_error <= 2 * best;
    o << "| rank | weights | RMS error (m) | max error (m) | max key miss (m) | iterations |\n|---|---|---|---|---|---|\n";
    for (std::size_t i = 0; i < sorted.size() && i < 5; ++i) {
      const ExploreRow& r = *sorted[i];
      o << "| " << i + 1 << " | " << weights_text(r.run.w_m, r.run.w_e, r.run.w_b) << " | " << g3(r.rms_error) << " | "
        << g3(r.max_error) << " | " << g3(r.max_key_miss) << " | " << r.iterations << " |\n";
    }
    if (thesis)
      o << "| " << rank << " | thesis: " << weights_text(1e-3, 0, 1e-1) << " | " << g3(thesis->rms_error) << " | "
        << g3(thesis->max_error) << " | " << g3(thesis->max_key_miss) << " | " << thesis->iterations << " |\n";
    const auto capped = std::count_if(w.begin(), w.end(), [](const ExploreRow* r) { return r->status == "capped"; });
    o << "\n**Soft: " << verdict(thesis != nullptr, holds) << "** (" << w.size() << " defined runs, " << capped
      << " stopped by the iteration cap; thesis weights rank " << rank
      << ", RMS error " << g3(thesis ? thesis->rms_error : NAN) << " m vs best " << g3(best) << " m; holds = within 2x of the best). "
      << "**Exact: not applicable**: w_b weighs only the soft key penalty; exact keys hold whatever the weights, "
         "so only w_m : w_e matters there. w_e is the energy residual L_e (thesis eq. 12), a real term in pinnbake.\n\n";
  }

  // 2. Points.
  o << "## 2. 10 collocation points preview, 100 final (study 2, physical keys)\n\n"
       "Over the physical runs with enough keys to identify the stiffness (3 or more key values per coordinate; see "
       "section 6) and where the point counts differ (pinnbake raises them to 8 per key interval: with 13 or more "
       "keys 10 and 100 points are the same; runs.csv `points`).\n\n";
  o << "| keys | points | runs | median RMS error (m) | worst RMS error (m) | median seconds |\n|---|---|---|---|---|---|\n";
  std::string verdicts;
  for (fit::KeyMode m : {fit::KeyMode::soft, fit::KeyMode::exact}) {
    double e10 = NAN, e100 = NAN;
    for (int n : kPoints) {
      const auto g = select(rows, [=](const ExploreRow& r) {
        return r.run.study == "grid" && r.run.keys == m && r.run.collocation == n && r.run.realism == "physical" && identifiable(r) &&
               points_differ(r);
      });
      if (g.empty()) continue;
      const double e = median(column(g, [](const ExploreRow& r) { return r.rms_error; }));
      if (n == 10) e10 = e;
      if (n == 100) e100 = e;
      o << "| " << fit::to_string(m) << " | " << n << " | " << g.size() << " | " << g3(e) << " | "
        << g3(max_of(column(g, [](const ExploreRow& r) { return r.rms_error; }))) << " | "
        << g3(median(column(g, [](const ExploreRow& r) { return r.seconds; }))) << " |\n";
    }
    const bool measured = std::isfinite(e10) && std::isfinite(e100);
    verdicts += "**" + mode_title(m) + ": " + verdict(measured, e100 < e10) +
                "** (100 points " + g3(e100) + " m vs 10 points " + g3(e10) + " m median RMS error). ";
  }
  o << "\n" << verdicts << "\n\n";

  // 3. Keys off physical paths.
  o << "## 3. Keys off a physical path are missed (soft) / hit (exact)\n\n"
       "Position misses over the runs with position keys, velocity misses over the runs with velocity keys (speed "
       "scale: the largest key speed).\n\n"
       "| keys | realism | runs | median max key miss (m) | worst key miss (m) | worst / scene scale | median max velocity miss (m/s) | "
       "worst / speed scale |\n|---|---|---|---|---|---|---|---|\n";
  verdicts.clear();
  for (fit::KeyMode m : {fit::KeyMode::soft, fit::KeyMode::exact}) {
    double off_median = NAN, off_velocity = NAN, worst_rel = NAN, worst_velocity = NAN;
    bool measured = false;
    for (const std::string& q : kRealism) {
      const auto g = select(rows, [&](const ExploreRow& r) { return r.run.study == "grid" && r.run.keys == m && r.run.realism == q; });
      if (g.empty()) continue;
      const double med = median(column(g, [](const ExploreRow& r) { return r.max_key_miss; }));
      const double rel = max_of(column(g, rel_miss)), vrel = max_of(column(g, rel_velocity_miss));
      if (q == "nonsensical") {
        off_median = median(column(g, rel_miss)), off_velocity = median(column(g, rel_velocity_miss));
        measured = true;
      }
      worst_rel = std::isfinite(worst_rel) ? std::max(worst_rel, rel) : rel;
      worst_velocity = std::isfinite(worst_velocity) ? std::max(worst_velocity, vrel) : vrel;
      o << "| " << fit::to_string(m) << " | " << q << " | " << g.size() << " | " << g3(med) << " | "
        << g3(max_of(column(g, [](const ExploreRow& r) { return r.max_key_miss; }))) << " | " << g3(rel) << " | "
        << g3(median(column(g, [](const ExploreRow& r) { return r.max_velocity_miss; }))) << " | " << g3(vrel) << " |\n";
    }
    if (m == fit::KeyMode::soft)
      verdicts += std::string("**Soft: ") + verdict(measured, off_median > kHitFraction) + "** (nonsensical keys: median miss " +
                  g3(off_median) + " of the scene scale, velocities " + g3(off_velocity) + " of the speed scale; holds = above " +
                  g3(kHitFraction) + "). ";
    else
      verdicts += std::string("**Exact: keys are hit**: ") + verdict(measured, worst_rel <= 1e-9 && !(worst_velocity > 1e-9)) +
                  " (worst miss " + g3(worst_rel) + " of the scene scale, velocities " + g3(worst_velocity) +
                  " of the speed scale, over every realism; the thesis's limitation is gone). ";
  }
  o << "\n" << verdicts << "\n\n";

  // 4. Key type.
  o << "## 4. Key type (position, velocity, both) has little effect (physical keys)\n\n"
       "Over the physical runs with 3 or more keys (where every key type identifies the stiffness). Velocity keys are "
       "velocity-only: the analytic velocity at the placement's times, no position; the spring's anchor sets the "
       "position level.\n\n"
       "| keys | key type | runs | median RMS error (m) |\n|---|---|---|---|\n";
  verdicts.clear();
  for (fit::KeyMode m : {fit::KeyMode::soft, fit::KeyMode::exact}) {
    std::map<std::string, double> med;
    for (const std::string& t : kKeyTypes) {
      const auto g = select(rows, [&](const ExploreRow& r) {
        return r.run.study == "grid" && r.run.keys == m && r.run.key_type == t && r.run.realism == "physical" && r.key_count >= 3;
      });
      if (g.empty()) continue;
      med[t] = median(column(g, [](const ExploreRow& r) { return r.rms_error; }));
      o << "| " << fit::to_string(m) << " | " << t << " | " << g.size() << " | " << g3(med[t]) << " |\n";
    }
    const bool measured = med.size() == kKeyTypes.size();
    double lo = INFINITY, hi = 0;
    for (const auto& [t, e] : med) lo = std::min(lo, e), hi = std::max(hi, e);
    const double ratio = measured ? hi / lo : NAN;
    // "Little effect": the medians within a factor 2 of each other.
    verdicts += "**" + mode_title(m) + ": " + verdict(measured, ratio <= 2) + "** (position " + g3(med["position"]) + " m, velocity " +
                g3(med["velocity"]) + " m, both " + g3(med["both"]) + " m: largest / smallest median " + g3(ratio) +
                "; holds = within 2x). ";
  }
  o << "\n" << verdicts << "\n\n";

  // 5. One to three position keys.
  o << "## 5. One to three position keys are reliable (met by the fit)\n\n"
       "| keys | realism | runs | worst key miss (m) | worst / scene scale |\n|---|---|---|---|---|\n";
  verdicts.clear();
  for (fit::KeyMode m : {fit::KeyMode::soft, fit::KeyMode::exact}) {
    double worst = NAN;
    for (const std::string& q : kRealism) {
      const auto g = select(rows, [&](const ExploreRow& r) {
        return r.run.study == "grid" && r.run.keys == m && r.run.key_type == "position" && r.key_count <= 3 && r.run.realism == q;
      });
      if (g.empty()) continue;
      const double rel = max_of(column(g, rel_miss));
      if (q != "nonsensical") worst = std::isfinite(worst) ? std::max(worst, rel) : rel;
      o << "| " << fit::to_string(m) << " | " << q << " | " << g.size() << " | "
        << g3(max_of(column(g, [](const ExploreRow& r) { return r.max_key_miss; }))) << " | " << g3(rel) << " |\n";
    }
    verdicts += "**" + mode_title(m) + ": " + verdict(std::isfinite(worst), worst <= kHitFraction) +
                "** (worst miss " + g3(worst) + " of the scene scale over 1-3 physical or perturbed position keys; holds = within " +
                g3(kHitFraction) + "; nonsensical keys are listed, the thesis's claim is about plausible ones). ";
  }
  o << "\n" << verdicts << "\n\n";

  // 6. Identifiability (NOTES: only omega^2 = k/m shows in the motion, and only with enough keys).
  o << "## 6. Learned stiffness needs enough keys (pinnbake's finding, not the thesis's)\n\n"
       "| keys | key values per coordinate | runs | median abs(omega - 1 rad/s) | median RMS error (m) |\n|---|---|---|---|---|\n";
  verdicts.clear();
  for (fit::KeyMode m : {fit::KeyMode::soft, fit::KeyMode::exact}) {
    double few = NAN, enough = NAN;
    for (bool id : {false, true}) {
      const auto g = select(rows, [&](const ExploreRow& r) {
        return r.run.study == "grid" && r.run.keys == m && r.run.realism == "physical" && identifiable(r) == id;
      });
      if (g.empty()) continue;
      const double dw = median(column(g, [](const ExploreRow& r) { return std::abs(r.omega - kOmega); }));
      (id ? enough : few) = dw;
      o << "| " << fit::to_string(m) << " | " << (id ? ">= 3" : "< 3 (one key, or two keys without both position and velocity)")
        << " | " << g.size() << " | " << g3(dw) << " | " << g3(median(column(g, [](const ExploreRow& r) { return r.rms_error; }))) << " |\n";
    }
    verdicts += "**" + mode_title(m) + "**: omega off by " + g3(few) + " rad/s (median) with fewer than 3 key values per coordinate, " +
                g3(enough) + " rad/s with 3 or more. ";
  }
  o << "\n" << verdicts
    << "With one key (x0 and v0 included) every omega has an exact solution through it, so the loss cannot tell "
       "them apart and omega ends wherever the optimiser leaves it (all runs start at the true k / m = 100 / 100, "
       "as the thesis's did). The thesis's Adam at a learning rate of 1e-4 barely moved its start; pinnbake's L-BFGS "
       "does. Give a node with one key a fixed stiffness (`--learn-stiffness off --stiffness K`).\n";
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
    m.subtitle = "log10 RMS position error (m) vs the analytic trajectory over [0, 3] s; grey: undefined";
    m.row_title = "w_m, w_e";
    m.column_title = "w_b";
    m.value_label = "log10 RMS error (m)";
    for (double b : kWeights) m.columns.push_back(wlabel(b));
    for (double wm : kWeights)
      for (double we : kWeights) {
        m.rows.push_back(wlabel(wm) + ", " + wlabel(we));
        for (double b : kWeights) {
          double v = NAN;
          for (const ExploreRow& r : rows)
            if (r.run.study == "weights" && fitted(r) && r.run.w_m == wm && r.run.w_e == we && r.run.w_b == b) v = std::log10(r.rms_error);
          m.values.push_back(v);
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
        m.subtitle = miss ? "log10 (worst " + what + " / " + (velocity ? "speed" : "scene") + " scale), floored at 1e-16"
                          : "log10 RMS position error (m) vs the analytic trajectory";
        m.row_title = "realism, points";
        m.column_title = "key placement";
        m.value_label = miss ? "log10 " + what + " / scale" : "log10 RMS error (m)";
        m.columns = kPlacements;
        for (const std::string& q : kRealism)
          for (int n : kPoints) {
            m.rows.push_back(q + ", " + std::to_string(n));
            for (const std::string& p : kPlacements) {
              double v = NAN;
              for (const ExploreRow& r : rows)
                if (r.run.study == "grid" && fitted(r) && r.run.keys == mode && r.run.key_type == type && r.run.realism == q &&
                    r.run.collocation == n && r.run.placement == p)
                  v = miss ? std::log10(std::max(velocity ? rel_velocity_miss(r) : rel_miss(r), kMissFloor)) : std::log10(r.rms_error);
              m.values.push_back(v);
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
    for (int i : select_tracks(asset, tracks, o.nodes, {gltf::Path::translation}, diag)) {
      NodeSettings s;
      const gltf::Track& t = tracks[static_cast<std::size_t>(i)];
      const std::string target = node_label(asset, t.node) + " " + t.where();
      problems[target] = make_problem(asset, t, s, diag);
      for (const ExploreRun& r : node_runs(target, o.seed, o.iterations)) plan.push_back(r);
    }
    if (plan.empty()) fail(Exit::usage, o.scene + ": no translation track with two or more keys selected");
  } else {
    plan = plan_runs(o.study, o.quick, o.seed, o.iterations);
  }

  ExploreSummary sum;
  std::map<std::string, ExploreRow> done;
  if (fs::exists(csv_path))
    for (ExploreRow& r : parse_rows_csv(read_file(csv_path), csv_path)) done[r.run.id()] = std::move(r);
  std::vector<ExploreRun> todo;
  for (const ExploreRun& r : plan)
    if (done.count(r.id())) ++sum.reused;
    else todo.push_back(r);

  const std::map<std::string, int> order = canonical_order(o.seed, o.iterations);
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
  write("FINDINGS.md", findings_markdown(sum.rows));
  for (const auto& [name, svg] : heatmaps(sum.rows)) write(name, svg);

  // Trajectories of representative runs, fitted again (deterministic: the same row) for their curves.
  std::vector<std::pair<std::string, ExploreRun>> picks;
  if (problems.empty()) {
    for (const Representative& rep : representatives())
      for (const ExploreRow& r : sum.rows)
        if (rep.pick(r.run) && fitted(r)) {
          picks.emplace_back(rep.file + "\n" + rep.title, r.run);
          break;
        }
  } else {
    for (const auto& [target, p] : problems) {
      const auto best = ranked(sum.rows, target);
      if (!best.empty()) picks.emplace_back("trajectory-" + file_stem(target) + ".svg\n" + target + ": best settings", best.front()->run);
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
  if (!problems.empty()) sum.ranking = ranking_text(sum.rows);
  return sum;
}

}  // namespace pinnbake::bake
