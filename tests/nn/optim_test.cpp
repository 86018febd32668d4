#include "nn/optim.h"

#include <gtest/gtest.h>

#include <Eigen/QR>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <vector>

namespace pinnbake::nn {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Convex quadratic 0.5 (x - c)' A (x - c) + f_min, A = B'B + I (SPD, condition ~ 1e2), minimiser c.
struct Quadratic {
  Eigen::MatrixXd A;
  Eigen::VectorXd c;
  double f_min = 0.25;
  explicit Quadratic(int n) : A(n, n), c(n) {
    Eigen::MatrixXd B(n, n);
    for (int i = 0; i < n; ++i) {
      c[i] = 0.5 * i - 1.0;
      for (int j = 0; j < n; ++j) B(i, j) = std::sin(1.0 + 3.0 * i + 7.0 * j);
    }
    A = B.transpose() * B + Eigen::MatrixXd::Identity(n, n);
  }
  double operator()(const Eigen::VectorXd& x, Eigen::VectorXd& g) const {
    const Eigen::VectorXd e = x - c;
    g = A * e;
    return 0.5 * e.dot(g) + f_min;
  }
};

// Rosenbrock: minimum 0 at (1, 1).
double rosenbrock(const Eigen::VectorXd& x, Eigen::VectorXd& g) {
  const double a = 1 - x[0], b = x[1] - x[0] * x[0];
  g[0] = -2 * a - 400 * x[0] * b;
  g[1] = 200 * b;
  return a * a + 100 * b * b;
}

Eigen::VectorXd rosenbrock_start() { return Eigen::Vector2d(-1.2, 1.0); }

// 1D (x - centre)^2, defined only for x < wall: NaN beyond (NaN loss, or only a NaN gradient).
struct Walled {
  double centre, wall;
  bool nan_gradient_only = false;
  double operator()(const Eigen::VectorXd& x, Eigen::VectorXd& g) const {
    if (x[0] >= wall) {
      g[0] = kNaN;
      return nan_gradient_only ? 1.0 : kNaN;
    }
    g[0] = 2 * (x[0] - centre);
    return (x[0] - centre) * (x[0] - centre);
  }
};

double value(const Objective& f, const Eigen::VectorXd& x) {
  Eigen::VectorXd g(x.size());
  return f(x, g);
}

// ---------------------------------------------------------------- known minima

TEST(Lbfgs, QuadraticReachesTheKnownMinimiser) {
  constexpr double kTol = 1e-9;  // on x, where the condition number ~1e2 leaves ~1e-14 of headroom
  const Quadratic q(12);
  for (int history : {20, 3}) {
    Eigen::VectorXd x = Eigen::VectorXd::Constant(12, 4.0);
    LbfgsOptions o;
    o.history = history;
    o.gradient_tolerance = 1e-12;
    const OptimResult r = lbfgs(q, x, o);
    EXPECT_FALSE(r.failed());
    EXPECT_LE((x - q.c).lpNorm<Eigen::Infinity>(), kTol) << "history " << history << " " << to_string(r.reason);
    EXPECT_NEAR(r.loss, q.f_min, 1e-15) << "history " << history;
    EXPECT_EQ(r.loss, value(q, x)) << "the reported loss is that of the returned x";
  }
}

TEST(Lbfgs, RosenbrockReachesOneOne) {
  constexpr double kTol = 1e-7;
  Eigen::VectorXd x = rosenbrock_start();
  LbfgsOptions o;
  const OptimResult r = lbfgs(rosenbrock, x, o);
  EXPECT_FALSE(r.failed()) << to_string(r.reason);
  EXPECT_NEAR(x[0], 1.0, kTol);
  EXPECT_NEAR(x[1], 1.0, kTol);
  EXPECT_LE(r.loss, 1e-14);
  // A working strong-Wolfe L-BFGS needs ~35-45 iterations here (Nocedal & Wright report ~30-40 for
  // BFGS); hundreds would mean a broken direction or line search.
  EXPECT_LE(r.iterations, 100);
  EXPECT_LE(r.evaluations, 2 * r.iterations + 10);
}

TEST(Adam, QuadraticApproachesTheKnownMinimiser) {
  // Constant-rate Adam settles within ~lr of the minimiser.
  constexpr double kRate = 1e-3, kTol = 1e-3;
  const Quadratic q(6);
  Eigen::VectorXd x = Eigen::VectorXd::Zero(6);
  AdamOptions o;
  o.iterations = 20000;
  o.learning_rate = kRate;
  const OptimResult r = adam(q, x, o);
  EXPECT_FALSE(r.failed());
  EXPECT_EQ(r.reason, StopReason::iterations);
  EXPECT_LE((x - q.c).lpNorm<Eigen::Infinity>(), kTol);
  EXPECT_EQ(r.loss, value(q, x));
}

TEST(Adam, RosenbrockApproachesOneOne) {
  constexpr double kTol = 2e-2;
  Eigen::VectorXd x = rosenbrock_start();
  AdamOptions o;
  o.iterations = 20000;
  o.learning_rate = 1e-2;
  const OptimResult r = adam(rosenbrock, x, o);
  EXPECT_FALSE(r.failed());
  EXPECT_NEAR(x[0], 1.0, kTol);
  EXPECT_NEAR(x[1], 1.0, 2 * kTol);
}

// ---------------------------------------------------------------- stop reasons

TEST(Lbfgs, StopsAtMaxIterations) {
  Eigen::VectorXd x = rosenbrock_start();
  LbfgsOptions o;
  o.max_iterations = 3;
  const OptimResult r = lbfgs(rosenbrock, x, o);
  EXPECT_EQ(r.reason, StopReason::iterations);
  EXPECT_EQ(r.iterations, 3);
  EXPECT_LT(r.loss, value(rosenbrock, rosenbrock_start()));
}

TEST(Lbfgs, StopsOnGradientTolerance) {
  constexpr double kGradTol = 1e-5;
  const Quadratic q(8);
  Eigen::VectorXd x = Eigen::VectorXd::Constant(8, -3.0);
  LbfgsOptions o;
  o.gradient_tolerance = kGradTol;
  o.relative_tolerance = 0;  // only the gradient test can stop it
  const OptimResult r = lbfgs(q, x, o);
  EXPECT_EQ(r.reason, StopReason::converged_gradient);
  Eigen::VectorXd g(8);
  q(x, g);
  EXPECT_LE(g.lpNorm<Eigen::Infinity>(), kGradTol);
}

TEST(Lbfgs, StartAtTheMinimumStopsWithoutIterating) {
  const Quadratic q(4);
  Eigen::VectorXd x = q.c;
  const OptimResult r = lbfgs(q, x, LbfgsOptions{});
  EXPECT_EQ(r.reason, StopReason::converged_gradient);
  EXPECT_EQ(r.iterations, 0);
  EXPECT_EQ(r.evaluations, 1);
  EXPECT_EQ(x, q.c);
}

// The loss test must fire on the first iteration that completes `patience` consecutive relative changes
// <= tol, recomputed here from the losses the callback saw. Rosenbrock + 1, so the loss levels off at 1
// instead of reaching an exact 0 with a zero gradient.
TEST(Lbfgs, StopsOnRelativeToleranceAfterPatience) {
  constexpr double kRelTol = 1e-6;
  const Objective shifted = [](const Eigen::VectorXd& x, Eigen::VectorXd& g) { return 1 + rosenbrock(x, g); };
  for (int patience : {1, 2, 4}) {
    Eigen::VectorXd x = rosenbrock_start();
    LbfgsOptions o;
    o.relative_tolerance = kRelTol;
    o.patience = patience;
    o.gradient_tolerance = 0;
    std::vector<double> losses{value(shifted, x)};
    const OptimResult r = lbfgs(shifted, x, o, [&](int, double loss) {
      losses.push_back(loss);
      return true;
    });
    ASSERT_EQ(r.reason, StopReason::plateau) << "patience " << patience;
    int quiet = 0, expected_stop = -1;
    for (std::size_t k = 1; k < losses.size() && expected_stop < 0; ++k) {
      const double a = losses[k - 1], b = losses[k];
      quiet = std::abs(a - b) <= kRelTol * std::max({std::abs(a), std::abs(b), 1e-300}) ? quiet + 1 : 0;
      if (quiet >= patience) expected_stop = static_cast<int>(k);
    }
    EXPECT_EQ(r.iterations, expected_stop) << "patience " << patience;
    EXPECT_EQ(r.iterations + 1, static_cast<int>(losses.size()));
  }
}

TEST(Adam, RunsExactlyTheRequestedIterations) {
  const Quadratic q(3);
  for (int n : {0, 1, 17}) {
    Eigen::VectorXd x = Eigen::VectorXd::Zero(3);
    AdamOptions o;
    o.iterations = n;
    int calls = 0;
    const OptimResult r = adam(q, x, o, [&](int, double) { return ++calls > 0; });
    EXPECT_EQ(r.reason, StopReason::iterations);
    EXPECT_EQ(r.iterations, n);
    EXPECT_EQ(calls, n);
    EXPECT_EQ(r.evaluations, n + 1) << "one more evaluation gives the loss of the returned x";
    EXPECT_EQ(r.loss, value(q, x));
  }
}

// ---------------------------------------------------------------- non-finite objectives

// The first trial step overshoots into the NaN region; the line search must back off and still converge.
TEST(Lbfgs, BacksOffANonFiniteRegionAndConverges) {
  for (bool grad_only : {false, true}) {
    const Walled f{0.5, 0.8, grad_only};
    Eigen::VectorXd x = Eigen::VectorXd::Constant(1, -10.0);
    const OptimResult r = lbfgs(f, x, LbfgsOptions{});
    EXPECT_FALSE(r.failed()) << to_string(r.reason);
    EXPECT_NEAR(x[0], 0.5, 1e-8);
    EXPECT_TRUE(std::isfinite(r.loss));
  }
}

// The minimum lies beyond the wall: the optimiser must stop on the finite side and say it failed.
TEST(Lbfgs, MinimumBehindANonFiniteWallIsReportedAsFailure) {
  for (bool grad_only : {false, true}) {
    const Walled f{3.0, 2.0, grad_only};
    Eigen::VectorXd x = Eigen::VectorXd::Constant(1, 0.0);
    const OptimResult r = lbfgs(f, x, LbfgsOptions{});
    EXPECT_TRUE(r.failed()) << to_string(r.reason) << " grad_only " << grad_only;
    EXPECT_EQ(r.reason, StopReason::non_finite);
    ASSERT_TRUE(x.allFinite());
    EXPECT_LT(x[0], 2.0);
    EXPECT_GT(x[0], 1.9) << "it still walked up to the wall";
    EXPECT_EQ(r.loss, value(f, x));
  }
}

TEST(Lbfgs, NonFiniteStartIsAFailureAndLeavesXAlone) {
  const Walled f{3.0, 2.0, false};
  Eigen::VectorXd x = Eigen::VectorXd::Constant(1, 2.5);
  const OptimResult r = lbfgs(f, x, LbfgsOptions{});
  EXPECT_TRUE(r.failed());
  EXPECT_EQ(r.iterations, 0);
  EXPECT_EQ(x[0], 2.5);
}

TEST(Adam, SteppingIntoANonFiniteRegionRestoresTheBestFinitePoint) {
  for (bool grad_only : {false, true}) {
    const Walled f{3.0, 2.0, grad_only};
    Eigen::VectorXd x = Eigen::VectorXd::Constant(1, 1.5);
    AdamOptions o;
    o.iterations = 1000;
    o.learning_rate = 0.05;  // ~lr per step: the wall is ~10 steps away
    double best_seen = std::numeric_limits<double>::infinity();
    const OptimResult r = adam(f, x, o, [&](int, double loss) {
      best_seen = std::min(best_seen, loss);
      return true;
    });
    EXPECT_TRUE(r.failed());
    EXPECT_EQ(r.reason, StopReason::non_finite);
    ASSERT_TRUE(x.allFinite());
    EXPECT_LT(x[0], 2.0);
    EXPECT_GT(x[0], 2.0 - 2 * o.learning_rate);
    EXPECT_EQ(r.loss, value(f, x));
    EXPECT_EQ(r.loss, best_seen);
    EXPECT_LT(r.iterations, 20);
  }
}

TEST(Adam, NonFiniteStartIsAFailureAndLeavesXAlone) {
  const Walled f{3.0, 2.0, false};
  Eigen::VectorXd x = Eigen::VectorXd::Constant(1, 2.5);
  AdamOptions o;
  o.iterations = 10;
  const OptimResult r = adam(f, x, o);
  EXPECT_TRUE(r.failed());
  EXPECT_EQ(r.iterations, 0);
  EXPECT_EQ(x[0], 2.5);
}

// ---------------------------------------------------------------- callback contract

TEST(Lbfgs, CallbackSeesTheNewIterateAndCanStop) {
  constexpr int kStopAfter = 4;
  Eigen::VectorXd x = rosenbrock_start();
  std::vector<int> seen;
  Eigen::VectorXd previous = x;
  const OptimResult r = lbfgs(rosenbrock, x, LbfgsOptions{}, [&](int it, double loss) {
    seen.push_back(it);
    EXPECT_EQ(loss, value(rosenbrock, x)) << "iteration " << it << ": loss is that of x";
    EXPECT_NE(x, previous) << "iteration " << it << ": x moved before the callback";
    previous = x;
    return it + 1 < kStopAfter;
  });
  EXPECT_EQ(r.reason, StopReason::callback);
  EXPECT_EQ(r.iterations, kStopAfter);
  EXPECT_EQ(seen, (std::vector<int>{0, 1, 2, 3}));
  EXPECT_EQ(x, previous) << "the returned x is the one the last callback saw";
}

// Adam's callback sees the stepped x and the loss of the point the step was taken from (the new loss is
// not known without another evaluation). First step, by hand: m_hat = g, v_hat = g^2, so
// x1 = x0 - lr g / (|g| + eps).
TEST(Adam, CallbackSeesTheNewIterateAndCanStop) {
  const Quadratic q(3);
  const Eigen::VectorXd x0 = Eigen::VectorXd::Zero(3);
  Eigen::VectorXd g0(3);
  const double f0 = q(x0, g0);
  Eigen::VectorXd x = x0;
  AdamOptions o;
  o.iterations = 100;
  o.learning_rate = 0.01;
  int calls = 0;
  const OptimResult r = adam(q, x, o, [&](int it, double loss) {
    ++calls;
    EXPECT_EQ(it, 0);
    EXPECT_EQ(loss, f0);
    for (int i = 0; i < 3; ++i)
      EXPECT_NEAR(x[i], x0[i] - o.learning_rate * g0[i] / (std::abs(g0[i]) + o.epsilon), 1e-16);
    return false;
  });
  EXPECT_EQ(calls, 1);
  EXPECT_EQ(r.reason, StopReason::callback);
  EXPECT_EQ(r.iterations, 1);
  EXPECT_FALSE(r.failed());
}

// ---------------------------------------------------------------- determinism

TEST(Optim, RerunsAreBitIdentical) {
  auto run_lbfgs = [] {
    Eigen::VectorXd x = rosenbrock_start();
    const OptimResult r = lbfgs(rosenbrock, x, LbfgsOptions{});
    return std::pair{x, r};
  };
  auto run_adam = [] {
    Eigen::VectorXd x = rosenbrock_start();
    AdamOptions o;
    o.iterations = 3000;
    const OptimResult r = adam(rosenbrock, x, o);
    return std::pair{x, r};
  };
  for (auto run : {+run_lbfgs, +run_adam}) {
    const auto [xa, ra] = run();
    const auto [xb, rb] = run();
    EXPECT_EQ(xa, xb);
    EXPECT_EQ(ra.loss, rb.loss);
    EXPECT_EQ(ra.iterations, rb.iterations);
    EXPECT_EQ(ra.evaluations, rb.evaluations);
    EXPECT_EQ(ra.reason, rb.reason);
  }
}

}  // namespace
}  // namespace pinnbake::nn

namespace pinnbake::nn {
namespace {

// Rosenbrock as residuals r = (10 (x1 - x0^2), 1 - x0), minimum 0 at (1, 1).
Residuals rosenbrock() {
  return [](const Eigen::VectorXd& x, Eigen::VectorXd& r, Eigen::MatrixXd* Jt) {
    r.resize(2);
    r << 10 * (x[1] - x[0] * x[0]), 1 - x[0];
    if (Jt) {
      Jt->resize(2, 2);
      *Jt << -20 * x[0], -1, 10, 0;  // rows: parameters; columns: residuals
    }
    return true;
  };
}

// A linear least-squares problem A x = b of `rows` residuals in 5 parameters.
struct Linear {
  Eigen::MatrixXd A;
  Eigen::VectorXd b;
  explicit Linear(int rows) : A(rows, 5), b(rows) {
    for (int i = 0; i < A.size(); ++i) A.data()[i] = std::sin(1.7 * i * i + 0.3);  // i^2: an arithmetic progression would give rank 2
    for (int i = 0; i < rows; ++i) b[i] = std::cos(0.9 * i);
  }
  Residuals residuals() const {
    return [this](const Eigen::VectorXd& x, Eigen::VectorXd& r, Eigen::MatrixXd* Jt) {
      r = A * x - b;
      if (Jt) *Jt = A.transpose();
      return true;
    };
  }
};

// Rosenbrock as residuals r = (10 (x1 - x0^2), 1 - x0): a zero-residual problem Gauss-Newton solves to the
// rounding; LM must reach (1, 1) and stop by its own test, far below its cap.
TEST(LevenbergMarquardt, RosenbrockResidualsReachOneOneAndConverge) {
  const Residuals f = rosenbrock();
  Eigen::VectorXd x(2);
  x << -1.2, 1;
  const OptimResult r = levenberg_marquardt(f, x, LmOptions{});
  EXPECT_NEAR(x[0], 1, 1e-10);
  EXPECT_NEAR(x[1], 1, 1e-10);
  EXPECT_NE(r.reason, StopReason::iterations);
  EXPECT_LT(r.iterations, 100);
}

// An over-determined linear least-squares problem (more residuals than parameters, and the reverse through
// a wide one): the minimiser is the normal equations' solution, in a few steps.
TEST(LevenbergMarquardt, LinearLeastSquaresReachesTheNormalEquationsSolution) {
  for (int rows : {12, 3}) {
    const Linear problem(rows);
    const Eigen::MatrixXd& A = problem.A;
    const Eigen::VectorXd& b = problem.b;
    const Residuals f = problem.residuals();
    Eigen::VectorXd x = Eigen::VectorXd::Zero(5);
    const OptimResult r = levenberg_marquardt(f, x, LmOptions{});
    // The minimum-residual value (for the wide case: any exact solution has residual 0).
    const Eigen::VectorXd best = A.completeOrthogonalDecomposition().solve(b);
    EXPECT_NEAR((A * x - b).squaredNorm(), (A * best - b).squaredNorm(), 1e-12) << rows;
    EXPECT_NE(r.reason, StopReason::iterations) << rows;
  }
}

// The exact form's optimality test: on a linear problem with a residual left at its minimum, the step after
// the first predicts almost nothing, and the solver must say it stopped on that test (StopReason::optimality),
// not on the loss plateau (StopReason::plateau: `patience` steps, here out of reach). Fails if the test is not
// taken, or taken but reported as the plateau.
TEST(LevenbergMarquardt, ExactStepsStopOnTheOptimalityTest) {
  const Linear problem(12);
  const Residuals f = problem.residuals();
  LmOptions o;
  o.tolerance = 1e-6;
  o.patience = 100;
  Eigen::VectorXd x = Eigen::VectorXd::Zero(5);
  const OptimResult r = levenberg_marquardt(f, x, o);
  EXPECT_EQ(r.reason, StopReason::optimality) << to_string(r.reason);
  EXPECT_LE(r.iterations, 5);
}

// A zero-residual problem whose residuals carry rounding's noise: r = A (x - x*) + eta(x), eta of 1e-17 per
// entry drawn from x's bits (as a computed residual's last digits depend on its inputs'), so that at x* the
// loss is ~1e-33 and the Gauss-Newton model predicts reductions the noise never gives.
struct NoisyZero {
  Linear linear{12};
  Eigen::VectorXd star = Eigen::VectorXd::LinSpaced(5, -1, 1);
  Residuals residuals() const {
    return [this](const Eigen::VectorXd& x, Eigen::VectorXd& r, Eigen::MatrixXd* Jt) {
      std::uint64_t h = 1469598103934665603ull;
      for (Eigen::Index i = 0; i < x.size(); ++i) {
        std::uint64_t bits;
        std::memcpy(&bits, &x[i], sizeof bits);
        h = (h ^ bits) * 1099511628211ull;
      }
      r = linear.A * (x - star);
      for (Eigen::Index i = 0; i < r.size(); ++i) {
        h = (h ^ static_cast<std::uint64_t>(i)) * 1099511628211ull;
        r[i] += 1e-17 * (static_cast<double>(h >> 11) / 9007199254740992.0 - 0.5);
      }
      if (Jt) *Jt = linear.A.transpose();
      return true;
    };
  }
};

// LmOptions::zero_loss, in both forms: a start at rounding's floor is optimal as it stands (no step, x kept),
// and a start away from it stops on the step that reaches it. Regression: the spring-bone windows start on
// their integrator's chain, at that floor, and took 3-6 steps each that lowered nothing, ending on the plateau
// rule or a rejected step. Fails if the floor is not tested at the start or after a step.
TEST(LevenbergMarquardt, ALossAtRoundingsFloorIsOptimal) {
  const NoisyZero problem;
  const Residuals f = problem.residuals();
  for (int cg : {0, 5}) {
    LmOptions o;
    o.cg_iterations = cg;
    o.zero_loss = 1e-28;
    Eigen::VectorXd x = problem.star;
    OptimResult r = levenberg_marquardt(f, x, o);
    EXPECT_EQ(r.reason, StopReason::optimality) << cg << ": " << to_string(r.reason);
    EXPECT_EQ(r.iterations, 0) << cg;
    EXPECT_EQ(x, problem.star) << cg;
    EXPECT_LE(r.loss, 1e-28) << cg;

    x = Eigen::VectorXd::Zero(5);
    r = levenberg_marquardt(f, x, o);
    EXPECT_EQ(r.reason, StopReason::optimality) << cg << ": " << to_string(r.reason);
    // The exact form's damping starts at 1e-3 of diag(J^T J) and shrinks by at most 3x per step.
    EXPECT_LE(r.iterations, cg > 0 ? 2 : 8) << cg;
    EXPECT_LE(r.loss, 1e-28) << cg;
    EXPECT_LT((x - problem.star).norm(), 1e-12) << cg;
  }
}

// The trust-region form (LmOptions::cg_iterations > 0, Steihaug's conjugate gradients for the step) on the
// same Rosenbrock residuals, with the diagonal preconditioner and with one block over both parameters:
// it must reach (1, 1), stop on an optimality test (not the cap, not a collapsed radius), and rerun
// bit for bit. Fails if the path's steps are not descent steps (the radius collapses: line_search), if
// the preconditioner's solve is wrong (the steps stall far from (1, 1)) or if the stop never fires.
TEST(LevenbergMarquardt, TrustRegionConjugateGradientsReachRosenbrocksMinimum) {
  const Residuals f = rosenbrock();
  for (const std::vector<std::vector<int>>& blocks : {std::vector<std::vector<int>>{}, std::vector<std::vector<int>>{{0, 1}}}) {
    LmOptions o;
    o.cg_iterations = 2;
    o.blocks = blocks;
    Eigen::VectorXd x(2), again(2);
    x << -1.2, 1;
    again = x;
    const OptimResult r = levenberg_marquardt(f, x, o);
    levenberg_marquardt(f, again, o);
    EXPECT_NEAR(x[0], 1, 1e-10) << blocks.size();
    EXPECT_NEAR(x[1], 1, 1e-10) << blocks.size();
    // converged_gradient: at the minimum no step predicts a reduction at all (the gradient is round-off).
    EXPECT_TRUE(r.reason == StopReason::optimality || r.reason == StopReason::converged_gradient) << to_string(r.reason);
    EXPECT_LT(r.iterations, 100) << blocks.size();
    EXPECT_EQ(x[0], again[0]);
    EXPECT_EQ(x[1], again[1]);
  }
}

// On a linear least-squares problem with as many conjugate-gradient products as parameters, the path's end
// is the normal equations' solution (to rounding): one step reaches the minimum and the next test stops.
// With blocks that split the parameters unevenly the preconditioned path must reach the same point. Fails
// if the predicted reduction is not the model's (the stop fires early or never) or the blocks' gather and
// scatter mix up parameters.
TEST(LevenbergMarquardt, TrustRegionConjugateGradientsSolveLinearLeastSquares) {
  const Linear problem(12);
  const Eigen::MatrixXd& A = problem.A;
  const Eigen::VectorXd& b = problem.b;
  const Residuals f = problem.residuals();
  const Eigen::VectorXd best = A.colPivHouseholderQr().solve(b);
  for (const std::vector<std::vector<int>>& blocks :
       {std::vector<std::vector<int>>{}, std::vector<std::vector<int>>{{3, 0}, {4, 1, 2}}, std::vector<std::vector<int>>{{2}}}) {
    LmOptions o;
    o.cg_iterations = 5;
    o.cg_tolerance = 1e-12;
    o.blocks = blocks;
    Eigen::VectorXd x = Eigen::VectorXd::Zero(5);
    const OptimResult r = levenberg_marquardt(f, x, o);
    EXPECT_NEAR((A * x - b).squaredNorm(), (A * best - b).squaredNorm(), 1e-12) << blocks.size();
    EXPECT_LE((x - best).cwiseAbs().maxCoeff(), 1e-8) << blocks.size();
    EXPECT_TRUE(r.reason == StopReason::optimality || r.reason == StopReason::converged_gradient) << to_string(r.reason);
    EXPECT_LE(r.iterations, 2) << blocks.size();
  }
}

}  // namespace
}  // namespace pinnbake::nn
