// Cost of one training epoch of the thesis network (1-16x5 tanh-3) on the appendix-A spring, single thread.
//
//   NetForwardBackward/N   the network alone: forward of f, f', f'' (order 2) and the full weight gradient
//                          for a fixed output adjoint - the FLOP-bound core
//   AdamEpoch/N            what one Adam epoch of fit_spring does in exact-key mode: network forward,
//                          tau scaling, ansatz wrap, spring residual + adjoint, ansatz adjoint, network
//                          backward, Adam update (nn::adam itself, through its callback)
//   Adam50k/100            50,000 such epochs in one nn::adam call (floor: < 3 s on one core)
//
// Times are thread CPU time (the Time column is wall time and includes other jobs' turns on a shared machine).
// Counters: FLOP/epoch = Mlp::flops (matrix products, 2 FLOP per multiply-add; the elementwise tanh work is
// not counted), GFLOP/s and the share of one core's FP64 FMA peak.
#include <benchmark/benchmark.h>

#include <time.h>

#include <cmath>
#include <limits>

#include "fit/ansatz.h"
#include "fit/input.h"
#include "fit/problem.h"
#include "nn/mlp.h"
#include "nn/optim.h"
#include "physics/spring.h"

namespace {

using namespace pinnbake;

// One core of the 2-core AMD EPYC (AVX-512): 2 FMA pipes x 8 doubles x 2 FLOP x ~3.6 GHz.
constexpr double kPeakGflops = 116.0;

// The appendix-A problem of the fit, built the way fit_spring builds it (exact keys, w = 1, T = 3 s).
struct SpringEpoch {
  nn::Mlp net{nn::MlpShape{1, 16, 5, 3}};
  fit::Ansatz ansatz;
  physics::Spring model{physics::SpringConstants{}};
  fit::Ansatz::Tabulated tab;
  Eigen::MatrixXd in, f;
  physics::Streams fs, df;
  nn::Workspace ws;
  int n;

  explicit SpringEpoch(int points) : n(points) {
    fit::Problem p;
    p.start = 0;
    p.end = 3;
    p.keys.push_back(fit::Key{0, Eigen::Vector3d(3, 5, 0), Eigen::Vector3d(5, 3, 0)});
    const fit::Scaling s = fit::make_scaling(p, Eigen::Vector3d::Zero());
    const std::vector<fit::UnitKey> keys = fit::unit_keys(p, s);
    ansatz = fit::Ansatz(keys, fit::KeyMode::exact);
    physics::SpringConstants c;
    c.omega2 = s.T * s.T;  // (omega T)^2, omega = 1 rad/s
    c.residual_scale = std::max(1.0, c.omega2);
    model = physics::Spring(c);
    const Eigen::VectorXd tau = Eigen::VectorXd::LinSpaced(n, 0.0, 1.0);
    tab = ansatz.tabulate(tau);
    in = fit::net_input(tau);
  }

  Eigen::VectorXd initial_point() const {
    Eigen::VectorXd x(net.num_params());
    net.init_params(1, x);
    return x;
  }

  // The loss and gradient fit_spring's Trainer::objective computes in exact mode (w_m = 1e-3, w_e = 0).
  double operator()(const Eigen::VectorXd& x, Eigen::VectorXd& grad) {
    grad.setZero();
    net.forward(x, in, 2, ws);
    fit::to_tau_derivatives(ws.out, n, 2);
    fit::Ansatz::wrap(tab, ws.out, 2, &f);
    fs.data = f;
    fs.n = n;
    df.zero_like(fs);
    const physics::Evaluation t = model.evaluate(fs, nullptr, {1e-3, 0}, &df, nullptr);
    fit::Ansatz::adjoint(tab, df.data, 2, &ws.d_out);
    fit::to_tau_derivatives(ws.d_out, n, 2);
    net.backward(x, ws, grad);
    return 1e-3 * t.terms[0];
  }
};

// Thread CPU time: the 2 cores are shared with other jobs, so wall time would count their turns too.
double cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

void set_counters(benchmark::State& state, double flops_per_epoch, double epochs, double seconds) {
  const double gflops = flops_per_epoch * epochs / seconds * 1e-9;
  state.counters["us_per_epoch"] = seconds / epochs * 1e6;
  state.counters["FLOP_per_epoch"] = flops_per_epoch;
  state.counters["GFLOPs"] = gflops;
  state.counters["pct_peak"] = 100 * gflops / kPeakGflops;
}

void NetForwardBackward(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const nn::Mlp net(nn::MlpShape{1, 16, 5, 3});
  Eigen::VectorXd p(net.num_params()), g(net.num_params());
  net.init_params(1, p);
  const Eigen::MatrixXd x = Eigen::RowVectorXd::LinSpaced(n, -1.0, 1.0);
  nn::Workspace ws;
  net.forward(p, x, 2, ws);
  const Eigen::MatrixXd d_out = Eigen::MatrixXd::Constant(3, 3 * n, 1e-3);
  const double t0 = cpu_seconds();
  for (auto _ : state) {
    net.forward(p, x, 2, ws);
    ws.d_out = d_out;
    g.setZero();
    net.backward(p, ws, g);
    benchmark::DoNotOptimize(g.data());
  }
  const double seconds = cpu_seconds() - t0;
  set_counters(state, net.flops(n, 2, true), static_cast<double>(state.iterations()), seconds);
}

void AdamEpoch(benchmark::State& state) {
  SpringEpoch problem(static_cast<int>(state.range(0)));
  Eigen::VectorXd x = problem.initial_point();
  nn::AdamOptions o;
  o.iterations = std::numeric_limits<int>::max();
  nn::Objective obj = [&](const Eigen::VectorXd& xx, Eigen::VectorXd& g) { return problem(xx, g); };
  // The timed loop runs inside nn::adam: each callback is the end of one epoch. The first epoch (before the
  // first KeepRunning) and the final evaluation (after the last) fall outside the benchmark's timer.
  double t0 = 0, t1 = 0;
  bool first = true;
  nn::adam(obj, x, o, [&](int, double) {
    if (first) {
      t0 = cpu_seconds();
      first = false;
    }
    const bool more = state.KeepRunning();
    if (!more) t1 = cpu_seconds();
    return more;
  });
  set_counters(state, problem.net.flops(problem.n, 2, true), static_cast<double>(state.iterations()),
               t1 - t0);
}

void Adam50k(benchmark::State& state) {
  constexpr int kEpochs = 50000;
  SpringEpoch problem(static_cast<int>(state.range(0)));
  nn::Objective obj = [&](const Eigen::VectorXd& xx, Eigen::VectorXd& g) { return problem(xx, g); };
  nn::AdamOptions o;
  o.iterations = kEpochs;
  double seconds = 0, loss = 0;
  for (auto _ : state) {
    Eigen::VectorXd x = problem.initial_point();
    const double t0 = cpu_seconds();
    loss = nn::adam(obj, x, o).loss;
    seconds += cpu_seconds() - t0;
  }
  set_counters(state, problem.net.flops(problem.n, 2, true), kEpochs * static_cast<double>(state.iterations()), seconds);
  state.counters["final_loss"] = loss;
  state.counters["cpu_s_total"] = seconds / static_cast<double>(state.iterations());
}

BENCHMARK(NetForwardBackward)->Arg(10)->Arg(100);
BENCHMARK(AdamEpoch)->Arg(10)->Arg(100);
BENCHMARK(Adam50k)->Arg(100)->Iterations(1)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
