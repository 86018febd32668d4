#include "nn/varpro.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

namespace pinnbake::nn {
namespace {

// Two right-hand sides sharing one nonlinear basis: y_r(t) = w_r0 exp(-theta0 t) + w_r1 exp(-theta1 t) + w_r2
// at m points, the classical separable exponential fit. With data from known rates and weights the
// optimum is exact (zero residual) there.
struct Exponentials {
  Eigen::VectorXd t;
  Eigen::MatrixXd data;  // m x 2
  explicit Exponentials(const Eigen::Vector2d& rates, double noise = 0) {
    const int m = 40;
    t = Eigen::VectorXd::LinSpaced(m, 0, 3);
    data.resize(m, 2);
    for (int j = 0; j < m; ++j) {
      data(j, 0) = 2 * std::exp(-rates[0] * t[j]) - 0.5 * std::exp(-rates[1] * t[j]) + 0.3 + noise * std::sin(7.0 * j);
      data(j, 1) = -1 * std::exp(-rates[0] * t[j]) + 1.5 * std::exp(-rates[1] * t[j]) - 0.1 + noise * std::cos(5.0 * j);
    }
  }
  Separable problem() const {
    Separable p;
    p.q = 2;
    p.linear = [this](const Eigen::VectorXd& th, Eigen::MatrixXd& A, Eigen::MatrixXd& Y) {
      A.resize(t.size(), 3);
      A.col(0) = (-th[0] * t.array()).exp().matrix();
      A.col(1) = (-th[1] * t.array()).exp().matrix();
      A.col(2).setOnes();
      Y = data;
      return true;
    };
    p.derivative = [this](const Eigen::VectorXd& th, const Eigen::MatrixXd& W, Eigen::MatrixXd& D) {
      const Eigen::Index m = t.size();
      D.resize(2 * m, 2);
      for (int r = 0; r < 2; ++r)
        for (int i = 0; i < 2; ++i)
          D.block(r * m, i, m, 1) = (W(i, r) * -t.array() * (-th[i] * t.array()).exp()).matrix();
      return true;
    };
    return p;
  }
};

double reduced_loss(const Separable& p, const Eigen::VectorXd& th, double ridge) {
  Eigen::MatrixXd W, R;
  EXPECT_TRUE(solve_linear(p, th, ridge, W, &R));
  return R.squaredNorm();
}

// Exact data: the solver finds the rates and the weights. Fails if the Jacobian's sign or its per-column
// stacking were wrong (Gauss-Newton then walks away from, or stalls before, the rates).
TEST(Varpro, RecoversTheRatesAndWeightsOfExactData) {
  const Exponentials e(Eigen::Vector2d(0.7, 3.0));
  const Separable p = e.problem();
  Eigen::VectorXd th(2);
  th << 0.3, 5.0;
  VarproOptions o;
  o.ridge = 0;
  const VarproResult r = variable_projection(p, th, o);
  EXPECT_TRUE(r.reason == StopReason::optimality || r.reason == StopReason::converged_gradient) << to_string(r.reason);
  EXPECT_NEAR(th[0], 0.7, 1e-7);
  EXPECT_NEAR(th[1], 3.0, 1e-7);
  EXPECT_NEAR(r.W(0, 0), 2, 1e-6);
  EXPECT_NEAR(r.W(1, 1), 1.5, 1e-6);
  EXPECT_NEAR(r.W(2, 0), 0.3, 1e-6);
  EXPECT_LT(r.iterations, 30);
}

// Noisy data: the optimum has a non-zero residual, where Kaufman's Jacobian is only approximate; the stop
// must still be at a stationary point of the reduced loss, checked by central differences of
// solve_linear's loss (the gradient the solver's J^T r stands for).
TEST(Varpro, StopsWhereTheReducedLossIsStationaryByFiniteDifferences) {
  const Exponentials e(Eigen::Vector2d(0.7, 3.0), 0.05);
  const Separable p = e.problem();
  Eigen::VectorXd th(2);
  th << 0.4, 4.0;
  const VarproOptions o;
  const VarproResult r = variable_projection(p, th, o);
  ASSERT_FALSE(r.failed());
  const double L = reduced_loss(p, th, o.ridge);
  EXPECT_NEAR(L, r.loss, 1e-12 * L);
  for (int i = 0; i < 2; ++i) {
    const double h = 1e-5;
    Eigen::VectorXd a = th, b = th;
    a[i] += h, b[i] -= h;
    const double g = (reduced_loss(p, a, o.ridge) - reduced_loss(p, b, o.ridge)) / (2 * h);
    EXPECT_LT(std::abs(g), 1e-6 * L) << "parameter " << i;
  }
  // And it is a minimum: a step off it in either direction raises the loss.
  for (int i = 0; i < 2; ++i) {
    Eigen::VectorXd a = th;
    a[i] *= 1.01;
    EXPECT_GT(reduced_loss(p, a, o.ridge), L);
  }
}

// Data far from any two exponentials: the projected residual stays large, its curvature is not J^T J's
// and Gauss-Newton converges only linearly. The structured secant term (VarproOptions::secant) reaches the
// same stationary point, judged by finite differences of the reduced loss, in a fraction of the steps.
// Fails if the secant update's sign or its model choice were wrong (then it is no faster, or stalls).
TEST(Varpro, SecantTermConvergesWhereALargeResidualSlowsGaussNewton) {
  const Exponentials e(Eigen::Vector2d(0.7, 3.0), 0.4);
  const Separable p = e.problem();
  VarproResult r[2];
  Eigen::VectorXd th[2];
  for (int secant = 0; secant < 2; ++secant) {
    th[secant] = Eigen::Vector2d(0.4, 4.0);
    VarproOptions o;
    o.secant = secant == 1;
    o.max_iterations = 1000;
    r[secant] = variable_projection(p, th[secant], o);
    ASSERT_FALSE(r[secant].failed()) << secant;
    std::printf("  secant %d: %d iterations, theta %.9f %.9f\n", secant, r[secant].iterations, th[secant][0], th[secant][1]);
  }
  EXPECT_TRUE(r[1].reason == StopReason::optimality || r[1].reason == StopReason::converged_gradient);
  EXPECT_LT(2 * r[1].iterations, r[0].iterations);
  EXPECT_LT((th[1] - th[0]).norm(), 1e-5);  // a flat valley: the stop leaves theta to about 1e-6
  const double L = reduced_loss(p, th[1], VarproOptions().ridge);
  for (int i = 0; i < 2; ++i) {
    const double h = 1e-5;
    Eigen::VectorXd a = th[1], b = th[1];
    a[i] += h, b[i] -= h;
    const double g = (reduced_loss(p, a, VarproOptions().ridge) - reduced_loss(p, b, VarproOptions().ridge)) / (2 * h);
    EXPECT_LT(std::abs(g), 1e-6 * L) << "parameter " << i;
  }
}

// Without nonlinear parameters it is one exact linear solve.
TEST(Varpro, NoNonlinearParametersIsOneLinearSolve) {
  Separable p;
  p.q = 0;
  p.linear = [](const Eigen::VectorXd&, Eigen::MatrixXd& A, Eigen::MatrixXd& Y) {
    A = (Eigen::MatrixXd(3, 2) << 1, 0, 0, 1, 1, 1).finished();
    Y = (Eigen::MatrixXd(3, 1) << 1, 2, 3).finished();
    return true;
  };
  p.derivative = [](const Eigen::VectorXd&, const Eigen::MatrixXd&, Eigen::MatrixXd&) { return false; };
  Eigen::VectorXd th;
  VarproOptions o;
  o.ridge = 0;
  const VarproResult r = variable_projection(p, th, o);
  EXPECT_EQ(r.iterations, 0);
  EXPECT_EQ(r.evaluations, 1);
  EXPECT_NEAR(r.W(0, 0), 1, 1e-14);
  EXPECT_NEAR(r.W(1, 0), 2, 1e-14);
  EXPECT_NEAR(r.loss, 0, 1e-24);
}

// A basis with a column A maps to nothing and two identical columns (the key correction's constants and
// linear functions do this to a network's features): the ridge keeps the weights bounded and the fit of
// the data intact, where a plain solve would return huge cancelling weights or fail.
TEST(Varpro, RidgeKeepsARedundantBasisBounded) {
  Separable p;
  p.q = 0;
  p.linear = [](const Eigen::VectorXd&, Eigen::MatrixXd& A, Eigen::MatrixXd& Y) {
    const Eigen::VectorXd t = Eigen::VectorXd::LinSpaced(20, 0, 1);
    A.resize(20, 4);
    A.col(0) = t;
    A.col(1) = t;
    A.col(2).setConstant(1e-300);
    A.col(3) = t.array().square().matrix();
    Y = (2 * t + 3 * t.array().square().matrix()).eval();
    return true;
  };
  p.derivative = [](const Eigen::VectorXd&, const Eigen::MatrixXd&, Eigen::MatrixXd&) { return false; };
  Eigen::VectorXd th;
  const VarproResult r = variable_projection(p, th, VarproOptions{});
  EXPECT_LT(r.W.cwiseAbs().maxCoeff(), 10);
  EXPECT_NEAR(r.W(0, 0) + r.W(1, 0), 2, 1e-6);
  EXPECT_NEAR(r.W(3, 0), 3, 1e-6);
  EXPECT_LT(r.loss, 1e-12);
}

// An affine basis A(theta) = e^theta0 B0 + theta1 B1 + B2 (smooth, unrelated columns), two right-hand sides.
struct Affine {
  Eigen::MatrixXd B[3], data;
  Affine() {
    const int m = 60, p = 5;
    const Eigen::VectorXd t = Eigen::VectorXd::LinSpaced(m, 0, 2);
    for (int s = 0; s < 3; ++s) {
      B[s].resize(m, p);
      for (int i = 0; i < p; ++i) B[s].col(i) = ((1.0 + i + 0.3 * s) * t.array() + s).cos().matrix() + (0.1 * (i + s)) * t;
    }
    data.resize(m, 2);
    for (int j = 0; j < m; ++j) data(j, 0) = std::sin(2.3 * t[j]) + t[j], data(j, 1) = std::exp(-t[j]) - 0.5;
  }
  Eigen::Vector3d coef(const Eigen::VectorXd& th) const { return Eigen::Vector3d(std::exp(th[0]), th[1], 1); }
  // as_affine: the Gram path (nn/varpro.h); else the same A formed for the QR.
  Separable problem(bool as_affine) const {
    Separable p;
    p.q = 2;
    if (as_affine) {
      p.terms = 3;
      p.basis.resize(B[0].cols(), 3 * B[0].rows());
      for (int s = 0; s < 3; ++s) p.basis.middleCols(s * B[0].rows(), B[0].rows()) = B[s].transpose();
      p.affine = [this](const Eigen::VectorXd& th, Eigen::VectorXd& c, Eigen::MatrixXd& Y) {
        c = coef(th);
        Y = data;
        return true;
      };
    }
    p.linear = [this](const Eigen::VectorXd& th, Eigen::MatrixXd& A, Eigen::MatrixXd& Y) {
      const Eigen::Vector3d c = coef(th);
      A = c[0] * B[0] + c[1] * B[1] + c[2] * B[2];
      Y = data;
      return true;
    };
    p.derivative = [this](const Eigen::VectorXd& th, const Eigen::MatrixXd& W, Eigen::MatrixXd& D) {
      const Eigen::Index m = data.rows();
      D.resize(2 * m, 2);
      for (int r = 0; r < 2; ++r) {
        D.block(r * m, 0, m, 1) = std::exp(th[0]) * B[0] * W.col(r);
        D.block(r * m, 1, m, 1) = B[1] * W.col(r);
      }
      return true;
    };
    return p;
  }
};

// The affine form's normal equations solve the QR's problem: the same optimum, weights and loss from the
// same start. Fails if the Gram blocks' assembly, the column scaling or the ridge in the normal matrix
// differed from the QR's augmented rows, or if Kaufman's Jacobian through the Cholesky factor were wrong
// (the steps would then stop elsewhere or later).
TEST(Varpro, AffineFormSolvesTheSameProblemAsTheQr) {
  const Affine a;
  VarproResult r[2];
  Eigen::VectorXd th[2];
  for (int f = 0; f < 2; ++f) {
    th[f] = Eigen::Vector2d(0.2, -0.4);
    r[f] = variable_projection(a.problem(f == 1), th[f], VarproOptions{});
    ASSERT_FALSE(r[f].failed()) << f;
  }
  EXPECT_NEAR(th[1][0], th[0][0], 1e-7);
  EXPECT_NEAR(th[1][1], th[0][1], 1e-7);
  EXPECT_LT((r[1].W - r[0].W).cwiseAbs().maxCoeff(), 1e-6 * r[0].W.cwiseAbs().maxCoeff());
  EXPECT_NEAR(r[1].loss, r[0].loss, 1e-10 * r[0].loss);
  // solve_linear (the QR) at the affine optimum gives the affine answer's loss.
  EXPECT_NEAR(reduced_loss(a.problem(true), th[1], VarproOptions{}.ridge), r[1].loss, 1e-10 * r[1].loss);
}

// The affine form ranks its candidate starts by the normal equations without their refinement step, then
// evaluates the one it takes in full: it takes the start whose loss by the QR (solve_linear) is least, or
// keeps the given one where none is lower, and ends where the QR form ends from the same starts. Fails if
// the rough ranking picked another start than the QR's losses do.
TEST(Varpro, AffineFormTakesTheCandidateStartTheQrRanksFirst) {
  const Affine a;
  const double ridge = VarproOptions{}.ridge;
  VarproOptions o;
  for (const Eigen::Vector2d& c : {Eigen::Vector2d(0.9, 0.6), Eigen::Vector2d(-0.3, 0.3), Eigen::Vector2d(0.0, 0.05), Eigen::Vector2d(0.5, -0.2)})
    o.starts.push_back(c);
  // From a start that candidates beat, then from the optimum it reaches, which none does.
  Eigen::VectorXd given = Eigen::Vector2d(0.2, -0.4);
  for (int pass = 0; pass < 2; ++pass) {
    int best = -1;
    double least = reduced_loss(a.problem(false), given, ridge);
    for (std::size_t i = 0; i < o.starts.size(); ++i) {
      const double l = reduced_loss(a.problem(false), o.starts[i], ridge);
      if (l < least) least = l, best = static_cast<int>(i);
    }
    ASSERT_EQ(best < 0, pass == 1) << best;
    VarproResult r[2];
    Eigen::VectorXd th[2];
    for (int f = 0; f < 2; ++f) {
      th[f] = given;
      r[f] = variable_projection(a.problem(f == 1), th[f], o);
      ASSERT_FALSE(r[f].failed()) << f;
    }
    EXPECT_EQ(r[1].start, best) << pass;
    EXPECT_EQ(r[0].start, best) << pass;
    EXPECT_NEAR(th[1][0], th[0][0], 1e-7);
    EXPECT_NEAR(th[1][1], th[0][1], 1e-7);
    EXPECT_NEAR(r[1].loss, r[0].loss, 1e-10 * r[0].loss);
    given = th[1];
  }
}

// The redundant basis of RidgeKeepsARedundantBasisBounded in the affine form: the normal matrix is singular
// but for the ridge's 1e-16 of its diagonal. The weights stay bounded and the data fitted (by the Cholesky
// factor or, where it fails, the QR). Fails if a factorisation that breaks down were taken as an answer.
TEST(Varpro, AffineFormKeepsARedundantBasisBounded) {
  const Eigen::VectorXd t = Eigen::VectorXd::LinSpaced(20, 0, 1);
  Separable p;
  p.q = 0;
  p.terms = 2;
  p.basis.setZero(4, 40);
  p.basis.row(0).head(20) = t.transpose();
  p.basis.row(1).head(20) = t.transpose();
  p.basis.row(2).head(20).setConstant(1e-300);
  p.basis.row(3).tail(20) = t.array().square().matrix().transpose();
  p.affine = [t](const Eigen::VectorXd&, Eigen::VectorXd& c, Eigen::MatrixXd& Y) {
    c = Eigen::Vector2d(1, 1);
    Y = (2 * t + 3 * t.array().square().matrix()).eval();
    return true;
  };
  p.derivative = [](const Eigen::VectorXd&, const Eigen::MatrixXd&, Eigen::MatrixXd&) { return false; };
  Eigen::VectorXd th;
  const VarproResult r = variable_projection(p, th, VarproOptions{});
  ASSERT_FALSE(r.failed());
  EXPECT_LT(r.W.cwiseAbs().maxCoeff(), 10);
  EXPECT_NEAR(r.W(0, 0) + r.W(1, 0), 2, 1e-6);
  EXPECT_NEAR(r.W(3, 0), 3, 1e-6);
  EXPECT_LT(r.loss, 1e-12);
}

// One frequency fitted to cos(5 t) over 10 s: the projected loss has a minimum near every frequency, and
// Gauss-Newton from 2 stays in its own. The candidate starts (VarproOptions::starts) put the first step in
// the deepest basin they sample; the given start is kept where no candidate is better. Fails without the
// scan (the fit stays near 2) or if it took a candidate with a larger loss.
TEST(Varpro, CandidateStartsReachTheDeepestMinimum) {
  const Eigen::VectorXd t = Eigen::VectorXd::LinSpaced(200, 0, 10);
  Separable p;
  p.q = 1;
  p.linear = [t](const Eigen::VectorXd& th, Eigen::MatrixXd& A, Eigen::MatrixXd& Y) {
    A.resize(t.size(), 2);
    A.col(0) = (th[0] * t.array()).cos().matrix();
    A.col(1) = (th[0] * t.array()).sin().matrix();
    Y = (5 * t.array()).cos().matrix();
    return true;
  };
  p.derivative = [t](const Eigen::VectorXd& th, const Eigen::MatrixXd& W, Eigen::MatrixXd& D) {
    D = (-W(0, 0) * t.array() * (th[0] * t.array()).sin() + W(1, 0) * t.array() * (th[0] * t.array()).cos()).matrix();
    return true;
  };
  VarproOptions o;
  Eigen::VectorXd local = Eigen::VectorXd::Constant(1, 2.0);
  variable_projection(p, local, o);
  EXPECT_GT(std::abs(local[0] - 5), 0.5) << "the test needs a start outside the optimum's basin";
  for (double w = 1; w <= 8; w += 0.25) o.starts.push_back(Eigen::VectorXd::Constant(1, w));
  Eigen::VectorXd th = Eigen::VectorXd::Constant(1, 2.0);
  const VarproResult r = variable_projection(p, th, o);
  EXPECT_NEAR(th[0], 5, 1e-8);
  EXPECT_EQ(o.starts[static_cast<std::size_t>(r.start)][0], 5);
  EXPECT_LT(r.loss, 1e-12);  // the ridge's share: exact data otherwise
  // From the optimum no candidate is better: the start is kept.
  Eigen::VectorXd at = Eigen::VectorXd::Constant(1, 5.0);
  EXPECT_EQ(variable_projection(p, at, o).start, -1);
}

// Non-finite evaluations are failures, not answers.
TEST(Varpro, NonFiniteBasisFails) {
  Separable p;
  p.q = 0;
  p.linear = [](const Eigen::VectorXd&, Eigen::MatrixXd& A, Eigen::MatrixXd& Y) {
    A = Eigen::MatrixXd::Constant(2, 1, NAN);
    Y = Eigen::MatrixXd::Ones(2, 1);
    return true;
  };
  Eigen::VectorXd th;
  EXPECT_TRUE(variable_projection(p, th, VarproOptions{}).failed());
}

}  // namespace
}  // namespace pinnbake::nn
