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

// A 3-node rope (u = 0, 0.4, 1) with two colliders: a sphere and a capsule along x, as prescribed rows
// after the network's (u, then the shapes). Contact (node 1, sphere) holds on u in (0, 0.4], (node 2,
// capsule) and (node 2, sphere) on (0.4, 1].
RopeConstants collider_constants() {
  RopeConstants c = unit_constants(30, 0.8, 0.4);
  c.mu = {0, 1, 1};
  c.rest = {0.4, 0.6};
  c.learn_omega = c.learn_gamma = true;
  c.colliders = 2;
  c.contacts = {{1, 0, 0.3}, {2, 1, 0.25}, {2, 0, 0.1}};
  return c;
}

Streams collider_streams(const std::vector<double>& u) {
  const int n = static_cast<int>(u.size()), C0 = ContinuousRope::collider_row();
  Streams f(C0 + 12, n, 2, 2);
  for (int j = 0; j < n; ++j) {
    f.value()(ContinuousRope::kPlaceRow, j) = u[static_cast<std::size_t>(j)];
    f.value().block<3, 1>(C0 + 9, j) = Eigen::Vector3d(2, 0, 0);  // the capsule from the origin along x by 2
  }
  return f;
}

// The collider term is the squared depth of the contacts that hold at each point's u, exact: a point at
// u = 0.2, 0.2 from the sphere's centre (reach 0.3), and one at u = 0.7, 0.15 above the capsule (reach
// 0.25) and 1.01 from the sphere (reach 0.1). Fails when a contact is taken on the wrong side of a node,
// or the capsule's nearest point or the rows' place is wrong.
TEST(ContinuousRope, ColliderTermIsTheSquaredDepthOfTheContactsThatHold) {
  const ContinuousRope rope(collider_constants());
  ASSERT_EQ(rope.terms().size(), 3u);
  Streams f = collider_streams({0.2, 0.7, 0.3});
  f.value().block<3, 1>(0, 0) = Eigen::Vector3d(0.2, 0, 0);
  f.value().block<3, 1>(0, 1) = Eigen::Vector3d(1, 0.15, 0);
  f.value().block<3, 1>(0, 2) = Eigen::Vector3d(1, 0.15, 0);  // inside the capsule, but on node 1's segment: no contact there
  const std::vector<double> theta = rope.initial_params();
  const Evaluation e = rope.evaluate(f, theta.data(), {0, 0, 1}, nullptr, nullptr);
  EXPECT_NEAR(e.pointwise(2, 0), 0.01, 1e-15);
  EXPECT_NEAR(e.pointwise(2, 1), 0.01, 1e-15);
  EXPECT_EQ(e.pointwise(2, 2), 0);
  EXPECT_NEAR(e.terms[2], 0.02 / 3, 1e-15);
}

// The least-squares form (physics/model.h LeastSquares) at random streams with the contacts penetrating:
// its mean squared residual is the weighted loss of evaluate, its stream and parameter blocks the
// residuals' central differences; and evaluate's adjoint of the collider term matches the loss's. Fails when
// a term's scale, the tension's coupling through e_u, a parameter's chain rule or a contact's row is wrong.
TEST(ContinuousRope, LeastSquaresFormMatchesLossAndFiniteDifferences) {
  const ContinuousRope rope(collider_constants());
  const std::vector<double> u = {0.1, 0.35, 0.5, 0.9};
  const int n = static_cast<int>(u.size()), O = rope.outputs(), K = O * 5;
  Streams f = collider_streams(u);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> U(-1, 1), small(-0.05, 0.05);
  for (int st = 0; st < 5; ++st)
    for (int o = 0; o < O; ++o)
      for (int j = 0; j < n; ++j) f.block(st)(o, j) = st == 0 && o < 3 ? small(rng) : U(rng);
  std::vector<double> theta = rope.initial_params();
  for (double& t : theta) t += 0.2;
  const std::vector<double> w = {1, 0.7, 5};
  const auto loss = [&](const Streams& s, const std::vector<double>& th) {
    const Evaluation e = rope.evaluate(s, th.data(), w, nullptr, nullptr);
    return w[0] * e.terms[0] + w[1] * e.terms[1] + w[2] * e.terms[2];
  };
  ASSERT_GT(rope.evaluate(f, theta.data(), w, nullptr, nullptr).terms[2], 0);
  LeastSquares ls;
  ASSERT_TRUE(rope.least_squares(f, theta.data(), w, &ls));
  EXPECT_NEAR(ls.r.colwise().squaredNorm().mean(), loss(f, theta), 1e-12 * std::max(1.0, loss(f, theta)));
  Streams df;
  df.zero_like(f);
  std::vector<double> dth(theta.size(), 0);
  rope.evaluate(f, theta.data(), w, &df, dth.data());
  const double h = 1e-6;
  const int R = ls.rows;
  LeastSquares lp, lm;
  for (int st = 0; st < 5; ++st)
    for (int o = 0; o < O; ++o)
      for (int j = 0; j < n; ++j) {
        Streams a = f, b = f;
        a.block(st)(o, j) += h;
        b.block(st)(o, j) -= h;
        rope.least_squares(a, theta.data(), w, &lp);
        rope.least_squares(b, theta.data(), w, &lm);
        const Eigen::VectorXd fd = (lp.r.col(j) - lm.r.col(j)) / (2 * h);
        const Eigen::VectorXd an = ls.dstreams.col(static_cast<Eigen::Index>(j) * K + o + O * st);
        EXPECT_LT((fd - an).norm(), 1e-6 * std::max(1.0, fd.norm())) << "stream " << st << " row " << o << " point " << j;
        const double lfd = (loss(a, theta) - loss(b, theta)) / (2 * h);
        EXPECT_NEAR(df.block(st)(o, j), lfd, 1e-6 * std::max(1.0, std::abs(lfd))) << "adjoint, stream " << st << " row " << o << " point " << j;
      }
  for (std::size_t i = 0; i < theta.size(); ++i) {
    auto a = theta, b = theta;
    a[i] += h;
    b[i] -= h;
    rope.least_squares(f, a.data(), w, &lp);
    rope.least_squares(f, b.data(), w, &lm);
    for (int j = 0; j < n; ++j) {
      const Eigen::VectorXd fd = (lp.r.col(j) - lm.r.col(j)) / (2 * h);
      const Eigen::VectorXd an = ls.dtheta.middleRows(static_cast<Eigen::Index>(R) * j, R).col(static_cast<Eigen::Index>(i));
      EXPECT_LT((fd - an).norm(), 1e-6 * std::max(1.0, fd.norm())) << "theta " << i << " point " << j;
    }
  }
}

}  // namespace
}  // namespace pinnbake::physics
