#include "physics/spring.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace pinnbake::physics {
namespace {

// Model::evaluate on plain 3 x 3n stream matrices (value | d/dtau | d2/dtau2).
Evaluation eval(const Spring& s, const Eigen::MatrixXd& f, int n, const double* theta, double w_m, double w_e,
                Eigen::MatrixXd* df = nullptr, double* dtheta = nullptr) {
  Streams in(3, n, 1, 2);
  in.data = f;
  Streams out(3, n, 1, 2);
  const Evaluation e = s.evaluate(in, theta, {w_m, w_e}, df ? &out : nullptr, dtheta);
  if (df) *df += out.data;
  return e;
}

// Streams (3 x 3n) of the analytic damped spring about `anchor` with gravity, in the unit problem.
Eigen::MatrixXd analytic_streams(const SpringConstants& c, int n) {
  const double w = std::sqrt(c.omega2 - c.gamma * c.gamma / 4);
  const double decay = c.gamma / 2;
  const Eigen::Vector3d A(0.3, -0.2, 0.1), B(0.1, 0.4, -0.3);
  const Eigen::Vector3d rest = c.anchor + c.gravity / c.omega2;
  Eigen::MatrixXd f(3, 3 * n);
  for (int j = 0; j < n; ++j) {
    const double t = j / (n - 1.0);
    const double e = std::exp(-decay * t), cs = std::cos(w * t), sn = std::sin(w * t);
    const Eigen::Vector3d u = A * cs + B * sn, u1 = -A * w * sn + B * w * cs, u2 = -w * w * u;
    f.col(j) = rest + e * u;
    f.col(n + j) = e * (u1 - decay * u);
    f.col(2 * n + j) = e * (u2 - 2 * decay * u1 + decay * decay * u);
  }
  return f;
}

TEST(Spring, AnalyticDampedSolutionHasZeroResidual) {
  SpringConstants c;
  c.omega2 = 40;
  c.gamma = 0.8;
  c.gravity = Eigen::Vector3d(0, -3, 0);
  c.anchor = Eigen::Vector3d(0.2, 0.1, -0.1);
  const int n = 50;
  const Evaluation t = eval(Spring(c), analytic_streams(c, n), n, nullptr, 1, 0);
  EXPECT_LT(t.terms[0], 1e-24);
}

TEST(Spring, RestoringSignNotTheThesisSign) {
  // Regression for the thesis's sign error (k f = m f''): x = cos(w t) must satisfy the equation, and the
  // exponential solution of the thesis's literal form must not.
  SpringConstants c;
  c.omega2 = 9;
  const int n = 20;
  Eigen::MatrixXd f = Eigen::MatrixXd::Zero(3, 3 * n), g = f;
  for (int j = 0; j < n; ++j) {
    const double t = j / (n - 1.0);
    f(0, j) = std::cos(3 * t), f(0, n + j) = -3 * std::sin(3 * t), f(0, 2 * n + j) = -9 * std::cos(3 * t);
    g(0, j) = std::exp(3 * t), g(0, n + j) = 3 * std::exp(3 * t), g(0, 2 * n + j) = 9 * std::exp(3 * t);
  }
  const Spring s(c);
  EXPECT_LT(eval(s, f, n, nullptr, 1, 0).terms[0], 1e-26);
  EXPECT_GT(eval(s, g, n, nullptr, 1, 0).terms[0], 1.0);
}

TEST(Spring, ConservedEnergyOfUndampedMotion) {
  SpringConstants c;
  c.omega2 = 25;
  const int n = 30;
  const Eigen::MatrixXd f = analytic_streams(c, n);
  c.energy_key_position = Eigen::Vector3d(f.col(0));
  c.energy_key_velocity = Eigen::Vector3d(f.col(n));
  const Evaluation t = eval(Spring(c), f, n, nullptr, 1, 1);
  EXPECT_LT(t.terms[1], 1e-24);
}

// Every adjoint against central finite differences, with a rest length (nonlinear force), learnable
// omega, damping and anchor, gravity and the energy term from a key.
TEST(Spring, GradientsMatchFiniteDifferences) {
  SpringConstants c;
  c.omega2 = 7;
  c.gamma = 0.3;
  c.gravity = Eigen::Vector3d(0.1, -0.5, 0.2);
  c.anchor = Eigen::Vector3d(0.3, -0.1, 0.2);
  c.rest_length = 0.4;
  c.learn_omega = c.learn_gamma = c.learn_anchor = true;
  c.energy_key_position = Eigen::Vector3d(0.5, 0.2, -0.4);
  c.energy_key_velocity = Eigen::Vector3d(-0.3, 0.6, 0.1);
  c.residual_scale = 7;
  const Spring s(c);
  const int n = 9;
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> U(-1, 1);
  Eigen::MatrixXd f(3, 3 * n);
  for (int i = 0; i < f.size(); ++i) f.data()[i] = U(rng);
  std::vector<double> theta = s.initial_params();
  for (double& v : theta) v += 0.1 * U(rng);
  const double wm = 0.7, we = 0.4;
  auto loss = [&](const Eigen::MatrixXd& ff, const std::vector<double>& th) {
    const Evaluation t = eval(s, ff, n, th.data(), wm, we);
    return wm * t.terms[0] + we * t.terms[1];
  };
  Eigen::MatrixXd df = Eigen::MatrixXd::Zero(3, 3 * n);
  std::vector<double> dth(theta.size(), 0.0);
  eval(s, f, n, theta.data(), wm, we, &df, dth.data());
  const double h = 1e-6;
  for (int i = 0; i < f.size(); ++i) {
    Eigen::MatrixXd fp = f, fm = f;
    fp.data()[i] += h;
    fm.data()[i] -= h;
    const double fd = (loss(fp, theta) - loss(fm, theta)) / (2 * h);
    EXPECT_NEAR(df.data()[i], fd, 1e-6 * std::max(1.0, std::abs(fd))) << "stream entry " << i;
  }
  for (std::size_t i = 0; i < theta.size(); ++i) {
    auto tp = theta, tm = theta;
    tp[i] += h;
    tm[i] -= h;
    const double fd = (loss(f, tp) - loss(f, tm)) / (2 * h);
    EXPECT_NEAR(dth[i], fd, 1e-6 * std::max(1.0, std::abs(fd))) << "theta " << i;
  }
}

TEST(Spring, ParametersArePositiveByConstruction) {
  SpringConstants c;
  c.omega2 = 4;
  c.gamma = 0;
  c.learn_omega = c.learn_gamma = true;
  const Spring s(c);
  const std::vector<double> th{-50, -50};
  const SpringConstants k = s.resolve(th.data());
  EXPECT_GT(k.omega2, 0);
  EXPECT_GE(k.gamma, 0);
  EXPECT_NEAR(s.resolve(s.initial_params().data()).omega2, 4, 1e-12);
}

}  // namespace
}  // namespace pinnbake::physics
