#include "fit/estimate.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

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

// Path: closed form (the classical estimate: the scan, then its refinement to round-off, to ~5x its rounding).
// Fails with kRefineRounds = 0 (fit/estimate.cpp: the log scan's grid alone, a step of ~1 % in omega).
TEST(Estimate, RecoversTheFrequencyOfKeysOnASpringPath) {
  for (double omega : {1.5, 6.0, 9.4, 15.0}) {
    const SpringEstimate e = estimate_spring(spring_keys(omega, 0, 7, false), {});
    ASSERT_TRUE(e.identifiable);
    EXPECT_NEAR(std::sqrt(e.omega2), omega, 1.5e-15 * omega) << omega;
    EXPECT_LT(e.rms, 3e-15);
  }
}

// Keys on no single spring (two superposed, at irregular times): the estimate only starts training, and its
// refinement stops at kStartTolerance. Its residual is still the local minimum's: a grid +-1e-5 around
// it (omega relative, zeta absolute) finds none lower beyond round-off. Path: the estimate (a trained
// fit's start). Fails with kStartTolerance 1e-6 (fit/estimate.cpp).
TEST(Estimate, KeysOnNoSpringAreRefinedToTheResidualsMinimum) {
  std::vector<UnitKey> keys = spring_keys(5.0, 0.05, 7, false);
  const std::vector<UnitKey> second = spring_keys(13.0, 0.0, 7, false);
  const double taus[] = {0, 0.13, 0.31, 0.42, 0.66, 0.81, 1};
  for (std::size_t k = 0; k < keys.size(); ++k) {
    keys[k].tau = taus[k];
    keys[k].y = keys[k].y + 0.4 * second[k].y;
  }
  EstimateOptions o;
  o.scan_damping = true;
  const SpringEstimate e = estimate_spring(keys, o);
  const double omega = std::sqrt(e.omega2), zeta = e.gamma / (2 * omega);
  const double at = spring_fit_residual(keys, o, omega, zeta);
  ASSERT_GT(std::sqrt(at / 7), 1e-2);  // off any spring: the start's refinement, not the precise one
  double lowest = at;
  for (int i = -50; i <= 50; ++i)
    for (int j = -50; j <= 50; ++j)
      lowest = std::min(lowest, spring_fit_residual(keys, o, omega * (1 + 2e-7 * i), std::max(0.0, zeta + 2e-7 * j)));
  std::printf("  residual %.17g, the grid's lowest %.3g below\n", at, (at - lowest) / at);
  EXPECT_LE(at - lowest, 1e-12 * at);
}

// Path: closed form, to ~5x its rounding. Fails with kRefineRounds = 0 (fit/estimate.cpp: the log scan's
// grid alone, a step of ~1 % in omega).
TEST(Estimate, RecoversFrequencyAndDamping) {
  EstimateOptions o;
  o.scan_damping = true;
  const SpringEstimate e = estimate_spring(spring_keys(8.0, 0.1, 9, false), o);
  EXPECT_NEAR(std::sqrt(e.omega2), 8.0, 8e-15);
  EXPECT_NEAR(e.gamma, 2 * 0.1 * 8.0, 2e-13);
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
// three keys pin omega and two do not. Path: closed form, to ~5x its rounding; fails with
// kRefineRounds = 0 (fit/estimate.cpp: the log scan's grid alone, a step of ~1 % in omega).
TEST(Estimate, VelocityOnlyKeysOnASpringPath) {
  for (double omega : {1.5, 6.0, 9.4}) {
    auto keys = spring_keys(omega, 0, 7, true);
    for (UnitKey& k : keys) k.has_position = false;
    const SpringEstimate e = estimate_spring(keys, {});
    ASSERT_TRUE(e.identifiable);
    EXPECT_NEAR(std::sqrt(e.omega2), omega, 1.5e-15 * omega) << omega;
    EXPECT_LT(e.rms, 3e-14);
    EXPECT_LT(spring_fit_residual(keys, {}, omega, 0), 1.5e-29);
    EXPECT_GT(spring_fit_residual(keys, {}, 0.5 * omega, 0), 1e-3);
  }
  auto two = spring_keys(3, 0, 2, true);
  for (UnitKey& k : two) k.has_position = false;
  EXPECT_FALSE(estimate_spring(two, {}).identifiable);
}

// Values per axis against the free oscillation's unknowns: start position and velocity, a learned
// anchor's offset, a learned frequency.
TEST(Estimate, OverdeterminedCountsTheUnknownsThatAreLearned) {
  const auto three = spring_keys(3, 0, 3, false), pair = spring_keys(3, 0, 2, true);
  EXPECT_TRUE(overdetermined(three, false));
  EXPECT_FALSE(overdetermined(three, true));
  EXPECT_FALSE(overdetermined(three, false, true));
  EXPECT_TRUE(overdetermined(pair, false, true));   // 4 values
  EXPECT_FALSE(overdetermined(pair, true, true));
  EXPECT_FALSE(overdetermined({pair[0]}, false));  // one key with position and velocity
}

// Path: closed form (the free oscillation's residual), ~5x its rounding at the true frequency.
TEST(Estimate, ResidualIsZeroOnlyAtTheTrueFrequency) {
  const auto keys = spring_keys(5.0, 0, 6, false);
  EXPECT_LT(spring_fit_residual(keys, {}, 5.0, 0), 1e-31);
  EXPECT_GT(spring_fit_residual(keys, {}, 2.5, 0), 1e-3);
}

// The least-squares free oscillation through keys on one: the generating coefficients, a zero residual,
// and derivatives that match central differences of its own value. Path: closed form; the coefficients and
// the residual to ~5x their rounding, the derivatives to ~5x the central differences' error at h = 1e-5.
// Fails when the basis drops the decay e^{-zeta omega tau} (the coefficients and the residual are then
// far off).
TEST(FreeOscillation, RecoversTheOscillationThroughItsKeysWithExactDerivatives) {
  const double omega = 6.0, zeta = 0.1;
  const FreeOscillation fo = free_oscillation(spring_keys(omega, zeta, 5, false), {}, omega, zeta);
  EXPECT_LT(fo.residual, 2e-31);
  EXPECT_NEAR((fo.A - Eigen::Vector3d(0.6, -0.3, 0.2)).norm(), 0, 2e-16);
  EXPECT_NEAR((fo.B - Eigen::Vector3d(0.1, 0.5, -0.4)).norm(), 0, 1e-15);
  EXPECT_EQ(fo.c, Eigen::Vector3d::Zero());
  const double h = 1e-5;
  for (double tau : {0.0, 0.37, 1.0}) {
    const Eigen::Matrix3d y = fo.at(tau), lo = fo.at(tau - h), hi = fo.at(tau + h);
    EXPECT_NEAR((y.col(1) - (hi.col(0) - lo.col(0)) / (2 * h)).norm(), 0, 1e-8) << tau;
    EXPECT_NEAR((y.col(2) - (hi.col(1) - lo.col(1)) / (2 * h)).norm(), 0, 5e-8) << tau;
    // The spring's equation about the anchor: y'' + 2 zeta omega y' + omega^2 y = 0.
    EXPECT_NEAR((y.col(2) + 2 * zeta * omega * y.col(1) + omega * omega * y.col(0)).norm(), 0, 1.5e-14) << tau;
  }
}

// Gravity and a fixed anchor shift the level to anchor + g / omega^2; a learned anchor is one more unknown.
// Path: closed form; the levels measure exact (0), the bounds are rounding of values ~2, the residuals ~5x
// theirs. Fails when the sag is taken as g omega^2 instead of g / omega^2 (256 instead of 1 here).
TEST(FreeOscillation, LevelIsTheAnchorPlusTheSagOrAFreeOffset) {
  const double omega = 4.0;
  auto keys = spring_keys(omega, 0, 6, false);
  const Eigen::Vector3d level(0.5, -1.0, 2.0);
  for (UnitKey& k : keys) k.y += level;
  EstimateOptions fixed;
  fixed.anchor = Eigen::Vector3d(0.5, 0, 2.0);
  fixed.gravity = Eigen::Vector3d(0, -omega * omega, 0);
  const FreeOscillation a = free_oscillation(keys, fixed, omega, 0);
  EXPECT_LT(a.residual, 1e-30);
  EXPECT_NEAR((a.c - level).norm(), 0, 1e-15);
  EstimateOptions free;
  free.anchor_free = true;
  const FreeOscillation b = free_oscillation(keys, free, omega, 0);
  EXPECT_LT(b.residual, 3e-30);
  EXPECT_NEAR((b.c - level).norm(), 0, 1e-15);
}

// n keys of spring_keys moved off its path, a velocity on every velocity_every-th, key no_position without
// its position: the scan's exact and fast residuals see every key kind.
std::vector<UnitKey> mixed_keys_off_the_path(int n, int velocity_every, int no_position) {
  std::vector<UnitKey> keys = spring_keys(5.0, 0.05, n, true);
  for (std::size_t k = 0; k < keys.size(); ++k) {
    keys[k].y += Eigen::Vector3d(0.05 * std::sin(7.0 * k), 0.03 * k, -0.02);
    keys[k].has_velocity = k % static_cast<std::size_t>(velocity_every) == 0;
    keys[k].has_position = k != static_cast<std::size_t>(no_position);
  }
  return keys;
}

// The scan's normal-equation residual against the orthogonalised solve, on keys off any spring path (so the
// residuals are far from zero) with positions, velocities, a fixed or free anchor, gravity and damping.
TEST(Estimate, ScanResidualMatchesTheOrthogonalisedSolve) {
  const std::vector<UnitKey> keys = mixed_keys_off_the_path(6, 2, 3);
  for (bool anchor_free : {false, true})
    for (double omega : {0.3, 2.0, 5.5, 20.0})
      for (double zeta : {0.0, 0.1, 0.7}) {
        EstimateOptions o;
        o.anchor_free = anchor_free;
        o.anchor = Eigen::Vector3d(0.1, -0.2, 0.05);
        o.gravity = Eigen::Vector3d(0, -0.5, 0);
        const double exact = spring_fit_residual(keys, o, omega, zeta);
        const double scan = spring_scan_residual(keys, o, omega, zeta);
        ASSERT_GT(exact, 1e-6);
        EXPECT_NEAR(scan, exact, 1e-10 * exact) << "anchor free " << anchor_free << " omega " << omega << " zeta " << zeta;
      }
}

// sin_cos against libm over the scan's range of angles, both signs, octant boundaries included: within
// 2 ulp of 1 (the values are at most 1 in magnitude).
TEST(Estimate, SinCosMatchesLibm) {
  std::vector<double> x;
  for (int i = -20000; i <= 20000; ++i) x.push_back(i * 0.0123456789);
  for (int k = -400; k <= 400; ++k) x.push_back(k * M_PI / 4), x.push_back(std::nextafter(k * M_PI / 4, 1e9));
  for (double v : {1e-300, 0.0, 1e4 + 0.5, 9.9e4}) x.push_back(v), x.push_back(-v);
  std::vector<double> s(x.size()), c(x.size());
  sin_cos(x.data(), s.data(), c.data(), static_cast<int>(x.size()));
  for (std::size_t i = 0; i < x.size(); ++i) {
    ASSERT_NEAR(s[i], std::sin(x[i]), 4.5e-16) << x[i];
    ASSERT_NEAR(c[i], std::cos(x[i]), 4.5e-16) << x[i];
  }
}

// The vectorised scan value lies within its bound of the exact scan's residual, and the bound is tight
// enough (a millionth of the residual) to leave the scan little to recompute; near a dependent column it declines (NaN) so the exact
// scan decides.
TEST(Estimate, ScanValueIsWithinItsBoundOfTheScanResidual) {
  const std::vector<UnitKey> keys = mixed_keys_off_the_path(9, 3, 4);
  for (bool anchor_free : {false, true})
    for (double omega : {0.1, 0.3, 2.0, 5.5, 20.0, 300.0})
      for (double zeta : {0.0, 0.1, 0.7, 0.99}) {
        EstimateOptions o;
        o.anchor_free = anchor_free;
        o.anchor = Eigen::Vector3d(0.1, -0.2, 0.05);
        o.gravity = Eigen::Vector3d(0, -0.5, 0);
        const double exact = spring_scan_residual(keys, o, omega, zeta);
        const ScanValue v = spring_scan_value(keys, o, omega, zeta);
        if (std::isnan(v.residual)) continue;
        ASSERT_FALSE(std::isnan(exact));
        const std::string what = "anchor free " + std::to_string(anchor_free) + " omega " + std::to_string(omega) + " zeta " + std::to_string(zeta);
        EXPECT_LE(std::abs(v.residual - exact), v.bound) << what;
        EXPECT_LE(v.bound, 1e-6 * std::max(exact, 1e-3)) << what;  // neighbouring scan samples differ by far more
      }
  std::vector<UnitKey> one(1);
  one[0].y = Eigen::Vector3d(1, 2, 3);
  EXPECT_TRUE(std::isnan(spring_scan_value(one, {}, 2.0, 0.0).residual));
}

// A column the others span (one key at tau = 0: its sine column is zero) is solve_trial's to handle.
TEST(Estimate, ScanResidualLeavesDependentColumnsToTheSolve) {
  std::vector<UnitKey> keys(1);
  keys[0].y = Eigen::Vector3d(1, 2, 3);
  EXPECT_TRUE(std::isnan(spring_scan_residual(keys, {}, 2.0, 0.0)));
}

}  // namespace
}  // namespace pinnbake::fit

namespace pinnbake::fit {
namespace {

// Three keys at uneven times (the short first interval lets the scan try frequencies up to its Nyquist
// rate) that lie exactly on a fast spring of small amplitude, 8 rad per clip against the 3.5 the longest
// interval can show: slower springs miss them by less than kFastMiss, so the fast one is no reason to
// turn between the keys and the estimate stays at or below shown_omega. Fails without the preference
// (prefer_shown off takes the exact fast fit, which the test asserts is there).
TEST(Estimate, RegressionAFasterFrequencyTheKeysDoNotSampleIsNotTaken) {
  std::vector<UnitKey> keys;
  for (double tau : {0.0, 0.1, 1.0}) {
    UnitKey u;
    u.tau = tau;
    u.y = 1e-4 * Eigen::Vector3d(std::cos(8 * tau), 0.3 * std::sin(8 * tau), 0);
    keys.push_back(u);
  }
  EXPECT_NEAR(shown_omega(keys), M_PI / 0.9, 1e-12);
  EstimateOptions off;
  off.prefer_shown = false;
  EXPECT_NEAR(std::sqrt(estimate_spring(keys, off).omega2), 8, 1e-3);
  const SpringEstimate e = estimate_spring(keys, {});
  EXPECT_TRUE(e.fast_rejected);
  EXPECT_LE(std::sqrt(e.omega2), shown_omega(keys) * (1 + 1e-12));
  EXPECT_LT(e.rms, kFastMiss);
}

// Keys that do sample a fast oscillation (7 in its first 0.3 of the clip, then one at the end): the
// slow frequencies miss them by far more than kFastEvidence times, so the fast one is taken. Path: closed
// form, omega to ~5x its rounding; fails with kRefineRounds = 0 (fit/estimate.cpp: the log scan's grid alone, a step of ~1 % in omega).
TEST(Estimate, KeysThatSampleAFastOscillationIdentifyIt) {
  std::vector<UnitKey> keys;
  for (double tau : {0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 1.0}) {
    UnitKey u;
    u.tau = tau;
    u.y = Eigen::Vector3d(std::cos(20 * tau), 0.5 * std::sin(20 * tau), 0);
    keys.push_back(u);
  }
  ASSERT_LT(shown_omega(keys), 20);
  const SpringEstimate e = estimate_spring(keys, {});
  EXPECT_FALSE(e.fast_rejected);
  EXPECT_NEAR(std::sqrt(e.omega2), 20, 3e-14);
}

}  // namespace
}  // namespace pinnbake::fit

namespace pinnbake::fit {
namespace {

// The least-bending curve against hand-solved Euler-Lagrange solutions: two keys give the straight line
// (straight past them to the clip's ends too); position keys at 0 and 1 with a velocity key at 1 the cubic
// 1.5 t - 0.5 t^3; three evenly spaced keys 0, 1, 0 the natural spline 1.5 s - 0.5 s^3 on each half, in
// s = 2 tau (and 2 - 2 tau); gravity adds g tau^2 / 2 to the curve through the shifted keys. Path: closed
// form (the least-motion prior's optimum), to ~5x its rounding of values ~1-3 (several measure exact).
// Fails when a free end is clamped (f' = 0) instead of natural (f'' = 0): the line bends before and past
// its keys.
TEST(LeastBending, MatchesTheHandSolvedSplines) {
  auto key = [](double tau, Eigen::Vector3d y) {
    UnitKey k;
    k.tau = tau;
    k.y = y;
    return k;
  };
  const LeastBending line = least_bending({key(0.2, Eigen::Vector3d(1, 2, 3)), key(0.6, Eigen::Vector3d(2, 0, 3))}, Eigen::Vector3d::Zero());
  ASSERT_TRUE(line.valid);
  for (double tau : {0.0, 0.2, 0.45, 0.6, 1.0}) {
    const Eigen::Vector3d want = Eigen::Vector3d(1, 2, 3) + (tau - 0.2) / 0.4 * Eigen::Vector3d(1, -2, 0);
    EXPECT_LT((line.at(tau).col(0) - want).norm(), 3e-16 * 4) << tau;
    EXPECT_LT(line.at(tau).col(2).norm(), 1e-15) << tau;
  }
  UnitKey rest = key(1, Eigen::Vector3d(0, 1, 0));
  rest.has_velocity = true;
  const LeastBending ease = least_bending({key(0, Eigen::Vector3d::Zero()), rest}, Eigen::Vector3d::Zero());
  for (double t : {0.0, 0.3, 0.7, 1.0}) EXPECT_NEAR(ease.at(t)(1, 0), 1.5 * t - 0.5 * t * t * t, 5e-16) << t;
  const LeastBending hop =
      least_bending({key(0, Eigen::Vector3d::Zero()), key(0.5, Eigen::Vector3d(0, 1, 0)), key(1, Eigen::Vector3d::Zero())}, Eigen::Vector3d::Zero());
  for (double t : {0.1, 0.25, 0.5, 0.8}) {
    const double s = t <= 0.5 ? 2 * t : 2 - 2 * t;
    EXPECT_NEAR(hop.at(t)(1, 0), 1.5 * s - 0.5 * s * s * s, 5e-16) << t;
  }
  const Eigen::Vector3d g(0, -9.81, 0);
  const LeastBending fall = least_bending({key(0, Eigen::Vector3d::Zero()), key(1, Eigen::Vector3d(1, 0, 0))}, g);
  for (double t : {0.25, 0.5}) EXPECT_LT((fall.at(t).col(0) - (Eigen::Vector3d(t, 0, 0) + 0.5 * g * t * (t - 1))).norm(), 1e-15) << t;
  EXPECT_FALSE(least_bending({[] { UnitKey k; k.has_position = false; k.has_velocity = true; return k; }()}, g).valid);
}

}  // namespace
}  // namespace pinnbake::fit
