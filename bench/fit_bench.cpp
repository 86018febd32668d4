// Time to accuracy of fit_spring on the thesis appendix A in 3D: x0 = (3, 5, 0) m, v0 = (5, 3, 0) m/s,
// m = k = 100 (omega = 1 rad/s, given, not learned), T = 3 s, one key with position and velocity at t = 0.
// Error = max position error over 300 times in [0, 3] s against x(t) = x0 cos t + v0 sin t.
//
//   ToAccuracy/mode/N  fit CPU time until the error first is <= 1 mm (the observer stops the fit there);
//                      the observer's own error evaluation is timed separately and subtracted
//   DefaultFit/mode/N  a full default fit (no observer): CPU time, iterations, final error
//   Springs256         bake_bench's 256 springs (5 keys over 1.5 periods), each fitted with the defaults from
//                      float32 keys as a file stores them: total CPU time, iterations, fits stopped at the cap,
//                      and the worst and mean max error against the analytic spring, relative to amplitude;
//                      stop:0 the earlier stop (the unit field moving < 3e-5 per window), stop:1 the
//                      default, stop:N > 1 convergence N x 1e-4 (60: the time target, bench/README.md)
// mode: 0 = exact keys, 1 = soft (penalty) keys; N = collocation points. Default settings otherwise
// (diagnostics on, as the CLI runs them). Times are thread CPU time: the machine is shared.
#include <benchmark/benchmark.h>

#include <time.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "core/parallel.h"
#include "fit/estimate.h"
#include "fit/rope_fit.h"
#include "fit/spring_fit.h"
#include "fit/rope_chain.h"
#include "springs256.h"

namespace {

using namespace pinnbake;

constexpr double kTargetError = 1e-3;  // m
constexpr double kClip = 3.0;          // s
constexpr int kErrorSamples = 300;
constexpr double kOldConvergence = 3e-5;  // the unit field's move per window that stopped fits before the error-tolerance stop

double cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

const Eigen::Vector3d kX0(3, 5, 0), kV0(5, 3, 0);

struct Reference {
  std::vector<double> times;
  std::vector<Eigen::Vector3d> x;
  Reference() {
    for (int i = 0; i < kErrorSamples; ++i) {
      const double t = kClip * i / (kErrorSamples - 1.0);
      times.push_back(t);
      x.push_back(kX0 * std::cos(t) + kV0 * std::sin(t));  // omega = 1
    }
  }
  double max_error(const fit::Curve& c) const {
    std::vector<Eigen::Vector3d> pos;
    c.evaluate(times, &pos);
    double e = 0;
    for (std::size_t i = 0; i < pos.size(); ++i) e = std::max(e, (pos[i] - x[i]).norm());
    return e;
  }
};

fit::Problem problem() {
  fit::Problem p;
  p.start = 0;
  p.end = kClip;
  p.keys.push_back(fit::Key{0, kX0, kV0});
  return p;
}

fit::FitSettings settings(benchmark::State& state) {
  fit::FitSettings s;
  s.keys = state.range(0) == 0 ? fit::KeyMode::exact : fit::KeyMode::soft;
  s.collocation = static_cast<int>(state.range(1));
  s.mass = 100;
  s.stiffness = 100;
  s.learn_stiffness = false;
  return s;
}

void ToAccuracy(benchmark::State& state) {
  const Reference ref;
  const fit::Problem p = problem();
  const fit::FitSettings s = settings(state);
  double fit_s = 0, observer_s = 0, best = std::numeric_limits<double>::infinity();
  int iterations = -1, runs = 0, reached = 0;
  for (auto _ : state) {
    double obs = 0;
    int at = -1;
    best = std::numeric_limits<double>::infinity();
    const double t0 = cpu_seconds();
    const fit::Fit f = fit::fit_spring(p, s, [&](int it, const fit::Curve& c) {
      const double o0 = cpu_seconds();
      const double e = ref.max_error(c);
      best = std::min(best, e);
      obs += cpu_seconds() - o0;
      if (e <= kTargetError) {
        at = it;
        return false;
      }
      return true;
    });
    const double total = cpu_seconds() - t0;
    benchmark::DoNotOptimize(f.report.final_loss.get("total"));
    ++runs;
    fit_s += total - obs;
    observer_s += obs;
    if (at >= 0) ++reached;
    iterations = at;
  }
  state.counters["reached"] = reached == runs ? 1 : 0;
  state.counters["ms_to_1mm"] = reached == runs ? 1e3 * fit_s / runs : std::numeric_limits<double>::quiet_NaN();
  state.counters["iters_to_1mm"] = iterations;
  state.counters["observer_ms"] = 1e3 * observer_s / runs;
  state.counters["best_err_m"] = best;
}

void DefaultFit(benchmark::State& state) {
  const Reference ref;
  const fit::Problem p = problem();
  fit::FitSettings s = settings(state);
  if (state.range(2) == 0) s.convergence = kOldConvergence * fit::kRemainingPerMovement;
  double fit_s = 0, err = 0;
  int runs = 0;
  fit::FitReport rep;
  for (auto _ : state) {
    const double t0 = cpu_seconds();
    const fit::Fit f = fit::fit_spring(p, s);
    fit_s += cpu_seconds() - t0;
    ++runs;
    rep = f.report;
    err = f.curve ? ref.max_error(*f.curve) : std::numeric_limits<double>::quiet_NaN();
  }
  state.counters["fit_ms"] = 1e3 * fit_s / runs;
  state.counters["lbfgs_iters"] = rep.lbfgs_iterations;
  state.counters["evals"] = rep.evaluations;
  state.counters["final_err_m"] = err;
}

void Args(benchmark::internal::Benchmark* b) {
  for (int mode : {0, 1})
    for (int n : {10, 100}) b->Args({mode, n});
  b->ArgNames({"soft", "N"})->Unit(benchmark::kMillisecond)->Iterations(3);
}

// As Args, then stop:0 the earlier stop, stop:1 the default.
void StopArgs(benchmark::internal::Benchmark* b) {
  for (int mode : {0, 1})
    for (int n : {10, 100})
      for (int stop : {0, 1}) b->Args({mode, n, stop});
  b->ArgNames({"soft", "N", "stop"})->Unit(benchmark::kMillisecond)->Iterations(3);
}

// The rope acceptance chain: 8 nodes 0.25 m apart hanging along -y, the top on
// x = 0.25 (1 - cos(pi t)) over 2 s, default rope settings; one default fit per iteration. Args: c (m/s, 0 the
// inextensible limit), base (1: the integrator baseline, the default; 0: without it, as before the
// speed work), its (L-BFGS cap per window; 0: the default), lbfgs (1: the windows by L-BFGS,
// RopeSettings::optimizer lbfgs; 0: the default, Gauss-Newton on the output layer where there is a baseline).
fit::RopeProblem rope_chain() {
  fit::RopeProblem p;
  p.rest.assign(7, 0.25);
  for (int i = 0; i < 8; ++i) {
    p.start.x.push_back(Eigen::Vector3d(0, 2 - 0.25 * i, 0));
    p.start.v.push_back(Eigen::Vector3d::Zero());
  }
  p.top = [](double t, Eigen::Vector3d* x, Eigen::Vector3d* v) {
    *x = Eigen::Vector3d(0.25 * (1 - std::cos(M_PI * t)), 2, 0);
    *v = Eigen::Vector3d(0.25 * M_PI * std::sin(M_PI * t), 0, 0);
  };
  p.end_time = 2;
  return p;
}

// One fit_rope per benchmark iteration; counters fit_ms (thread CPU per fit), lbfgs_iters, lm_iters, windows
// and optimal (the windows that stopped on lm's optimality test).
fit::RopeFit timed_rope_fit(benchmark::State& state, const fit::RopeProblem& p, const fit::RopeSettings& s) {
  double fit_s = 0;
  int runs = 0;
  fit::RopeFit f;
  for (auto _ : state) {
    const double t0 = cpu_seconds();
    f = fit::fit_rope(p, s);
    fit_s += cpu_seconds() - t0;
    ++runs;
  }
  state.counters["fit_ms"] = 1e3 * fit_s / runs;
  state.counters["lbfgs_iters"] = f.report.lbfgs_iterations;
  state.counters["lm_iters"] = f.report.lm_iterations;
  state.counters["optimal"] = static_cast<double>(
      std::count_if(f.report.windows.begin(), f.report.windows.end(), [](const fit::WindowStop& w) { return w.stop == fit::kStopOptimality; }));
  state.counters["windows"] = static_cast<double>(f.report.windows.size());
  return f;
}

void RopeFit(benchmark::State& state) {
  const fit::RopeProblem p = rope_chain();
  fit::RopeSettings s;
  if (state.range(0) > 0) s.wave_speed = static_cast<double>(state.range(0));
  else s.inextensible = true;
  s.baseline = state.range(1) != 0;
  if (state.range(2) > 0) s.lbfgs_iterations = static_cast<int>(state.range(2));
  if (state.range(3) != 0) s.optimizer = fit::Optimizer::lbfgs;
  const fit::RopeFit f = timed_rope_fit(state, p, s);
  state.counters["evals"] = f.report.evaluations;
  state.counters["distance_pct"] = 100 * f.integrator_distance / 1.75;
  // The physics residual itself (the window mean of each term, physics/rope.h), which copying the
  // integrator cannot fake: its accelerations between the collocation points must still balance.
  for (const char* term : {"momentum", "constitutive"}) state.counters[term] = f.report.final_loss.get(term);
  state.counters["stretch_pct"] = 100 * f.max_stretch;
}

// Learning the wave speed and damping (fit/rope_fit.h RopeSettings::learn_*) on the same chain: keys every
// 0.125 s from the integrator at c = 30 m/s, gamma = 2/s, the fit started at 50 m/s and 1/s. Arg: keyed, the
// nodes below the top that carry keys (1: the bottom; 2: the middle and the bottom; 7: every one); shoot, the
// parameters' start (1, the default: the integrator's least-squares fit to each window's keys when they
// cover every node, else to every key of the clip, held by the windows; 0: the previous window's values,
// L-BFGS moving them with the network); moved, 1: the bottom's key at t = 1 s moved by hand 1 cm sideways,
// off every integrator's path; loss_stop, 1 (the default): keyed windows on the baseline also stop when
// their loss stops falling (RopeSettings::keyed_loss_tolerance), 0: the field stop alone (the baseline);
// opt, the windows' optimiser (RopeSettings::optimizer): 0 L-BFGS, 1 Levenberg-Marquardt over every weight on
// the exact normal equations (RopeSettings::lm_output_layer false, lm_cg_iterations 0), 2 the same as a
// trust region with Steihaug's conjugate gradients, 3 Gauss-Newton on the output layer and the physics
// (lm_output_layer, the default).
// Counters: distance_pct to the integrator at the learned values, truth_pct to the one that made the keys.
void RopeLearn(benchmark::State& state) {
  fit::RopeProblem p = rope_chain();
  fit::RopeSettings truth;
  truth.wave_speed = 30;
  truth.damping = 2;
  std::vector<int> nodes;
  if (state.range(0) == 1) nodes = {7};
  else if (state.range(0) == 2) nodes = {4, 7};
  else nodes = {1, 2, 3, 4, 5, 6, 7};
  std::vector<double> times;
  for (int j = 1; j <= 16; ++j) times.push_back(0.125 * j);
  const auto ref = fit::integrate_rope(p, truth, times);
  for (std::size_t j = 0; j < times.size(); ++j)
    for (int i : nodes) p.keys.push_back({i, times[j], ref[j][static_cast<std::size_t>(i)]});
  if (state.range(2) != 0)
    for (fit::NodeKey& k : p.keys)
      if (k.node == 7 && std::abs(k.time - 1.0) < 1e-9) k.position += Eigen::Vector3d(0.01, 0, 0);
  fit::RopeSettings s;
  s.learn_wave_speed = s.learn_damping = true;
  s.shoot_parameters = state.range(1) != 0;
  if (state.range(3) == 0) s.keyed_loss_tolerance = 1e-12;
  s.optimizer = state.range(4) != 0 ? fit::Optimizer::lm : fit::Optimizer::lbfgs;
  if (state.range(4) == 1 || state.range(4) == 3) s.lm_cg_iterations = 0;  // the exact normal equations
  s.lm_output_layer = state.range(4) == 3;
  const fit::RopeFit f = timed_rope_fit(state, p, s);
  state.counters["capped"] = f.report.capped;
  state.counters["distance_pct"] = 100 * f.integrator_distance / 1.75;
  // The distance to the integrator that made the keys (the truth), over nodes and 120 frames per second.
  std::vector<double> frames;
  for (int j = 0; j <= 240; ++j) frames.push_back(2.0 * j / 240);
  std::vector<std::vector<Eigen::Vector3d>> pos;
  f.curve->evaluate(frames, &pos);
  const auto made = fit::integrate_rope(p, truth, frames);
  double truth_distance = 0;
  for (std::size_t j = 0; j < frames.size(); ++j)
    for (std::size_t i = 0; i < pos[j].size(); ++i) truth_distance = std::max(truth_distance, (pos[j][i] - made[j][i]).norm());
  state.counters["truth_pct"] = 100 * truth_distance / 1.75;
  state.counters["c"] = f.report.value("wave_speed");
  state.counters["gamma"] = f.report.value("damping");
  state.counters["key_miss"] = f.report.max_key_miss;
  state.counters["stretch_pct"] = 100 * f.max_stretch;
}

// The two rope models (fit/rope_fit.h RopeModel) on the RopeFit chain at 50 m/s, default settings, side by
// side. Args: model (0 segment, the default; 1 continuous), opt (the windows' optimiser: 0 L-BFGS, 1
// Levenberg-Marquardt over every weight on the exact normal equations, 2 the same as a trust region with
// Steihaug's conjugate gradients, 3 Gauss-Newton on the output layer, RopeSettings::lm_output_layer, the
// default; the continuous windows train by L-BFGS under it), tol (lm: RopeSettings::lm_tolerance 10^-tol; 0
// the default, 1e-2). Counters: distance_pct to the integrator, stretch, top_miss (the top's distance from
// its motion over 240 frames, m).
void RopeModels(benchmark::State& state) {
  const fit::RopeProblem p = rope_chain();
  fit::RopeSettings s;
  s.model = state.range(0) == 0 ? fit::RopeModel::segment : fit::RopeModel::continuous;
  s.optimizer = state.range(1) != 0 ? fit::Optimizer::lm : fit::Optimizer::lbfgs;
  if (state.range(1) == 1 || state.range(1) == 3) s.lm_cg_iterations = 0;  // the exact normal equations
  s.lm_output_layer = state.range(1) == 3;
  if (state.range(2) > 0) s.lm_tolerance = std::pow(10.0, -static_cast<double>(state.range(2)));
  const fit::RopeFit f = timed_rope_fit(state, p, s);
  state.counters["capped"] = f.report.capped;
  state.counters["evals"] = f.report.evaluations;
  state.counters["distance_pct"] = 100 * f.integrator_distance / 1.75;
  state.counters["stretch_pct"] = 100 * f.max_stretch;
  std::vector<double> times;
  for (int j = 0; j <= 240; ++j) times.push_back(2.0 * j / 240);
  std::vector<std::vector<Eigen::Vector3d>> pos;
  f.curve->evaluate(times, &pos);
  double top = 0;
  for (std::size_t j = 0; j < times.size(); ++j) {
    Eigen::Vector3d x, v;
    p.top(times[j], &x, &v);
    top = std::max(top, (pos[j][0] - x).norm());
  }
  state.counters["top_miss"] = top;
  state.counters["momentum"] = f.report.final_loss.get("momentum");
}

// A VRM hair on a turning head over 2.5 s (tests/fit/rope_chain.h turning_hair: 4 joints 0.06 m apart,
// stiffness 1, gravityPower 0.5, dragForce 0.4 as bake/vrm.h maps them).
// Args: vrm, 1 the spring-bone model, 0 the plain inextensible rope with the same damping and gravity (the rope as it
// baked a spring before, for the cost side by side); lbfgs, 1 the windows by L-BFGS (RopeSettings::optimizer
// lbfgs), 0 the default.
void VrmChain(benchmark::State& state) {
  fit::RopeSettings s;
  const fit::RopeProblem p = fit::test::turning_hair(2.5, state.range(0) != 0, &s);
  const double l = p.rest[0];
  if (state.range(1) != 0) s.optimizer = fit::Optimizer::lbfgs;
  const fit::RopeFit f = timed_rope_fit(state, p, s);
  state.counters["capped"] = f.report.capped ? 1 : 0;
  state.counters["distance_pct"] = 100 * f.integrator_distance / (3 * l);
  state.counters["stretch_pct"] = 100 * f.max_stretch;
}

BENCHMARK(ToAccuracy)->Apply(Args);
BENCHMARK(DefaultFit)->Apply(StopArgs);
BENCHMARK(RopeFit)
    ->ArgNames({"c", "base", "its", "lbfgs"})
    ->Args({50, 0, 0, 0})
    ->Args({50, 1, 0, 0})
    ->Args({50, 1, 0, 1})
    ->Args({150, 0, 0, 0})
    ->Args({150, 1, 0, 0})
    ->Args({150, 1, 0, 1})
    ->Args({0, 0, 0, 0})
    ->Args({0, 1, 0, 0})
    ->Args({0, 1, 0, 1})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);
BENCHMARK(RopeModels)
    ->ArgNames({"model", "opt", "tol"})
    ->ArgsProduct({{0, 1}, {0, 1, 2, 3}, {0}})
    ->ArgsProduct({{0, 1}, {1}, {4}})
    ->Args({1, 1, 1})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);
BENCHMARK(RopeLearn)
    ->ArgNames({"keyed", "shoot", "moved", "loss_stop", "opt"})
    ->ArgsProduct({{1, 2, 7}, {0, 1}, {0}, {0, 1}, {0}})
    ->Args({7, 1, 0, 1, 1})
    ->ArgsProduct({{1, 2, 7}, {1}, {0}, {1}, {2, 3}})
    ->Args({1, 1, 1, 1, 2})
    ->Args({1, 1, 1, 1, 3})
    ->Args({1, 1, 1, 0, 0})
    ->Args({1, 1, 1, 1, 0})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);
BENCHMARK(VrmChain)->ArgNames({"vrm", "lbfgs"})->ArgsProduct({{1, 0}, {0, 1}})->Unit(benchmark::kMillisecond)->Iterations(1);

}  // namespace

namespace {

void Springs256(benchmark::State& state) {
  for (auto _ : state) {
    double cpu = 0, worst = 0, mean = 0;
    int iterations = 0, capped = 0;
    for (int n = 0; n < bench::kSprings; ++n) {
      const bench::SpringSpec spec = bench::spring_spec(n);
      fit::Problem p;
      p.start = 0;
      p.end = static_cast<float>(spec.clip);
      for (int k = 0; k < bench::kSpringKeys; ++k) {
        const float t = static_cast<float>(spec.key_time(k));
        p.keys.push_back(fit::Key{t, spec.x(t).cast<float>().cast<double>(), std::nullopt});
      }
      p.end = p.keys.back().time;
      fit::FitSettings s;
      // The old test as the new one states it: a move of convergence / kRemainingPerMovement per window.
      if (state.range(0) == 0) s.convergence = kOldConvergence * fit::kRemainingPerMovement;
      if (state.range(0) > 1) s.convergence = 1e-4 * static_cast<double>(state.range(0));  // a looser stop
      s.baseline = state.range(1) != 0;
      const double t0 = cpu_seconds();
      const fit::Fit f = fit::fit_spring(p, s);
      cpu += cpu_seconds() - t0;
      iterations += f.report.lbfgs_iterations;
      capped += f.report.lbfgs_iterations >= s.lbfgs_iterations;
      double err = INFINITY, amplitude = 0;
      if (f.curve) {
        std::vector<double> times;
        for (int i = 0; i < kErrorSamples; ++i) times.push_back(p.end * i / (kErrorSamples - 1.0));
        std::vector<Eigen::Vector3d> pos;
        f.curve->evaluate(times, &pos);
        err = 0;
        for (std::size_t i = 0; i < times.size(); ++i) {
          err = std::max(err, (pos[i] - spec.x(times[i])).norm());
          amplitude = std::max(amplitude, spec.x(times[i]).norm());
        }
        err /= amplitude;
      }
      worst = std::max(worst, err);
      mean += err / bench::kSprings;
    }
    state.SetIterationTime(cpu);
    state.counters["cpu_s"] = cpu;
    state.counters["mean_iters"] = static_cast<double>(iterations) / bench::kSprings;
    state.counters["capped"] = capped;
    state.counters["worst_rel_err"] = worst;
    state.counters["mean_rel_err"] = mean;
  }
}
// The classical estimate (fit/estimate.h) alone, damping scanned: `keys` keys at irregular unit times on no
// single spring (two superposed), as the trained fits' estimate sees them; CPU per estimate.
void Estimate(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  std::vector<fit::UnitKey> keys(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    const double tau = (i + 0.3 * std::sin(1.7 * i * i)) / (n - 1.0 + 0.3);
    keys[static_cast<std::size_t>(i)].tau = i == 0 ? 0 : tau;
    keys[static_cast<std::size_t>(i)].y = Eigen::Vector3d(std::cos(7 * tau) + 0.3 * std::sin(19 * tau), 0.5 * std::sin(7 * tau), 0.1 * tau);
  }
  fit::EstimateOptions o;
  o.scan_damping = true;
  double omega2 = 0;
  for (auto _ : state) {
    const fit::SpringEstimate e = fit::estimate_spring(keys, o);
    omega2 = e.omega2;
    benchmark::DoNotOptimize(omega2);
  }
  state.counters["omega"] = std::sqrt(omega2);
}
BENCHMARK(Estimate)->ArgName("keys")->Arg(5)->Arg(8)->Arg(16)->Arg(32)->Unit(benchmark::kMicrosecond);

// baseline:0 the fit before the free-oscillation baseline (fit/key_correction.h), baseline:1 the default.
BENCHMARK(Springs256)->ArgNames({"stop", "baseline"})->Args({0, 0})->Args({1, 0})->Args({1, 1})->Args({60, 0})->Iterations(1)->UseManualTime()->Unit(benchmark::kSecond);

}  // namespace

// The bake's malloc policy (tools/pinnbake.cpp, core/parallel.h keep_heap): the fits' times are the bake's.
// Without it a Gauss-Newton rope window's fresh matrices were fresh pages to fault in, twice its time.
int main(int argc, char** argv) {
  pinnbake::keep_heap();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
