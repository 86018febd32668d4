#include "fit/interpolant.h"

#include <gtest/gtest.h>

#include <cmath>

namespace pinnbake::fit {
namespace {

// A cubic per axis with its exact derivatives: what a Hermite interpolant with exact tangents reproduces.
Eigen::Vector3d cubic(double t, int d) {
  const Eigen::Vector3d c0(0.3, -1, 2), c1(1, 0.5, -2), c2(-0.7, 2, 1), c3(0.9, -1.5, 0.4);
  if (d == 0) return c0 + c1 * t + c2 * t * t + c3 * t * t * t;
  if (d == 1) return c1 + 2 * c2 * t + 3 * c3 * t * t;
  return 2 * c2 + 6 * c3 * t;
}

std::vector<UnitKey> keys_at(const std::vector<double>& taus, bool velocities, Eigen::Vector3d (*f)(double, int)) {
  std::vector<UnitKey> keys;
  for (double t : taus) {
    UnitKey k;
    k.tau = t;
    k.y = f(t, 0);
    k.has_velocity = velocities;
    k.v = f(t, 1);
    keys.push_back(k);
  }
  return keys;
}

Eigen::Vector3d line(double t, int d) {
  const Eigen::Vector3d a(1, -2, 0.5), b(-3, 0.25, 4);
  return d == 0 ? a + b * t : d == 1 ? b : Eigen::Vector3d::Zero();
}

void expect_reproduces(const KeyInterpolant& g, Eigen::Vector3d (*f)(double, int), double tol) {
  const Eigen::VectorXd tau = Eigen::VectorXd::LinSpaced(41, -0.1, 1.1);
  const Eigen::MatrixXd v = g.values(g.weights(tau));
  const int n = static_cast<int>(tau.size());
  for (int p = 0; p < n; ++p)
    for (int d = 0; d < 3; ++d) EXPECT_LE((v.col(d * n + p) - f(tau[p], d)).norm(), tol) << "tau " << tau[p] << " d" << d;
}

TEST(KeyInterpolant, HermiteWithExactTangentsReproducesACubicInsideTheKeys) {
  const KeyInterpolant g(keys_at({0, 0.15, 0.5, 0.55, 1}, true, cubic));
  const Eigen::VectorXd tau = Eigen::VectorXd::LinSpaced(21, 0, 1);
  const Eigen::MatrixXd v = g.values(g.weights(tau));
  for (int p = 0; p < 21; ++p)
    for (int d = 0; d < 3; ++d) EXPECT_LE((v.col(d * 21 + p) - cubic(tau[p], d)).norm(), 1e-11) << tau[p];
}

TEST(KeyInterpolant, NaturalSplineReproducesAStraightLineEverywhere) {
  expect_reproduces(KeyInterpolant(keys_at({0, 0.3, 0.35, 0.8, 1}, false, line)), line, 1e-12);
  expect_reproduces(KeyInterpolant(keys_at({0.2, 0.7}, false, line)), line, 1e-12);
}

TEST(KeyInterpolant, OneKeyIsItsValueAndVelocity) {
  UnitKey k;
  k.tau = 0.25;
  k.y = Eigen::Vector3d(1, 2, 3);
  k.has_velocity = true;
  k.v = Eigen::Vector3d(-1, 0.5, 2);
  const KeyInterpolant g({k});
  const Eigen::MatrixXd v = g.values(g.weights(Eigen::VectorXd::Constant(1, 0.75)));
  EXPECT_LE((v.col(0) - (k.y + 0.5 * k.v)).norm(), 1e-15);
  EXPECT_LE((v.col(1) - k.v).norm(), 1e-15);
  EXPECT_LE(v.col(2).norm(), 1e-15);
}

// The natural spline is C2: its curvature is continuous across position-only keys (a Hermite with
// arbitrary tangents would jump there).
TEST(KeyInterpolant, PositionKeysGiveContinuousCurvature) {
  std::vector<UnitKey> keys;
  const double taus[] = {0, 0.2, 0.45, 0.5, 0.9, 1};
  for (int i = 0; i < 6; ++i) {
    UnitKey k;
    k.tau = taus[i];
    k.y = Eigen::Vector3d(std::sin(7.0 * i), std::cos(3.0 * i), i % 2);
    keys.push_back(k);
  }
  const KeyInterpolant g(keys);
  for (int i = 1; i < 5; ++i) {
    Eigen::VectorXd tau(2);
    tau << taus[i] - 1e-9, taus[i] + 1e-9;
    const Eigen::MatrixXd v = g.values(g.weights(tau));
    // g''' (up to ~1e4 at these spacings) times the 2e-9 apart; a curvature jump here is O(10..1000).
    EXPECT_LE((v.col(4) - v.col(5)).norm(), 1e-3) << "key " << i;
  }
}

// A velocity-only key is a node of value 0 with its velocity as tangent: with the cubic
// p(t) = (t - 0.3)(t - 0.6)(a t + b), which vanishes at the velocity-only keys' times, and exact tangents
// everywhere, the Hermite interpolant is p itself inside the keys, whatever y the velocity-only keys carry.
TEST(KeyInterpolant, VelocityOnlyKeysAreZeroValueNodes) {
  auto p = [](double t, int d) -> Eigen::Vector3d {
    const Eigen::Vector3d a(1, -2, 0.5), b(0.3, 1, -1);
    const Eigen::Vector3d q = a * t + b;  // p = r q with r = (t - 0.3)(t - 0.6)
    const double r = (t - 0.3) * (t - 0.6), r1 = 2 * t - 0.9, r2 = 2;
    if (d == 0) return r * q;
    if (d == 1) return r1 * q + r * a;
    return r2 * q + 2 * r1 * a;
  };
  std::vector<UnitKey> keys;
  for (double t : {0.0, 0.3, 0.6, 1.0}) {
    UnitKey k;
    k.tau = t;
    k.has_position = t == 0.0 || t == 1.0;
    k.y = k.has_position ? p(t, 0) : Eigen::Vector3d(7, 8, 9);  // ignored without a position
    k.has_velocity = true;
    k.v = p(t, 1);
    keys.push_back(k);
  }
  const KeyInterpolant g(keys);
  const Eigen::VectorXd tau = Eigen::VectorXd::LinSpaced(21, 0, 1);
  const KeyInterpolant::Weights w = g.weights(tau);
  for (int j = 0; j < 3; ++j) EXPECT_EQ(w.A[j].col(1).cwiseAbs().maxCoeff() + w.A[j].col(2).cwiseAbs().maxCoeff(), 0.0);
  const Eigen::MatrixXd v = g.values(w);
  for (int i = 0; i < 21; ++i)
    for (int d = 0; d < 3; ++d) EXPECT_LE((v.col(d * 21 + i) - p(tau[i], d)).norm(), 1e-12) << tau[i] << " d" << d;
  // Next to position-only keys (natural-spline tangents, which read every key value): still value 0 and
  // slope v_k at the velocity-only key, and its y never enters.
  keys[3].has_velocity = false;
  keys.insert(keys.begin() + 3, keys[3]);
  keys[3].tau = 0.8;
  const KeyInterpolant h(keys);
  Eigen::VectorXd at(2);
  at << 0.3, 0.6;
  const KeyInterpolant::Weights wh = h.weights(at);
  const Eigen::MatrixXd vh = h.values(wh);
  for (int j = 0; j < 3; ++j) EXPECT_EQ(wh.A[j].col(1).cwiseAbs().maxCoeff() + wh.A[j].col(2).cwiseAbs().maxCoeff(), 0.0);
  for (int i = 0; i < 2; ++i) {
    EXPECT_LE(vh.col(i).norm(), 1e-15) << at[i];
    EXPECT_LE((vh.col(2 + i) - p(at[i], 1)).norm(), 1e-12) << at[i];
  }
}

}  // namespace
}  // namespace pinnbake::fit
