#include "fit/estimate.h"

#include <gtest/gtest.h>

#include <cmath>

namespace pinnbake::fit {
namespace {

std::vector<UnitKey> spring_keys(double omega, double zeta, int K, bool velocities) {
  std::vector<UnitKey> keys;
  const double wd = omega * std::sqrt(1 - zeta * zeta), decay = zeta * omega;
  const Eigen::Vector3d A(0.6, -0.3, 0.2), B(0.1, 0.5, -0.4);
  for (int k = 0; k < K; ++k) {
    UnitKey u;
    u.tau = k / (K - 1.0);
    const double e = std::exp(-decay * u.tau), c = std::cos(wd * u.tau), s = std::sin(wd * u.tau);
    u.y = e * (A * c + B * s);
    u.has_velocity = velocities;
    u.v = e * (A * (-decay * c - wd * s) + B * (-decay * s + wd * c));
    keys.push_back(u);
  }
  return keys;
}

TEST(Estimate, RecoversTheFrequencyOfKeysOnASpringPath) {
  for (double omega : {1.5, 6.0, 9.4, 15.0}) {
    const SpringEstimate e = estimate_spring(spring_keys(omega, 0, 7, false), {});
    ASSERT_TRUE(e.identifiable);
    EXPECT_NEAR(std::sqrt(e.omega2), omega, 1e-6 * omega) << omega;
    EXPECT_LT(e.rms, 1e-8);
  }
}

TEST(Estimate, RecoversFrequencyAndDamping) {
  EstimateOptions o;
  o.scan_damping = true;
  const SpringEstimate e = estimate_spring(spring_keys(8.0, 0.1, 9, false), o);
  EXPECT_NEAR(std::sqrt(e.omega2), 8.0, 1e-4);
  EXPECT_NEAR(e.gamma, 2 * 0.1 * 8.0, 1e-3);
}

TEST(Estimate, OneKeyIsNotIdentifiable) {
  EstimateOptions o;
  o.fallback_omega2 = 42;
  // One key with position and velocity: 2 equations per axis, 2 unknowns - every frequency fits.
  const SpringEstimate e = estimate_spring({spring_keys(3, 0, 2, true)[0]}, o);
  EXPECT_FALSE(e.identifiable);
  EXPECT_EQ(e.omega2, 42);
}

// Velocity-only keys (explore's study 2 key type): one equation per key, the anchor fixes the level, so
// three keys pin omega and two do not.
TEST(Estimate, VelocityOnlyKeysOnASpringPath) {
  for (double omega : {1.5, 6.0, 9.4}) {
    auto keys = spring_keys(omega, 0, 7, true);
    for (UnitKey& k : keys) k.has_position = false;
    const SpringEstimate e = estimate_spring(keys, {});
    ASSERT_TRUE(e.identifiable);
    EXPECT_NEAR(std::sqrt(e.omega2), omega, 1e-6 * omega) << omega;
    EXPECT_LT(e.rms, 1e-8);
    EXPECT_LT(spring_fit_residual(keys, {}, omega, 0), 1e-20);
    EXPECT_GT(spring_fit_residual(keys, {}, 0.5 * omega, 0), 1e-3);
  }
  auto two = spring_keys(3, 0, 2, true);
  for (UnitKey& k : two) k.has_position = false;
  EXPECT_FALSE(estimate_spring(two, {}).identifiable);
}

TEST(Estimate, ResidualIsZeroOnlyAtTheTrueFrequency) {
  const auto keys = spring_keys(5.0, 0, 6, false);
  EXPECT_LT(spring_fit_residual(keys, {}, 5.0, 0), 1e-20);
  EXPECT_GT(spring_fit_residual(keys, {}, 2.5, 0), 1e-3);
}

}  // namespace
}  // namespace pinnbake::fit
