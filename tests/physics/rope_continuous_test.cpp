#include "physics/rope_continuous.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace pinnbake::physics {
namespace {

RopeConstants unit_constants(double omega2, double gamma, double g) {
  RopeConstants c;
  c.mu = {0, 1};
  c.rest = {1};
  c.omega2 = omega2;
  c.gamma = gamma;
  c.gravity = Eigen::Vector3d(0, -g, 0);
  c.constitutive_scale = 10;
  c.residual_scale = g;
  return c;
}

// The continuous rope hanging at rest from u = 0 (the analytic static solution, not the lumped chain's):
// tension P = g (1 - u) and strain P / omega2, so y_u = -(1 + g (1 - u) / omega2) e_y and y_uu = g / omega2 e_y.
// Both residuals vanish; a rope 1 % longer (strain off by 0.01) misses the constitutive relation by kc 0.01.
TEST(ContinuousRope, HangingRestHasZeroResidual) {
  const double omega2 = 40, g = 0.3;
  const ContinuousRope rope(unit_constants(omega2, 1.5, g));
  const int n = 5;
  for (double extra : {0.0, 0.01}) {
    Streams f(4, n, 2, 2);
    for (int j = 0; j < n; ++j) {
      const double u = j / (n - 1.0);
      f.d(1)(1, j) = -(1 + g * (1 - u) / omega2 + extra);
      f.dd(1)(1, j) = g / omega2;
      f.value()(1, j) = -(u + g * (u - u * u / 2) / omega2 + extra * u);
      f.value()(3, j) = g * (1 - u);
      f.d(1)(3, j) = -g;
    }
    const Evaluation ev = rope.evaluate(f, nullptr, {1, 1}, nullptr, nullptr);
    EXPECT_LT(ev.terms[0], 1e-28) << extra;
    EXPECT_NEAR(ev.terms[1], std::pow(10 * extra, 2), 1e-14) << extra;
  }
}

// The adjoints of both terms and of the learned parameters against central differences, at random streams.
TEST(ContinuousRope, GradientMatchesFiniteDifferences) {
  RopeConstants c = unit_constants(30, 0.8, 0.4);
  c.learn_omega = c.learn_gamma = true;
  const ContinuousRope rope(c);
  const int n = 4;
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> U(-1, 1);
  Streams f(4, n, 2, 2);
  for (Eigen::Index k = 0; k < f.data.size(); ++k) f.data.data()[k] = U(rng);
  std::vector<double> theta = rope.initial_params();
  const std::vector<double> w = {1, 0.7};
  const auto loss = [&](const Streams& s, const std::vector<double>& th) {
    const Evaluation e = rope.evaluate(s, th.data(), w, nullptr, nullptr);
    return w[0] * e.terms[0] + w[1] * e.terms[1];
  };
  Streams df;
  df.zero_like(f);
  std::vector<double> dth(theta.size(), 0);
  rope.evaluate(f, theta.data(), w, &df, dth.data());
  const double h = 1e-6;
  for (Eigen::Index k = 0; k < f.data.size(); ++k) {
    Streams a = f, b = f;
    a.data.data()[k] += h;
    b.data.data()[k] -= h;
    const double fd = (loss(a, theta) - loss(b, theta)) / (2 * h);
    EXPECT_NEAR(df.data.data()[k], fd, 1e-6 * std::max(1.0, std::abs(fd))) << "stream entry " << k;
  }
  for (std::size_t i = 0; i < theta.size(); ++i) {
    std::vector<double> a = theta, b = theta;
    a[i] += h;
    b[i] -= h;
    const double fd = (loss(f, a) - loss(f, b)) / (2 * h);
    EXPECT_NEAR(dth[i], fd, 1e-6 * std::max(1.0, std::abs(fd))) << "theta " << i;
  }
}

}  // namespace
}  // namespace pinnbake::physics
