// The trainers against the true optimum: bakes tools/corpus.h's tracks (keys on no single spring) with each
// optimiser (variable projection, the default, and L-BFGS, FitSettings::optimizer) and judges every fit
// against the oracle (fit/oracle.h): the optimum of the same objective, whose search starts at the
// parameters the fit learned and from a scan of its own, and keeps the lowest minimum.
//   train_bench [tracks per kind = 4] [rotation tracks per kind = 2] [--only NAME[,NAME...]] [--peer PATH]
//               [--peer-tracks N = 2] [--peer-iters N] [--time R [--no-diagnostics]] [--sparse N]
// --only keeps the tracks whose name contains one of the comma-separated strings (e.g. --only hand-placed).
// --sparse N: instead of the corpus, N tracks of what animators key (tools/corpus.h sparse_tracks: two
// springs superposed, 6 to 8 keys over 2 to 3.5 s), every one a peer-objective track.
// Per optimiser: fit time (the report's seconds; median, p95), iterations (median, max), fits capped, why the fits ended (the report's stop), the
// curve's largest distance from the oracle's over the clip in units of the keys' extent S (median, max,
// count within 1e-4), the learned stiffness's distance from the oracle's relative to it (dk), and the
// learned damping's distance from the oracle's as a fraction of critical damping 2 omega, or of
// kDampingFloor where that is larger (dc: a relative measure is ill-posed where the oracle's damping is
// near 0, as on the undamped hand-placed tracks); the
// oracle's own seconds per track. The oracle's search runs on its default grid; the curve it is judged
// against is then solved at the optimum's physics on kOracleCurveCells.
// --time R: only the default trainer's fit time, each track fitted R times (the per-track minimum, which
// the machine's other load inflates least; wall clock as the report gives it, and this thread's CPU time), with a digest of each fit's result (iterations, the curve at
// 401 times and the parameters, bit for bit) so two builds run side by side can show they fit the same
// curves; no oracle, L-BFGS or peer. With --no-diagnostics the fits record no waterfall, as a bake without
// an EXR (`pinnbake --no-diagnostics`) fits them. Per track: ms, iterations, digest; then p50 / p95 overall and the
// median per key-count band.
//
// The heap is kept as the CLI keeps it (keep_heap, core/parallel.h), so a fit's matrices do not come back
// as fresh pages at every fit.
//
// Rotation tracks fit the rotation vector (fit/rotation_fit.h's theta problem) with the same spring.
//
// The quadrature's share alone: every track fitted again by variable projection with the physics FIXED
// at the oracle's optimum (stiffness, damping, anchor given, not learned), so only the curve is solved, at
// the default collocation and at the finest (kMaxCollocation points), each against the oracle's curve at
// those values: the distance between the discrete objective's optimum and the continuous one.
//
// The PyTorch peer (keyed_pinn.py, given by --peer PATH or PINNBAKE_PEER; run by PINNBAKE_PYTHON, default
// /usr/bin/python3 with Debian's python3-torch, python3-scipy, python3-numpy: cmake/setup.sh --bench): on
// the first --peer-tracks tracks of each translation kind whose settings are the peer's objective (mass 1,
// anchor at the parent's origin, no gravity, learned stiffness and damping, position keys only), the track
// written as a glTF with one LINEAR translation track and the oracle's curve as its --reference CSV; its
// training seconds to 1e-3 and 1e-4 of the reference beside pinnbake's varpro fit time, and their ratios
// (where the peer never gets there, the lower bound its whole training gives), with the keys' natural
// spline's distance from the reference in the peer's measure (where the spline alone is within 1e-3, the
// peer's time to 1e-3 is its first check's); medians over every track and over those whose spline is not
// within 1e-3. Without the peer or torch the run says so and has no peer section.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <numeric>
#include <ctime>
#include <nlohmann/json.hpp>
#include <string>
#include <unistd.h>
#include <vector>

#include "core/parallel.h"
#include "corpus.h"
#include "fit/interpolant.h"
#include "fit/oracle.h"
#include "fit/rotation_fit.h"
#include "fit/spring_fit.h"

namespace {

using namespace pinnbake;

// The oracle curve's grid (fit/oracle.h OracleOptions::cells): 32768 cells move a fit's distance from it
// by under 1e-6 of the extent on the corpus's stiffest tracks, where the default 2048 cells' curve is over
// 1e-4 off (rot-hand-placed-13, omega T 70).
constexpr int kOracleCurveCells = 8192;

// pinnbake's fits of a peer track timed, besides the corpus run's.
constexpr int kPeerRefits = 3;

// dc's floor, in unit damping (c / m) T: critical damping 2 omega T goes to 0 with the stiffness (the
// corpus has optima at omega = 0), so the damping difference is measured against the larger of it and 1,
// the damping that decays a motion by e^-1/2 over the clip.
constexpr double kDampingFloor = 1;

// Whether a track's name contains one of the comma-separated strings (all when there are none).
bool selected(const std::string& name, const std::string& only) {
  if (only.empty()) return true;
  for (std::size_t at = 0; at <= only.size();) {
    const std::size_t end = std::min(only.find(',', at), only.size());
    if (end > at && name.find(only.substr(at, end - at)) != std::string::npos) return true;
    at = end + 1;
  }
  return false;
}

struct Row {
  double ms = 0, distance = 0, dk = 0, dc = 0;
  int iterations = 0;
  bool capped = false;
  std::string stop;  // the report's: why training ended ("" in closed form)
};

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(std::min<double>(static_cast<double>(v.size()) - 1, std::floor(q * static_cast<double>(v.size()))))];
}

// The median (the mean of the middle two for an even count).
double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

const fit::Parameter* param(const fit::FitReport& r, const std::string& name) {
  for (const auto& p : r.parameters)
    if (p.name == name) return &p;
  return nullptr;
}

// The oracle's spring at what a fit learned or was given, in the fit's unit problem.
fit::OracleSpring oracle_spring(const fit::FitReport& rep, const fit::Scaling& sc, const fit::FitSettings& fs) {
  fit::OracleSpring os;
  const double omega = param(rep, "omega")->value[0], mass = param(rep, "mass")->value[0];
  os.omega2 = omega * omega * sc.T * sc.T;
  os.gamma = param(rep, "damping")->value[0] / mass * sc.T;
  const auto& a = param(rep, "anchor")->value;
  os.anchor = sc.y(Eigen::Vector3d(a[0], a[1], a[2]));
  os.gravity = Eigen::Vector3d(fs.gravity[0], fs.gravity[1], fs.gravity[2]) * (sc.T * sc.T / sc.S);
  os.learn_omega = param(rep, "omega")->source == "learned";
  os.learn_gamma = param(rep, "damping")->source == "learned";
  os.learn_anchor = param(rep, "anchor")->source == "learned";
  return os;
}

// The fitted curve's largest distance from the oracle's over 401 times of the clip, in units of S; the
// oracle's curve is in the unit problem of `sc` (a fit's scaling can depend on its anchor's mode).
double distance(const fit::Fit& f, const fit::Optimum& opt, const fit::Scaling& sc) {
  std::vector<double> times;
  for (int i = 0; i <= 400; ++i) times.push_back(sc.t0 + sc.T * i / 400.0);
  std::vector<Eigen::Vector3d> pos;
  f.curve->evaluate(times, &pos);
  double d = 0;
  for (int i = 0; i <= 400; ++i) d = std::max(d, (sc.y(pos[static_cast<std::size_t>(i)]) - opt.at(i / 400.0)).norm());
  return d;
}

// The settings with the physics fixed at the oracle's optimum (scene units).
fit::FitSettings fixed_at(fit::FitSettings s, const fit::Optimum& opt, const fit::Scaling& sc) {
  s.optimizer = fit::Optimizer::varpro;
  s.stiffness = s.mass * opt.omega2 / (sc.T * sc.T);
  s.learn_stiffness = false;
  s.damping = s.mass * opt.gamma / sc.T;
  s.learn_damping = false;
  if (s.anchor_mode == fit::AnchorMode::learned) {
    const Eigen::Vector3d a = sc.x(opt.anchor);
    s.anchor_mode = fit::AnchorMode::point;
    s.anchor = {a[0], a[1], a[2]};
  }
  s.convergence = 0;  // the discrete objective's optimum, not an early stop
  return s;
}

std::string base64(const std::vector<unsigned char>& in) {
  static const char* abc = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  for (std::size_t i = 0; i < in.size(); i += 3) {
    const std::uint32_t n = (std::uint32_t{in[i]} << 16) | (i + 1 < in.size() ? std::uint32_t{in[i + 1]} << 8 : 0) |
                            (i + 2 < in.size() ? std::uint32_t{in[i + 2]} : 0);
    out += abc[(n >> 18) & 63];
    out += abc[(n >> 12) & 63];
    out += i + 1 < in.size() ? abc[(n >> 6) & 63] : '=';
    out += i + 2 < in.size() ? abc[n & 63] : '=';
  }
  return out;
}

// The track as the peer reads it: one node, one LINEAR translation track, the buffer a data: URI.
void write_peer_gltf(const fit::Problem& p, const std::string& path) {
  std::vector<float> t, xyz;
  for (const fit::Key& k : p.keys) {
    t.push_back(static_cast<float>(k.time));
    for (int a = 0; a < 3; ++a) xyz.push_back(static_cast<float>((*k.position)[a]));
  }
  std::vector<unsigned char> bytes(4 * (t.size() + xyz.size()));
  std::copy_n(reinterpret_cast<const unsigned char*>(t.data()), 4 * t.size(), bytes.begin());
  std::copy_n(reinterpret_cast<const unsigned char*>(xyz.data()), 4 * xyz.size(), bytes.begin() + static_cast<std::ptrdiff_t>(4 * t.size()));
  std::vector<float> lo(3, HUGE_VALF), hi(3, -HUGE_VALF);
  for (std::size_t i = 0; i < xyz.size(); ++i) lo[i % 3] = std::min(lo[i % 3], xyz[i]), hi[i % 3] = std::max(hi[i % 3], xyz[i]);
  const nlohmann::json g = {
      {"asset", {{"version", "2.0"}}},
      {"scene", 0},
      {"scenes", {{{"nodes", {0}}}}},
      {"nodes", {{{"name", "track"}}}},
      {"buffers", {{{"byteLength", bytes.size()}, {"uri", "data:application/octet-stream;base64," + base64(bytes)}}}},
      {"bufferViews", {{{"buffer", 0}, {"byteOffset", 0}, {"byteLength", 4 * t.size()}},
                       {{"buffer", 0}, {"byteOffset", 4 * t.size()}, {"byteLength", 4 * xyz.size()}}}},
      {"accessors", {{{"bufferView", 0}, {"componentType", 5126}, {"count", t.size()}, {"type", "SCALAR"}, {"min", {t.front()}}, {"max", {t.back()}}},
                     {{"bufferView", 1}, {"componentType", 5126}, {"count", t.size()}, {"type", "VEC3"}, {"min", lo}, {"max", hi}}}},
      {"animations", {{{"samplers", {{{"input", 0}, {"output", 1}, {"interpolation", "LINEAR"}}}},
                       {"channels", {{{"sampler", 0}, {"target", {{"node", 0}, {"path", "translation"}}}}}}}}}};
  std::ofstream(path) << g.dump();
}

// FNV-1a over the bytes of the fit's result: what a change of the trainer's machinery must leave as it was.
std::uint64_t digest(const fit::Fit& f) {
  std::uint64_t h = 0xcbf29ce484222325ull;
  auto add = [&](const void* p, std::size_t n) {
    const auto* b = static_cast<const unsigned char*>(p);
    for (std::size_t i = 0; i < n; ++i) h = (h ^ b[i]) * 0x100000001b3ull;
  };
  const fit::FitReport& rep = f.report;
  const int it[] = {rep.adam_iterations, rep.lbfgs_iterations, rep.lm_iterations, rep.varpro_iterations};
  add(it, sizeof it);
  for (const fit::Parameter& p : rep.parameters) add(p.value.data(), p.value.size() * sizeof(double));
  if (f.curve) {
    const fit::Scaling sc = f.curve->scaling();
    std::vector<double> times;
    for (int i = 0; i <= 400; ++i) times.push_back(sc.t0 + sc.T * i / 400.0);
    std::vector<Eigen::Vector3d> pos, vel;
    f.curve->evaluate(times, &pos, &vel);
    for (std::size_t i = 0; i < pos.size(); ++i) add(pos[i].data(), 3 * sizeof(double)), add(vel[i].data(), 3 * sizeof(double));
  }
  for (const auto& plane : rep.waterfall.planes) add(plane.data(), plane.size() * sizeof(float));
  for (int i : rep.waterfall.iterations) add(&i, sizeof i);
  for (const auto& row : rep.waterfall.history) add(row.data(), row.size() * sizeof(double));
  add(rep.final_loss.values.data(), rep.final_loss.values.size() * sizeof(double));
  add(&rep.rms_residual, sizeof rep.rms_residual);
  return h;
}

// This thread's CPU time: a fit's cost without the time other processes take the core from it.
double thread_cpu_ms() {
  timespec t{};
  ::clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return 1e3 * static_cast<double>(t.tv_sec) + 1e-6 * static_cast<double>(t.tv_nsec);
}

fit::FitSettings track_settings(const corpus::Track& tr) {
  fit::FitSettings s;
  s.gravity = tr.gravity;
  if (tr.learn_anchor) s.anchor_mode = fit::AnchorMode::learned;
  return tr.rotation ? fit::theta_settings(s) : s;
}

// --time R (see the top of the file).
int time_only(const std::vector<corpus::Track>& tracks, int repeat, bool diagnostics) {
  std::vector<double> ms, cpu;
  std::map<int, std::vector<double>> band;  // by (keys - 1) / 10
  std::uint64_t all = 0xcbf29ce484222325ull;
  std::printf("%-22s %5s %9s %9s %5s %s\n", "track", "keys", "wall ms", "CPU ms", "it", "digest");
  for (const corpus::Track& tr : tracks) {
    fit::FitSettings fs = track_settings(tr);
    fs.diagnostics = diagnostics;
    double best = HUGE_VAL;
    std::uint64_t h = 0;
    int iterations = 0;
    double best_cpu = HUGE_VAL;
    for (int r = 0; r < repeat; ++r) {
      const double cpu0 = thread_cpu_ms();
      const fit::Fit f = fit::fit_spring(tr.problem, fs);
      best_cpu = std::min(best_cpu, thread_cpu_ms() - cpu0);
      best = std::min(best, 1e3 * f.report.seconds);
      const std::uint64_t d = digest(f);
      if (r > 0 && d != h) std::printf("%s: fit %d differs from fit 1\n", tr.name.c_str(), r + 1);
      h = d;
      iterations = f.report.varpro_iterations + f.report.lbfgs_iterations;
    }
    all = (all ^ h) * 0x100000001b3ull;
    ms.push_back(best);
    cpu.push_back(best_cpu);
    const int keys = static_cast<int>(tr.problem.keys.size());
    band[(keys - 1) / 10].push_back(best_cpu);
    std::printf("%-22s %5d %9.3f %9.3f %5d %016llx\n", tr.name.c_str(), keys, best, best_cpu, iterations, static_cast<unsigned long long>(h));
    std::fflush(stdout);
  }
  std::printf("\nfit ms (per-track min of %d): wall p50 %.2f p95 %.2f max %.2f; thread CPU p50 %.2f p95 %.2f max %.2f, total %.0f; "
              "corpus digest %016llx\n",
              repeat, quantile(ms, 0.5), quantile(ms, 0.95), quantile(ms, 1), quantile(cpu, 0.5), quantile(cpu, 0.95), quantile(cpu, 1),
              std::accumulate(cpu.begin(), cpu.end(), 0.0), static_cast<unsigned long long>(all));
  for (const auto& [b, v] : band)
    std::printf("  %d-%d keys: thread CPU p50 %.2f ms over %zu tracks\n", 10 * b + 1, 10 * b + 10, quantile(v, 0.5), v.size());
  return 0;
}

struct Track {
  const corpus::Track* track = nullptr;
  double varpro_ms = 0, varpro_distance = 0;
  fit::Scaling scaling;
  fit::Optimum optimum;  // at learned stiffness and damping
  bool peer_objective = false;
};

}  // namespace

int main(int argc, char** argv) {
  pinnbake::keep_heap();  // the bake's malloc policy (tools/pinnbake.cpp): the fits' times are the bake's
  std::vector<int> counts;
  std::string peer = std::getenv("PINNBAKE_PEER") ? std::getenv("PINNBAKE_PEER") : "";
  const std::string python = std::getenv("PINNBAKE_PYTHON") ? std::getenv("PINNBAKE_PYTHON") : "/usr/bin/python3";
  int peer_tracks = 2, peer_iters = 0, repeat = 0, sparse = 0;
  bool diagnostics = true;
  std::string only;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--peer" && i + 1 < argc) peer = argv[++i];
    else if (a == "--peer-tracks" && i + 1 < argc) peer_tracks = std::atoi(argv[++i]);
    else if (a == "--peer-iters" && i + 1 < argc) peer_iters = std::atoi(argv[++i]);
    else if (a == "--time" && i + 1 < argc) repeat = std::max(1, std::atoi(argv[++i]));
    else if (a == "--only" && i + 1 < argc) only = argv[++i];
    else if (a == "--sparse" && i + 1 < argc) sparse = std::atoi(argv[++i]);
    else if (a == "--no-diagnostics") diagnostics = false;
    else if (!a.empty() && a[0] != '-') counts.push_back(std::atoi(a.c_str()));
    else {
      std::fprintf(stderr, "usage: train_bench [tracks per kind] [rotation tracks per kind] [--only NAME,...] [--peer PATH] [--peer-tracks N] [--peer-iters N] [--time R [--no-diagnostics]] [--sparse N]\n");
      return 1;
    }
  }
  const int per_kind = counts.size() > 0 ? counts[0] : 4, rot = counts.size() > 1 ? counts[1] : 2;
  std::vector<corpus::Track> tracks = sparse > 0 ? corpus::sparse_tracks(sparse) : corpus::tracks(per_kind, rot);
  std::erase_if(tracks, [&](const corpus::Track& t) { return !selected(t.name, only); });
  if (repeat > 0) return time_only(tracks, repeat, diagnostics);
  std::string peer_missing;
  if (peer.empty()) peer_missing = "no peer script given (--peer PATH or PINNBAKE_PEER)";
  else if (!std::filesystem::is_regular_file(peer)) peer_missing = "no peer script at " + peer;
  else if (std::system((python + " -c 'import torch, scipy, numpy' >/dev/null 2>&1").c_str()) != 0)
    peer_missing = python + " cannot import torch, scipy and numpy (cmake/setup.sh --bench installs them)";
  std::printf("%zu tracks; PyTorch peer: %s\n", tracks.size(), peer_missing.empty() ? peer.c_str() : ("UNAVAILABLE, " + peer_missing).c_str());
  const fit::Optimizer optimizers[] = {fit::Optimizer::varpro, fit::Optimizer::lbfgs};
  std::vector<Row> rows[2];
  std::vector<double> oracle_s, fixed_default, fixed_fine, fixed_quadrature;
  std::vector<Track> done;
  std::printf("%-22s %5s %s | %s | %s\n", "track", "keys", "per optimiser: ms iterations distance dk dc [capped]", "oracle s",
              "fixed physics: distance at default / finest collocation, default to finest");
  for (const corpus::Track& tr : tracks) {
    const fit::FitSettings fs = track_settings(tr);
    std::printf("%-22s %5zu", tr.name.c_str(), tr.problem.keys.size());
    Track t;
    t.track = &tr;
    for (int o = 0; o < 2; ++o) {
      fit::FitSettings so = fs;
      so.optimizer = optimizers[o];
      const fit::Fit f = fit::fit_spring(tr.problem, so);
      if (!f.curve) {
        std::printf("  diverged");
        continue;
      }
      const fit::FitReport& rep = f.report;
      const fit::Scaling sc = f.curve->scaling();
      const std::vector<fit::UnitKey> keys = fit::unit_keys(tr.problem, sc);
      const fit::OracleSpring os = oracle_spring(rep, sc, fs);
      const auto start = std::chrono::steady_clock::now();
      fit::Optimum opt = fit::spring_optimum(keys, os);
      if (opt.valid) {
        fit::OracleOptions fine;
        fine.cells = kOracleCurveCells;
        const fit::Optimum curve = fit::spring_curve_at(keys, os, opt, fine);
        if (curve.valid) opt.tau = curve.tau, opt.y = curve.y, opt.objective = curve.objective;
      }
      const double oracle_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      Row r;
      r.ms = 1e3 * rep.seconds;
      r.iterations = rep.adam_iterations + rep.lbfgs_iterations + rep.lm_iterations + rep.varpro_iterations;
      r.capped = rep.capped;
      r.stop = rep.stop.empty() ? "closed-form" : rep.stop;
      r.distance = distance(f, opt, sc);
      if (os.learn_omega) r.dk = std::abs(os.omega2 - opt.omega2) / std::max(opt.omega2, 1e-9);
      if (os.learn_gamma) r.dc = std::abs(os.gamma - opt.gamma) / std::max(2 * std::sqrt(std::max(opt.omega2, 0.0)), kDampingFloor);
      rows[o].push_back(r);
      // The stop when it is not the converged one's (optimality, field) or the cap's (capped says so).
      const bool plain = r.stop == fit::kStopOptimality || r.stop == fit::kStopField || r.stop == fit::kStopIterations;
      std::printf("  %7.1f %4d %8.2e %8.1e %8.1e%s%s%s", r.ms, r.iterations, r.distance, r.dk, r.dc, r.capped ? " capped" : "",
                  plain ? "" : " ", plain ? "" : r.stop.c_str());
      if (o == 0) {
        oracle_s.push_back(oracle_seconds);
        t.varpro_ms = r.ms;
        t.varpro_distance = r.distance;
        t.scaling = sc;
        t.optimum = opt;
        t.peer_objective = !tr.rotation && !tr.learn_anchor && tr.gravity == std::array<double, 3>{0, 0, 0} && os.learn_omega &&
                           os.learn_gamma && fs.mass == 1 && fs.anchor_mode == fit::AnchorMode::parent_origin &&
                           std::none_of(tr.problem.keys.begin(), tr.problem.keys.end(), [](const fit::Key& k) { return k.velocity.has_value(); });
      }
    }
    std::printf(" | %6.2f |", oracle_s.empty() ? 0.0 : oracle_s.back());
    if (t.optimum.valid && t.optimum.omega2 > 0) {
      // The quadrature's share: only the curve solved, at the oracle's physics; against the oracle's
      // curve at those values (t.optimum is spring_curve there).
      fit::FitSettings base = fs;
      const fit::FitSettings fixed = fixed_at(base, t.optimum, t.scaling);
      fit::FitSettings fine = fixed;
      fine.collocation = fit::kMaxCollocation;
      fit::Fit a, b;
      try {
        a = fit::fit_spring(tr.problem, fixed), b = fit::fit_spring(tr.problem, fine);
      } catch (const std::exception& e) {
        std::printf(" fixed-physics fit failed: %s", e.what());
      }
      if (a.curve && b.curve) {
        fixed_default.push_back(distance(a, t.optimum, t.scaling));
        fixed_fine.push_back(distance(b, t.optimum, t.scaling));
        // The two collocations' curves against each other: the quadrature's share by itself.
        fit::Optimum fine_curve;
        fine_curve.tau.resize(401);
        fine_curve.y.resize(3, 401);
        std::vector<double> times;
        for (int i = 0; i <= 400; ++i) times.push_back(t.scaling.t0 + t.scaling.T * i / 400.0), fine_curve.tau[static_cast<std::size_t>(i)] = i / 400.0;
        std::vector<Eigen::Vector3d> pos;
        b.curve->evaluate(times, &pos);
        for (int i = 0; i <= 400; ++i) fine_curve.y.col(i) = t.scaling.y(pos[static_cast<std::size_t>(i)]);
        fixed_quadrature.push_back(distance(a, fine_curve, t.scaling));
        std::printf(" %9.3e %9.3e %9.2e", fixed_default.back(), fixed_fine.back(), fixed_quadrature.back());
      }
      done.push_back(t);
    }
    std::printf("\n");
    std::fflush(stdout);
  }
  std::printf("\n%-22s %8s %8s %7s %7s %6s %9s %9s %7s %9s %9s\n", "optimiser", "ms p50", "ms p95", "it p50", "it max", "capped",
              "dist p50", "dist max", "<=1e-4", "dk max", "dc max");
  for (int o = 0; o < 2; ++o) {
    std::vector<double> ms, it, d, dk, dc;
    int capped = 0, within = 0;
    for (const Row& r : rows[o]) {
      ms.push_back(r.ms), it.push_back(r.iterations), d.push_back(r.distance), dk.push_back(r.dk), dc.push_back(r.dc);
      capped += r.capped;
      within += r.distance <= 1e-4;
    }
    std::printf("%-22s %8.1f %8.1f %7.0f %7.0f %6d %9.2e %9.2e %4d/%-3zu %9.1e %9.1e\n", fit::to_string(optimizers[o]), quantile(ms, 0.5),
                quantile(ms, 0.95), quantile(it, 0.5), quantile(it, 1), capped, quantile(d, 0.5), quantile(d, 1), within, rows[o].size(),
                quantile(dk, 1), quantile(dc, 1));
  }
  for (int o = 0; o < 2; ++o) {  // why each fit ended, as the report says
    std::map<std::string, int> stops;
    for (const Row& r : rows[o]) ++stops[r.stop];
    std::printf("%s stops:", fit::to_string(optimizers[o]));
    for (const auto& [why, n] : stops) std::printf(" %s %d", why.c_str(), n);
    std::printf("\n");
  }
  std::printf("oracle: %.2f s p50, %.2f s p95, %.2f s max per track\n", quantile(oracle_s, 0.5), quantile(oracle_s, 0.95), quantile(oracle_s, 1));
  auto within = [](const std::vector<double>& v, double tol) { return std::count_if(v.begin(), v.end(), [tol](double d) { return d <= tol; }); };
  std::printf("fixed physics, distance to the oracle's curve at its physics (units of S): default collocation p50 %.2e max %.2e, %zd/%zu "
              "within 1e-5; finest (%d) p50 %.2e max %.2e, %zd/%zu within 1e-5; the two collocations apart (the quadrature's share) "
              "p50 %.1e max %.1e\n",
              quantile(fixed_default, 0.5), quantile(fixed_default, 1), within(fixed_default, 1e-5), fixed_default.size(), fit::kMaxCollocation,
              quantile(fixed_fine, 0.5), quantile(fixed_fine, 1), within(fixed_fine, 1e-5), fixed_fine.size(), quantile(fixed_quadrature, 0.5),
              quantile(fixed_quadrature, 1));

  if (!peer_missing.empty()) {
    std::printf("\nPyTorch peer: UNAVAILABLE (%s): no peer section\n", peer_missing.c_str());
    return 0;
  }
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / ("train_bench_peer_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  std::printf("\nPyTorch peer (%s --keys exact --reference ORACLE.csv%s), on the first %d peer-objective tracks of each kind\n", peer.c_str(),
              peer_iters > 0 ? (" --iters " + std::to_string(peer_iters)).c_str() : "", peer_tracks);
  std::printf("%-22s %5s %11s %13s %9s %11s %11s %10s %12s %11s %11s\n", "track", "keys", "pinnbake ms", "pinnbake dist", "spline",
              "peer s 1e-3", "ratio", "peer iters", "peer s 1e-4", "ratio 1e-4", "peer final");
  std::map<corpus::Kind, int> taken;
  // Per track the ratio at 1e-3 and at 1e-4; where the peer never got there, the lower bound its whole
  // training time gives (so a median over them is a lower bound of the true median).
  struct PeerRow {
    double ratio3 = 0, ratio4 = 0;
    bool reached3 = false, reached4 = false, spline_within = false;
  };
  std::vector<PeerRow> peer_rows;
  for (const Track& t : done) {
    if (!t.peer_objective || taken[t.track->kind]++ >= peer_tracks) continue;
    const std::string gltf = (dir / (t.track->name + ".gltf")).string(), csv = (dir / (t.track->name + ".csv")).string();
    write_peer_gltf(t.track->problem, gltf);
    // The reference as the peer reads it, and the peer's start without its network: the natural cubic
    // spline through the keys as the glTF holds them (float), in the peer's measure (its largest distance
    // from the reference over the reference's times, over the reference's largest |position|). Where that
    // is already within 1e-3, the peer's time to 1e-3 is its first check's, not training's.
    std::vector<fit::UnitKey> keys;
    for (const fit::Key& k : t.track->problem.keys) {
      fit::UnitKey u;
      u.tau = static_cast<float>(k.time);
      u.y = k.position->cast<float>().cast<double>();
      keys.push_back(u);
    }
    const fit::KeyInterpolant spline(keys);
    Eigen::VectorXd times(401);
    std::vector<Eigen::Vector3d> ref;
    {
      std::ofstream out(csv);
      char line[160];
      for (int i = 0; i <= 400; ++i) {
        times[i] = t.scaling.t0 + t.scaling.T * i / 400.0;
        ref.push_back(t.scaling.x(t.optimum.at(i / 400.0)));
        std::snprintf(line, sizeof line, "%.17g,%.17g,%.17g,%.17g\n", times[i], ref.back()[0], ref.back()[1], ref.back()[2]);
        out << line;
      }
    }
    const Eigen::MatrixXd g = spline.values(spline.weights(times));
    double amp = 0, off = 0;
    for (int i = 0; i <= 400; ++i) amp = std::max(amp, ref[static_cast<std::size_t>(i)].norm());
    for (int i = 0; i <= 400; ++i) off = std::max(off, (g.col(i) - ref[static_cast<std::size_t>(i)]).norm());
    const double spline_distance = off / std::max(amp, 1e-300);
    std::string cmd = python + " " + peer + " " + gltf + " --keys exact --reference " + csv;
    if (peer_iters > 0) cmd += " --iters " + std::to_string(peer_iters);
    FILE* p = ::popen((cmd + " 2>/dev/null").c_str(), "r");
    std::string out;
    char buf[4096];
    while (p && std::fgets(buf, sizeof buf, p)) out += buf;
    if (p) ::pclose(p);
    nlohmann::json j = nlohmann::json::parse(out.substr(0, out.find('\n')), nullptr, false);
    if (j.is_discarded() || !j.contains("first")) {
      std::printf("%-22s peer failed: %s\n", t.track->name.c_str(), out.c_str());
      continue;
    }
    PeerRow row;
    row.spline_within = spline_distance <= 1e-3;
    // pinnbake's fit time as the report gives it, the least of kPeerRefits fits (the peer's own time is
    // its training's alone, undisturbed by evaluations; the least of a few fits is what other load on
    // the machine inflates least).
    double fit_ms = t.varpro_ms;
    for (int r = 0; r < kPeerRefits; ++r) fit_ms = std::min(fit_ms, 1e3 * fit::fit_spring(t.track->problem, track_settings(*t.track)).report.seconds);
    const double total = j["train_s"].get<double>(), ms = 1e-3 * fit_ms;
    auto level = [&](const nlohmann::json& first, double& ratio, bool& reached) {
      reached = !first.is_null();
      ratio = (reached ? first["train_s"].get<double>() : total) / ms;
      char cell[2][32];
      if (reached) {
        std::snprintf(cell[0], sizeof cell[0], "%.3f", first["train_s"].get<double>());
        std::snprintf(cell[1], sizeof cell[1], "%.0fx", ratio);
      } else {
        std::snprintf(cell[0], sizeof cell[0], "never");
        std::snprintf(cell[1], sizeof cell[1], "> %.0fx", ratio);
      }
      return std::array<std::string, 2>{cell[0], cell[1]};
    };
    const auto c3 = level(j["first"]["1e-3"], row.ratio3, row.reached3);
    const auto c4 = level(j["first"]["1e-4"], row.ratio4, row.reached4);
    std::printf("%-22s %5zu %11.1f %13.2e %9.1e %11s %11s %10d %12s %11s %11.2e%s\n", t.track->name.c_str(), t.track->problem.keys.size(),
                fit_ms, t.varpro_distance, spline_distance, c3[0].c_str(), c3[1].c_str(), j["iters"].get<int>(), c4[0].c_str(),
                c4[1].c_str(), j["final_err"].get<double>(), row.reached3 ? "" : ("  (peer trained " + std::to_string(total) + " s)").c_str());
    std::fflush(stdout);
    peer_rows.push_back(row);
  }
  std::filesystem::remove_all(dir);
  // Medians: of the ratios where the peer got there, and of all (the never-reached at their lower bounds,
  // so a lower bound of the median), over every track and over the tracks whose spline alone is not
  // within 1e-3 (where the peer's time is its training's).
  auto summary = [&](const char* what, bool (*keep)(const PeerRow&)) {
    std::vector<double> reached3, all3, all4;
    int never3 = 0;
    for (const PeerRow& r : peer_rows) {
      if (!keep(r)) continue;
      all3.push_back(r.ratio3);
      all4.push_back(r.ratio4);
      if (r.reached3) reached3.push_back(r.ratio3);
      else ++never3;
    }
    if (all3.empty()) return;
    std::printf("peer, %s (%zu): to 1e-3 median %.0fx over the %zu reached (min %.0fx), %d never; counting those at their "
                "lower bounds median >= %.0fx; to 1e-4 median >= %.0fx\n",
                what, all3.size(), median(reached3), reached3.size(), quantile(reached3, 0), never3, median(all3),
                median(all4));
  };
  summary("every track", [](const PeerRow&) { return true; });
  summary("tracks whose spline is not within 1e-3", [](const PeerRow& r) { return !r.spline_within; });
  return 0;
}
