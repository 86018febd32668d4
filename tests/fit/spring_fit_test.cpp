#include "fit/spring_fit.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <optional>
#include <random>
#include <string>

#include "core/error.h"
#include "corpus.h"
#include "fit/oracle.h"
#include "fit/probe_check.h"
#include "fit/rotation_fit.h"

namespace pinnbake::fit {
namespace {

// x(t) = e^{-zeta w t} (x0 cos(wd t) + ((v0 + zeta w x0)/wd) sin(wd t)) about the origin.
struct Analytic {
  Eigen::Vector3d x0, v0;
  double w = 1, zeta = 0;
  Eigen::Vector3d x(double t) const {
    const double wd = w * std::sqrt(1 - zeta * zeta);
    return std::exp(-zeta * w * t) * (x0 * std::cos(wd * t) + (v0 + zeta * w * x0) / wd * std::sin(wd * t));
  }
  Eigen::Vector3d v(double t, double h = 1e-6) const { return (x(t + h) - x(t - h)) / (2 * h); }
  double amplitude(double T) const {
    double a = 0;
    for (int i = 0; i <= 3000; ++i) a = std::max(a, x(T * i / 3000).norm());
    return a;
  }
};

double max_error(const Curve& c, const Analytic& a, double T, int samples = 300) {
  std::vector<double> times;
  for (int i = 0; i < samples; ++i) times.push_back(T * i / (samples - 1.0));
  std::vector<Eigen::Vector3d> pos;
  c.evaluate(times, &pos);
  double e = 0;
  for (int i = 0; i < samples; ++i) e = std::max(e, (pos[static_cast<std::size_t>(i)] - a.x(times[static_cast<std::size_t>(i)])).norm());
  return e;
}

const Analytic kAppendixA{Eigen::Vector3d(3, 5, 0), Eigen::Vector3d(5, 3, 0), 1.0, 0.0};

Problem appendix_a_problem() {
  Problem p;
  p.start = 0;
  p.end = 3;
  p.keys.push_back(Key{0, kAppendixA.x0, kAppendixA.v0});
  return p;
}

FitSettings appendix_a_settings(KeyMode mode) {
  FitSettings s;
  s.keys = mode;
  s.mass = 100;
  s.stiffness = 100;
  s.learn_stiffness = false;
  s.collocation = 100;
  return s;
}

// Path: trained (soft keys never take the closed form).
TEST(FitSpring, AppendixASoftModeMatchesTheAnalyticSolution) {
  const Fit f = fit_spring(appendix_a_problem(), appendix_a_settings(KeyMode::soft));
  ASSERT_EQ(f.report.status, FitStatus::ok) << f.report.message;
  const double amp = kAppendixA.amplitude(3);
  EXPECT_LE(max_error(*f.curve, kAppendixA, 3), 1e-3 * amp);
  EXPECT_NEAR(f.report.value("omega"), 1.0, 1e-12);
  EXPECT_NEAR(f.report.value("stiffness"), 100, 1e-9);
}

// Path: closed form (the key is the start state of the given spring: its free oscillation is the answer,
// exact to rounding; key misses measure 0, the bounds are a few ulp of the ~6 m scale). Fails with
// FitSettings::baseline false (fit/settings.h): the network alone lands ~1e-3 m off.
TEST(FitSpring, AppendixAExactModeMatchesTheAnalyticSolutionAndHitsTheKey) {
  const Fit f = fit_spring(appendix_a_problem(), appendix_a_settings(KeyMode::exact));
  ASSERT_EQ(f.report.status, FitStatus::ok) << f.report.message;
  EXPECT_LE(max_error(*f.curve, kAppendixA, 3), 1e-14);
  EXPECT_LE(f.report.max_key_miss, 2e-16 * 5);
  EXPECT_LE(f.report.max_velocity_miss, 2e-16 * 5);
}

// Regression (fit_bench's appendix A, 2.8 mm off after damping became learned by default): one key with
// position and velocity fixes the start state and nothing else, so every damping meets it; learning one let
// the fit drift to c = 0.033 N s/m (zeta 1.7e-4, 3 mm over the clip). It is held at the given value and the
// report says why. Path: closed form (the free oscillation of the held spring), so the curve is appendix A's
// to rounding; fails with the damping learned (2.8e-3 m) and with FitSettings::baseline false (fit/settings.h) (~1e-3 m).
TEST(FitSpring, RegressionDampingIsNotLearnedFromOneKeyWithPositionAndVelocity) {
  FitSettings s = appendix_a_settings(KeyMode::exact);
  ASSERT_TRUE(s.learn_damping);  // the default
  const Fit f = fit_spring(appendix_a_problem(), s);
  ASSERT_EQ(f.report.status, FitStatus::ok) << f.report.message;
  EXPECT_EQ(f.report.value("damping"), 0.0);
  for (const Parameter& p : f.report.parameters)
    if (p.name == "damping") {
      EXPECT_FALSE(p.learned);
    }
  EXPECT_NE(f.report.message.find("damping not identifiable from 1 key(s)"), std::string::npos) << f.report.message;
  EXPECT_LE(max_error(*f.curve, kAppendixA, 3), 1e-14);  // m
}

// Regression, closed-form path: a stretch from the anchor arriving at rest one second later
// (testdata/holds.gltf's first stretch) holds 3 values per axis, exactly as many as a start state and a
// frequency: every such set of keys lies on some spring, so the keys are no evidence of one. With the
// frequency learned, every damping had an exact fit and the scan picked omega 4.6 rad/s, zeta 0.1 by
// rounding (a hard stop at the hold); then the frequency was taken from them (pi / 2 rad/s). Now both are
// held, and the curve is the least-bending one through the keys, the objective's optimum at the held
// prior: the minimiser of the integral of f''^2 with f(0) = 0, f(1) = 1, f'(1) = 0, whose Euler-Lagrange
// solution is the cubic f = 1.5 t - 0.5 t^3 (free end: f''(0) = 0), an ease into the hold, computed here by
// hand. Fails when three values count as determining the frequency (the quarter sine is 0.07 away), and
// with FitSettings::baseline false (fit/settings.h) (training stalls 0.19 away). Path: closed form, exact to rounding of values of 1.
TEST(FitSpring, RegressionThreeValuesHoldTheFrequencyAndEaseIntoTheHoldOnTheLeastBendingCurve) {
  Problem p;
  p.start = 0;
  p.end = 1;
  p.keys.push_back(Key{0, Eigen::Vector3d::Zero(), std::nullopt});
  p.keys.push_back(Key{1, Eigen::Vector3d(0, 1, 0), Eigen::Vector3d::Zero()});
  const Fit f = fit_spring(p, FitSettings{});
  ASSERT_EQ(f.report.status, FitStatus::ok) << f.report.message;
  EXPECT_EQ(f.report.solver, "closed-form");
  EXPECT_EQ(f.report.stop, "");  // nothing trained
  EXPECT_EQ(f.report.value("damping"), 0.0);
  EXPECT_EQ(f.report.parameter("omega")->source, "held");
  EXPECT_EQ(f.report.parameter("damping")->source, "held");
  std::vector<double> times;
  for (int i = 0; i <= 100; ++i) times.push_back(i / 100.0);
  std::vector<Eigen::Vector3d> pos;
  f.curve->evaluate(times, &pos);
  double e = 0;
  for (std::size_t i = 0; i < times.size(); ++i) {
    const double t = times[i];
    e = std::max(e, (pos[i] - Eigen::Vector3d(0, 1.5 * t - 0.5 * t * t * t, 0)).norm());
  }
  EXPECT_LE(e, 5e-16);
}

Problem keys_on(const Analytic& a, int K, double T) {
  Problem p;
  p.start = 0;
  p.end = T;
  for (int k = 0; k < K; ++k) {
    const double t = T * k / (K - 1.0);
    p.keys.push_back(Key{t, a.x(t), std::nullopt});
  }
  return p;
}

// 5 position keys over 1.5 periods, stiffness learned from a start that is wrong by 2x. Path: trained with
// the start given wrong (the given stiffness's free oscillation misses the keys), closed form without it
// (the estimate's oscillation meets them); the bounds are the trained path's, with the default optimiser
// (variable projection). Fails without the scan of the projected loss over omega before the first step
// (kScanSteps 0, fit/settings.h): Gauss-Newton from 2x walks into another minimum, omega 3.33 for 2.
TEST(FitSpring, LearnsTheFrequencyFromPositionKeys) {
  const Analytic a{Eigen::Vector3d(1, 0.5, -0.3), Eigen::Vector3d(0.2, 1.4, 0.6), 2.0, 0.0};
  const double T = 1.5 * 2 * M_PI / a.w;
  for (bool given_wrong : {true, false}) {
    FitSettings s;
    ASSERT_EQ(s.optimizer, Optimizer::varpro);
    if (given_wrong) s.stiffness = 2 * a.w * a.w;  // mass 1: k = 2 w^2
    const Fit f = fit_spring(keys_on(a, 5, T), s);
    ASSERT_EQ(f.report.status, FitStatus::ok) << f.report.message;
    EXPECT_NEAR(f.report.value("omega"), a.w, 0.01 * a.w) << "start given wrong by 2x: " << given_wrong;
    EXPECT_LE(max_error(*f.curve, a, T), 0.01 * a.amplitude(T)) << "start given wrong by 2x: " << given_wrong;
    EXPECT_LE(f.report.max_key_miss, 1e-9 * a.amplitude(T));
  }
}

// Path: closed form (keys on a damped spring: the estimate's frequency and damping, then its free
// oscillation, to rounding; nothing is trained, "learns" is the estimate's). Fails with FitSettings::baseline false (fit/settings.h)
// (omega 2e-4, damping 8e-4, the curve 8e-4 m off).
TEST(FitSpring, LearnsDampedMotion) {
  const Analytic a{Eigen::Vector3d(1, -0.5, 0.4), Eigen::Vector3d(0.5, 1.0, -0.2), 3.0, 0.1};
  const double T = 2 * 2 * M_PI / a.w;
  FitSettings s;
  s.learn_damping = true;
  const Fit f = fit_spring(keys_on(a, 7, T), s);
  ASSERT_EQ(f.report.status, FitStatus::ok) << f.report.message;
  EXPECT_NEAR(f.report.value("omega"), a.w, 5e-15);
  EXPECT_NEAR(f.report.value("damping"), 2 * a.zeta * a.w * s.mass, 1e-13);
  EXPECT_LE(max_error(*f.curve, a, T), 2e-14);
}

// Damping is learned by default; undamped motion must come out undamped (ratio c / (2 m omega)). Path:
// closed form (the estimate's damping ratio, 1.7e-4 here, within 5x of the bound); the curve to rounding. Fails with FitSettings::baseline false (fit/settings.h) (the curve 2.6e-4 m off).
TEST(FitSpring, DefaultLearnedDampingKeepsUndampedMotionUndamped) {
  const FitSettings s;
  ASSERT_TRUE(s.learn_damping);
  struct Case {
    Analytic a;
    int keys;
    double T;
  };
  for (const Case& c : {Case{{Eigen::Vector3d(1, 0.5, -0.3), Eigen::Vector3d(0.2, 1.4, 0.6), 2.0, 0.0}, 6, 1.5 * M_PI},
                        Case{kAppendixA, 11, 3.0}}) {
    const Analytic& a = c.a;
    const double T = c.T;
    const Fit f = fit_spring(keys_on(a, c.keys, T), s);
    ASSERT_EQ(f.report.status, FitStatus::ok) << f.report.message;
    EXPECT_LE(f.report.value("damping") / (2 * s.mass * f.report.value("omega")), 8e-4) << "w = " << a.w;
    EXPECT_LE(max_error(*f.curve, a, T), 1e-12) << "w = " << a.w;
  }
}

// Regression: with f = g + D N the exact curve needs a network with a kink at every key, and training
// stalled at 6e-4 .. 8e-3 rad over seeds on testdata/torsion.gltf's oscillator (keys every quarter period).
// The same motion in metres, seeds 1-4 at the default settings: g + D N 2.6e-3 .. 7.1e-3 m, the key
// correction form (fit/key_correction.h) 1.7e-4 .. 4.7e-4 m (amplitude 2.09 m).
// The network's own floor, so without the free-oscillation baseline (which alone is exact here). Path:
// trained.
TEST(FitSpring, KeysEveryQuarterPeriodHaveNoErrorFloorWhateverTheSeed) {
  const Analytic a{Eigen::Vector3d(2 * M_PI / 3, 0, 0), Eigen::Vector3d::Zero(), 2.0, 0.0};
  const double T = 1.5 * M_PI;
  double worst = 0;
  for (std::uint64_t seed : {1, 2, 3, 4}) {
    FitSettings s;
    s.seed = seed;
    s.baseline = false;
    const Fit f = fit_spring(keys_on(a, 7, T), s);
    ASSERT_EQ(f.report.status, FitStatus::ok) << f.report.message;
    const double e = max_error(*f.curve, a, T, 1000);
    std::printf("  seed %d: %.2e after %d iterations\n", static_cast<int>(seed), e, f.report.lbfgs_iterations);
    worst = std::max(worst, e);
  }
  std::printf("  observed worst error over seeds 1-4: %.2e m (%.2e of the amplitude)\n", worst, worst / a.amplitude(T));
  EXPECT_LE(worst, 5e-4 * a.amplitude(T));
}

// Keys on a damped free oscillation: the fit starts on the keys' least-squares free oscillation
// (fit/key_correction.h), which meets them to rounding, so it needs no training at all and is nearer the
// truth than the network alone gets after many iterations. Its waterfall is the one starting row. Path:
// closed form with the baseline (bounds ~5x its rounding), trained without. Fails with the baseline's miss
// test (kMaxBaselineMiss) at 0: the baseline is never taken.
TEST(FitSpring, KeysOnAFreeOscillationStartOnItAndNeedNoTraining) {
  const Analytic a{Eigen::Vector3d(1, -0.5, 0.4), Eigen::Vector3d(0.5, 1.0, -0.2), 3.0, 0.05};
  const double T = 1.5 * 2 * M_PI / a.w;
  int without = 0;
  double without_error = 0;
  for (bool baseline : {true, false}) {
    FitSettings s;
    s.baseline = baseline;
    s.optimizer = Optimizer::lbfgs;  // the comparison is of L-BFGS's training with and without the baseline
    const Fit f = fit_spring(keys_on(a, 6, T), s);
    ASSERT_EQ(f.report.status, FitStatus::ok) << f.report.message;
    const double e = max_error(*f.curve, a, T, 1000) / a.amplitude(T);
    std::printf("  baseline %d: %d iterations, error %.2e of the amplitude, omega %.6f\n", baseline, f.report.lbfgs_iterations, e,
                f.report.value("omega"));
    if (baseline) {
      EXPECT_EQ(f.report.lbfgs_iterations, 0);
      EXPECT_EQ(f.report.evaluations, 0);
      EXPECT_TRUE(f.report.converged);
      EXPECT_FALSE(f.report.capped);
      ASSERT_EQ(f.report.waterfall.rows(), kDiagnosticRows);
      EXPECT_EQ(f.report.waterfall.iterations.back(), 0);
      EXPECT_LE(e, 1.5e-13);
      EXPECT_NEAR(f.report.value("omega"), a.w, 7e-16 * a.w);
    } else {
      without = f.report.lbfgs_iterations;
      without_error = e;
    }
  }
  EXPECT_GT(without, 4 * kConvergenceWindow * kConvergenceWindows);
  EXPECT_GT(without_error, 1e-5);
}

// Regression: a mass of 1e-300 kg (inside the documented range) squared to 0 in the loss weights, and
// their normalisation divided 0 by 0: "training produced a non-finite loss" at the first evaluation. The
// mass only scales the reported stiffness in exact mode, so every mass must give the same good curve.
// Path: closed form (bounds ~5x its rounding over the three masses). Fails with FitSettings::baseline false (fit/settings.h) (4e-4 m).
TEST(FitSpring, ExtremeMassesInRangeGiveTheSameCurve) {
  const Analytic a{Eigen::Vector3d(1, 0.5, -0.3), Eigen::Vector3d(0.2, 1.4, 0.6), 2.0, 0.0};
  const double T = 1.5 * 2 * M_PI / a.w;
  for (double mass : {1e-300, 1.0, 1e12}) {
    FitSettings s;
    s.mass = mass;
    const Fit f = fit_spring(keys_on(a, 5, T), s);
    ASSERT_EQ(f.report.status, FitStatus::ok) << "mass " << mass << ": " << f.report.message;
    EXPECT_LE(max_error(*f.curve, a, T), 2e-12) << "mass " << mass;
    EXPECT_NEAR(f.report.value("omega"), a.w, 5e-13) << "mass " << mass;
  }
}

// The trainer's stop reasons reach the report: the bake calls a capped fit "capped", and the report's
// `stop` names why it ended (the cap; nothing, for the closed form).
TEST(FitSpring, ReportsAFitStoppedAtItsIterationCap) {
  const Analytic a{Eigen::Vector3d(1, 0.5, -0.3), Eigen::Vector3d(0.2, 1.4, 0.6), 2.0, 0.0};
  FitSettings s;
  s.optimizer = Optimizer::lbfgs;
  s.lbfgs_iterations = 3;
  s.convergence = 0;
  const Fit capped = fit_spring(keys_on(a, 5, 1.5 * M_PI), s);
  EXPECT_TRUE(capped.report.capped);
  EXPECT_FALSE(capped.report.converged);
  EXPECT_EQ(capped.report.lbfgs_iterations, 3);
  EXPECT_EQ(capped.report.stop, kStopIterations);
  s.lbfgs_iterations = 100000;
  s.convergence = 1e-2;
  const Fit converged = fit_spring(keys_on(a, 5, 1.5 * M_PI), s);
  EXPECT_FALSE(converged.report.capped);
  EXPECT_TRUE(converged.report.converged);
  // These keys lie on a spring: with a stop that allows it they are answered in closed form, untrained.
  EXPECT_EQ(converged.report.solver, "closed-form");
  EXPECT_EQ(converged.report.stop, "");
}

// The convergence stop: a well-posed track (7 keys over 1.5 periods) stops before the cap, and the curve is
// then within the stop's tolerance, convergence x S, of the analytic spring; a looser tolerance stops no
// later. Observed (seed 1): 6e-4 -> ~480 iterations, 6.7e-4 m of the 1.26e-3 m tolerance.
// The network alone (--baseline off): with the free oscillation under it these keys need no training.
// Path: trained.
TEST(FitSpring, StopFiresBeforeTheCapWithTheCurveWithinItsTolerance) {
  const Analytic a{Eigen::Vector3d(2 * M_PI / 3, 0, 0), Eigen::Vector3d::Zero(), 2.0, 0.0};
  const double T = 1.5 * M_PI;
  const Problem p = keys_on(a, 7, T);
  const double S = make_scaling(p, Eigen::Vector3d::Zero()).S;
  int last_iterations = 1 << 30;
  for (double convergence : {FitSettings{}.convergence, 2e-3, 6e-3}) {
    FitSettings s;
    s.convergence = convergence;
    s.baseline = false;
    const Fit f = fit_spring(p, s);
    ASSERT_EQ(f.report.status, FitStatus::ok) << f.report.message;
    const double e = max_error(*f.curve, a, T, 1000);
    std::printf("  convergence %.0e: %d iterations, error %.2e m, tolerance %.2e m\n", convergence,
                f.report.lbfgs_iterations, e, convergence * S);
    EXPECT_TRUE(f.report.converged) << convergence;
    EXPECT_LT(f.report.lbfgs_iterations, s.lbfgs_iterations) << convergence;
    EXPECT_LE(f.report.lbfgs_iterations, last_iterations) << convergence;
    EXPECT_LE(e, convergence * S) << convergence;
    last_iterations = f.report.lbfgs_iterations;
  }
}

// The stop's tolerance in scene units becomes the unit field's move per window: the larger of the floor
// and the fraction of the extent, over kRemainingPerMovement; 0 keeps the stop off whatever the floor.
TEST(FitSpring, TrainSettingsStateTheStopAsAMoveOfTheUnitField) {
  FitSettings s;
  s.convergence = 1e-3;
  s.stop_floor = 0.5;
  EXPECT_DOUBLE_EQ(train_settings(s, 100).convergence, 5e-3 / kRemainingPerMovement);   // floor 0.5 / 100
  EXPECT_DOUBLE_EQ(train_settings(s, 1000).convergence, 1e-3 / kRemainingPerMovement);  // 5e-4 < 1e-3
  s.convergence = 0;
  EXPECT_EQ(train_settings(s, 100).convergence, 0);
  s.convergence = 1e-3;
  s.stop_floor = -1;
  EXPECT_THROW(check_settings(s), Error);
}

// Velocity-only keys (explore's study 2 key type) on x(t) = x0 cos(wt) + v0/w sin(wt) about the anchor at
// the origin, omega known: the velocities pin A = x0 and B = v0/w (two keys, independent times), so the
// spring's anchor fixes the position level and the fit must follow the analytic path.
struct VelocityOnly {
  Analytic a{Eigen::Vector3d(1, 0.5, -0.3), Eigen::Vector3d(0.2, 1.4, 0.6), 2.0, 0.0};
  double T = 1.5 * 2 * M_PI / 2.0;
  Eigen::Vector3d v(double t) const { return -a.w * a.x0 * std::sin(a.w * t) + a.v0 * std::cos(a.w * t); }
  double speed() const {  // the keys' speed scale
    double s = 0;
    for (const Key& k : problem().keys) s = std::max(s, k.velocity->norm());
    return s;
  }
  Problem problem() const {
    Problem p;
    p.start = 0;
    p.end = T;
    for (int k = 0; k < 5; ++k) {
      const double t = T * k / 4;
      p.keys.push_back(Key{t, std::nullopt, v(t)});
    }
    return p;
  }
  FitSettings settings(KeyMode mode) const {
    FitSettings s;
    s.keys = mode;
    s.stiffness = a.w * a.w;  // mass 1
    s.learn_stiffness = false;
    s.learn_damping = false;
    return s;
  }
};

// Exact: every key velocity to rounding (against the analytic velocity, not the key data the fit saw), and
// the trajectory: the velocities pin the free oscillation about the anchor, so the path is the analytic
// one. Path: closed form (bounds ~5x its rounding). Fails with FitSettings::baseline false (fit/settings.h) (the network alone: 2.7e-3 m).
TEST(FitSpring, VelocityOnlyKeysExactModeHitEveryKeyVelocityAndFollowTheSpring) {
  const VelocityOnly c;
  const Problem p = c.problem();
  const Fit f = fit_spring(p, c.settings(KeyMode::exact));
  ASSERT_EQ(f.report.status, FitStatus::ok) << f.report.message;
  std::vector<double> times;
  for (const Key& k : p.keys) times.push_back(k.time);
  std::vector<Eigen::Vector3d> pos, vel;
  f.curve->evaluate(times, &pos, &vel);
  for (std::size_t k = 0; k < times.size(); ++k) EXPECT_LE((vel[k] - c.v(times[k])).norm(), 6e-17 * c.speed()) << "key " << k;
  EXPECT_LE(f.report.max_velocity_miss, 6e-17 * c.speed());
  EXPECT_EQ(f.report.max_key_miss, 0.0);  // no position key to miss
  const double e = max_error(*f.curve, c.a, c.T);
  std::printf("  exact, 5 velocity-only keys: max error %.2e m (%.2e of the amplitude), %d iterations\n", e, e / c.a.amplitude(c.T),
              f.report.lbfgs_iterations);
  EXPECT_LE(e, 5e-15);
}

// Path: trained (soft keys). Soft: the penalty meets keys on a physical path closely (the thesis's case), velocities included.
// Measured (seed 1): velocity misses 5.5e-5 of the speed scale, trajectory within 1.7 % of the amplitude
// (the penalty trades the keys against the residual, so the position level is looser than in exact mode).
TEST(FitSpring, VelocityOnlyKeysSoftModeMissLittle) {
  const VelocityOnly c;
  const Fit f = fit_spring(c.problem(), c.settings(KeyMode::soft));
  ASSERT_EQ(f.report.status, FitStatus::ok) << f.report.message;
  const double e = max_error(*f.curve, c.a, c.T);
  std::printf("  soft, 5 velocity-only keys: max velocity miss %.2e m/s (%.2e of the speed scale), max error %.2e m\n",
              f.report.max_velocity_miss, f.report.max_velocity_miss / c.speed(), e);
  EXPECT_LE(f.report.max_velocity_miss, 1e-3 * c.speed());
  EXPECT_LE(e, 0.05 * c.a.amplitude(c.T));
}

Problem impossible_keys(unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> U(-10, 10);
  Problem p;
  p.start = 0;
  p.end = 2;
  for (int k = 0; k < 7; ++k) p.keys.push_back(Key{2.0 * k / 6, Eigen::Vector3d(U(rng), U(rng), U(rng)), std::nullopt});
  return p;
}

// Path: trained (no free oscillation meets random keys).
TEST(FitSpring, ExactModeHitsPhysicallyImpossibleKeys) {
  const Problem p = impossible_keys(3);
  const Fit f = fit_spring(p, FitSettings{});
  ASSERT_EQ(f.report.status, FitStatus::ok) << f.report.message;
  std::vector<double> times;
  for (const Key& k : p.keys) times.push_back(k.time);
  std::vector<Eigen::Vector3d> pos;
  f.curve->evaluate(times, &pos);
  for (std::size_t k = 0; k < p.keys.size(); ++k)
    EXPECT_LE((pos[k] - *p.keys[k].position).norm(), 1e-9 * p.keys[k].position->norm()) << "key " << k;
  std::vector<double> dense;
  for (int i = 0; i <= 500; ++i) dense.push_back(2.0 * i / 500);
  f.curve->evaluate(dense, &pos);
  for (const auto& x : pos) ASSERT_TRUE(x.allFinite());
}

// Thesis section 3.4: with keys off any physical path the penalty form converges to a path that
// "averages out" the keys instead of meeting them. Observed here: misses of the order of the keys'
// spread (several scene units on keys spread over +-10), finite and converged. Path: trained.
TEST(FitSpring, SoftModeMissesImpossibleKeysAsTheThesisDescribes) {
  FitSettings s;
  s.keys = KeyMode::soft;
  const Fit f = fit_spring(impossible_keys(3), s);
  ASSERT_EQ(f.report.status, FitStatus::ok) << f.report.message;
  EXPECT_TRUE(std::isfinite(f.report.final_loss.get("total")));
  EXPECT_GT(f.report.max_key_miss, 0.1);
  EXPECT_LT(f.report.max_key_miss, 20);
}

TEST(FitSpring, SameSeedIsBitIdentical) {
  FitSettings s;
  const Fit a = fit_spring(impossible_keys(5), s), b = fit_spring(impossible_keys(5), s);
  std::vector<double> times{0.1, 0.77, 1.3, 1.99};
  std::vector<Eigen::Vector3d> pa, pb;
  a.curve->evaluate(times, &pa);
  b.curve->evaluate(times, &pb);
  for (std::size_t i = 0; i < times.size(); ++i) EXPECT_EQ(pa[i], pb[i]);
  EXPECT_EQ(a.report.value("omega"), b.report.value("omega"));
  EXPECT_EQ(a.report.lbfgs_iterations, b.report.lbfgs_iterations);
}

// The network alone, so that training runs (keys on a spring need none on the free oscillation). Path:
// trained.
TEST(FitSpring, WaterfallHasTheDiagnosticShape) {
  FitSettings s;
  s.baseline = false;
  const Fit f = fit_spring(keys_on(kAppendixA, 7, 3), s);
  const Waterfall& w = f.report.waterfall;
  ASSERT_EQ(w.rows(), kDiagnosticRows);
  ASSERT_EQ(w.columns(), kDiagnosticColumns);
  EXPECT_EQ(w.planes[0].size(), static_cast<std::size_t>(kDiagnosticRows * kDiagnosticColumns));
  EXPECT_EQ(w.iterations.front(), 0);
  EXPECT_EQ(w.iterations.back(), f.report.adam_iterations + f.report.lbfgs_iterations + f.report.varpro_iterations);
  for (int r = 1; r < w.rows(); ++r) EXPECT_GE(w.iterations[static_cast<std::size_t>(r)], w.iterations[static_cast<std::size_t>(r - 1)]);
  // Training lowers the physics loss.
  EXPECT_LT(w.history.back()[0], w.history.front()[0]);
  EXPECT_DOUBLE_EQ(w.history.back().back(), f.report.final_loss.get("total"));
  EXPECT_DOUBLE_EQ(w.times.front(), 0);
  EXPECT_DOUBLE_EQ(w.times.back(), 3);
}

// Path: closed form (keys on appendix A's spring; two keys: the least-bending curve), bounds ~5x its
// rounding on the ~6 m scale. Fails with FitSettings::baseline false (fit/settings.h) (the curve 9e-4 m off).
TEST(FitSpring, ThesisKeyCountsHitEveryKey) {
  for (int K : {2, 7, 31}) {
    const Fit f = fit_spring(keys_on(kAppendixA, K, 3), FitSettings{});
    ASSERT_EQ(f.report.status, FitStatus::ok) << K << ": " << f.report.message;
    EXPECT_LE(f.report.max_key_miss, 6e-16 * 6) << K;
    if (K >= 7) {
      EXPECT_LE(max_error(*f.curve, kAppendixA, 3), 1e-13) << K;
    }
  }
}

TEST(FitSpring, RejectsNonsense) {
  Problem p = appendix_a_problem();
  (*p.keys[0].position)[1] = NAN;
  EXPECT_THROW(fit_spring(p, FitSettings{}), Error);
  p = appendix_a_problem();
  p.keys[0].position.reset();
  p.keys[0].velocity.reset();
  EXPECT_THROW(fit_spring(p, FitSettings{}), Error);  // a key with neither
  FitSettings s;
  s.mass = -1;
  EXPECT_THROW(fit_spring(appendix_a_problem(), s), Error);
  Problem empty;
  empty.end = 1;
  EXPECT_THROW(fit_spring(empty, FitSettings{}), Error);
}

}  // namespace
}  // namespace pinnbake::fit

namespace pinnbake::fit {
namespace {

// The whole objective - network, derivative streams, key ansatz, spring residual, energy, soft keys -
// against central differences in every weight and every learnable physical parameter.
void expect_gradient_matches_finite_differences(const Problem& p, const FitSettings& s) {
  const ObjectiveProbe probe = spring_objective(p, s);
  ASSERT_GT(probe.x0.size(), probe.network_params);  // physical parameters are part of x
  EXPECT_LE(test::worst_gradient_error(probe), 1e-6);
}

TEST(FitObjective, GradientMatchesFiniteDifferencesExactMode) {
  FitSettings s;
  s.learn_damping = true;
  s.damping = 0.2;
  s.anchor_mode = AnchorMode::learned;
  s.w_energy = 1e-3;
  s.collocation = 20;
  Problem p = appendix_a_problem();
  // 6 values per axis: the start state, the frequency, the anchor, the damping and one more (all learned).
  for (double t : {0.8, 1.5, 2.2, 3.0}) p.keys.push_back(Key{t, kAppendixA.x(t), std::nullopt});
  expect_gradient_matches_finite_differences(p, s);
}

TEST(FitObjective, GradientMatchesFiniteDifferencesSoftModeWithRestLengthAndGravity) {
  FitSettings s;
  s.keys = KeyMode::soft;
  s.rest_length = 0.5;
  s.gravity = {0, -9.81, 0};
  s.stiffness = 80;
  s.collocation = 20;
  expect_gradient_matches_finite_differences(keys_on(kAppendixA, 5, 3), s);
}

// The new paths for velocity-only keys (the correction's zero position miss, the soft loss without a
// position term), mixed with keys that have a position, a velocity or both.
TEST(FitObjective, GradientMatchesFiniteDifferencesWithVelocityOnlyKeys) {
  Problem p = appendix_a_problem();
  p.keys.push_back(Key{1.0, std::nullopt, kAppendixA.v(1.0)});
  p.keys.push_back(Key{2.0, kAppendixA.x(2.0), std::nullopt});
  p.keys.push_back(Key{3.0, std::nullopt, kAppendixA.v(3.0)});
  for (KeyMode mode : {KeyMode::exact, KeyMode::soft}) {
    FitSettings s;
    s.keys = mode;
    s.w_energy = 1e-3;
    s.collocation = 20;
    expect_gradient_matches_finite_differences(p, s);
  }
}

// Keys denser than 128 intervals per clip are their own answer: the interpolant as is, every key to
// rounding (scene scale ~6 m). Path: interpolant (no training, no closed form), bounds ~5x its rounding.
// Fails if the dense-key curve were linear between keys (h^2 / 8 |x''| ~ 7e-5 m at keys 0.01 s apart).
TEST(FitSpring, ThreeHundredKeysUseTheInterpolantAndHitEveryKey) {
  const Fit f = fit_spring(keys_on(kAppendixA, 300, 3), FitSettings{});
  EXPECT_EQ(f.report.status, FitStatus::dense_keys);
  ASSERT_TRUE(f.curve);
  EXPECT_LE(f.report.max_key_miss, 4e-16 * 10);
  EXPECT_LE(max_error(*f.curve, kAppendixA, 3), 5e-15);
}

}  // namespace
}  // namespace pinnbake::fit

namespace pinnbake::fit {
namespace {

// The source and reason of a reported parameter.
const Parameter& param(const FitReport& r, const char* name) {
  const Parameter* p = r.parameter(name);
  EXPECT_NE(p, nullptr) << name;
  static const Parameter none;
  return p ? *p : none;
}

// Largest distance of the fitted curve from the straight line through two keys, over the clip.
double off_the_chord(const Curve& c, const Key& a, const Key& b) {
  double worst = 0;
  for (int i = 0; i <= 200; ++i) {
    const double t = a.time + (b.time - a.time) * i / 200.0;
    std::vector<Eigen::Vector3d> pos;
    c.evaluate({t}, &pos);
    const double u = (t - a.time) / (b.time - a.time);
    worst = std::max(worst, (pos[0] - ((1 - u) * *a.position + u * *b.position)).norm());
  }
  return worst;
}

// Closed-form path (two keys: the least-bending curve through them, no training). Two keys per axis hold
// no more values than the start state: every frequency meets them, and the estimate once took one whole
// oscillation between them (a lid spun by a full turn). The stiffness is held at the least-motion prior,
// whose optimum joins the keys by a straight line (no gravity), far from the parent origin too.
// Fails when the prior is a frequency the keys do not show (the free oscillation at one period per clip),
// and with FitSettings::baseline false (fit/settings.h) (the curve bows 1.5e-3 off the chord). Bounds ~5x the rounding of keys ~100 m away.
TEST(FitSpring, RegressionTwoKeysHoldTheStiffnessAndJoinTheKeysWithoutATurn) {
  for (double span : {0.1, 1.25, 10.0}) {
    Problem p;
    p.start = 0;
    p.end = span;
    p.keys = {Key{0, Eigen::Vector3d(100, 2, -1), std::nullopt}, Key{span, Eigen::Vector3d(101, -3, 0.5), std::nullopt}};
    const Fit f = fit_spring(p, FitSettings{});
    ASSERT_TRUE(f.curve);
    EXPECT_EQ(f.report.solver, "closed-form");
    EXPECT_EQ(param(f.report, "omega").source, "held");
    EXPECT_EQ(param(f.report, "stiffness").source, "held");
    EXPECT_EQ(param(f.report, "damping").source, "held");
    EXPECT_NE(param(f.report, "omega").why.find("not identifiable from 2 key(s)"), std::string::npos) << param(f.report, "omega").why;
    EXPECT_NE(f.report.message.find("stiffness not identifiable"), std::string::npos) << f.report.message;
    EXPECT_LT(f.report.max_key_miss, 1e-13);
    const double bow = off_the_chord(*f.curve, p.keys[0], p.keys[1]);
    EXPECT_LT(bow, 7e-14) << span;
  }
}

// Closed-form path. A spring keyed 5 times over 4 s at 2.9 rad/s (a half period of 1.08 s, just longer
// than the 1 s key interval): the keys sample the oscillation, so its frequency is estimated, not held,
// and the curve between the keys is the spring's, where linear interpolation misses it by 77 % of the
// amplitude. Fails when the estimate holds every frequency faster than a whole key interval can show, and
// with FitSettings::baseline false (fit/settings.h) (omega 1e-4 off, the curve 2e-3 of the amplitude). Bounds ~5x the closed form's rounding.
TEST(FitSpring, StiffSpringKeyedFiveTimesOverFourSecondsFollowsTheAnalyticTruth) {
  const Analytic truth{Eigen::Vector3d(1, 0.4, -0.3), Eigen::Vector3d(-0.5, 2.0, 1.0), 2.9, 0.0};
  const Problem p = keys_on(truth, 5, 4);
  // How far the keys' linear interpolation is from the truth, in amplitudes.
  double linear = 0;
  for (int i = 0; i <= 4000; ++i) {
    const double t = 4.0 * i / 4000, u = t - std::floor(std::min(t, 3.999));
    const int k = static_cast<int>(std::min(t, 3.999));
    linear = std::max(linear, ((1 - u) * truth.x(k) + u * truth.x(k + 1) - truth.x(t)).norm());
  }
  const double A = truth.amplitude(4);
  EXPECT_GT(linear / A, 0.7);
  const Fit f = fit_spring(p, FitSettings{});
  ASSERT_TRUE(f.curve);
  EXPECT_EQ(f.report.solver, "closed-form");
  EXPECT_EQ(param(f.report, "omega").source, "estimated");
  EXPECT_NEAR(f.report.value("omega"), 2.9, 3e-13);
  EXPECT_LT(max_error(*f.curve, truth, 4) / A, 7e-12);
  std::printf("  observed linear interpolation %.0f %% of the amplitude off, the fit %.1e\n", 100 * linear / A,
              max_error(*f.curve, truth, 4) / A);
}

// Each parameter needs a value of its own beyond the start state, and the keys one more to show that they
// lie on a spring at all: four keys per axis give the frequency (estimated), but leave nothing for a learned
// anchor, which is held at the given point; a fifth key lets it be learned. Path: closed form (omega to ~5x
// its rounding). Fails with FitSettings::baseline false (fit/settings.h) (omega 5e-5 off).
TEST(FitSpring, LearnedAnchorIsHeldWhenTheKeysLeaveNoValueForIt) {
  const Analytic truth{Eigen::Vector3d(1, 0.4, -0.3), Eigen::Vector3d(-0.5, 2.0, 1.0), 2.0, 0.0};
  Problem p = keys_on(truth, 4, 3);
  FitSettings s;
  s.anchor_mode = AnchorMode::learned;
  const Fit f = fit_spring(p, s);
  ASSERT_TRUE(f.curve);
  EXPECT_EQ(param(f.report, "anchor").source, "held");
  EXPECT_FALSE(param(f.report, "anchor").learned);
  EXPECT_EQ(param(f.report, "omega").source, "estimated");
  EXPECT_NEAR(f.report.value("omega"), 2.0, 7e-15);
  p.keys.insert(p.keys.begin() + 2, Key{1.5, truth.x(1.5), std::nullopt});  // a fifth value per axis: now the anchor is learned
  EXPECT_NE(param(fit_spring(p, s).report, "anchor").source, "held");
}

}  // namespace
}  // namespace pinnbake::fit

#include "fit/oracle.h"

namespace pinnbake::fit {
namespace {

// Regression: keys 0 at t = 0 and 1 at t = 1 with velocity 0 there, without the baseline, trained by L-BFGS
// to 0.19 of the extent away from the objective's optimum (about 1.5 t - 0.5 t^3, the held least-motion
// stiffness) in 1000 iterations. Levenberg-Marquardt on Gauss-Legendre points meets the oracle's curve
// and stops by its own convergence test. Path: trained.
TEST(FitSpring, RegressionLevenbergMarquardtReachesTheOptimumWhereLbfgsStalled) {
  Problem p;
  p.start = 0;
  p.end = 1;
  p.keys.push_back(Key{0, Eigen::Vector3d::Zero(), std::nullopt});
  p.keys.push_back(Key{1, Eigen::Vector3d(1, 0, 0), Eigen::Vector3d::Zero()});
  FitSettings s;
  s.baseline = false;
  s.optimizer = Optimizer::lm;
  const Fit f = fit_spring(p, s);
  ASSERT_EQ(f.report.status, FitStatus::ok) << f.report.message;
  EXPECT_EQ(f.report.optimizer, "levenberg-marquardt");
  EXPECT_FALSE(f.report.capped);
  EXPECT_GT(f.report.lm_iterations, 0);
  const Scaling& sc = f.curve->scaling();
  OracleSpring os;
  const double omega = f.report.value("omega");
  os.omega2 = omega * omega * sc.T * sc.T;
  const Optimum o = spring_curve(unit_keys(p, sc), os);
  ASSERT_TRUE(o.valid);
  std::vector<double> times;
  for (int i = 0; i <= 200; ++i) times.push_back(i / 200.0);
  std::vector<Eigen::Vector3d> pos;
  f.curve->evaluate(times, &pos);
  double d = 0;
  for (int i = 0; i <= 200; ++i) d = std::max(d, (sc.y(pos[static_cast<std::size_t>(i)]) - o.at(sc.tau(times[static_cast<std::size_t>(i)]))).norm());
  EXPECT_LT(d, 1e-4);
}


// A corpus track (tools/corpus.h) fitted with the defaults, and the oracle's setting of its fitted physics.
struct CorpusFit {
  Fit fit;
  std::vector<UnitKey> keys;
  OracleSpring spring;  // the fit's learned values, flagged learned where the fit learned them
};

// The corpus track `name` among the first `per_kind` translation tracks of each kind; none when absent.
std::optional<corpus::Track> corpus_track(int per_kind, const std::string& name) {
  for (corpus::Track& t : corpus::tracks(per_kind, 0))
    if (t.name == name) return std::move(t);
  return std::nullopt;
}

// tools/corpus.h's sparse track of this seed (sparse-two-springs-<seed>).
corpus::Track sparse_track(int seed) { return corpus::sparse_tracks(seed).back(); }

CorpusFit fit_corpus_track(const corpus::Track& tr) {
  FitSettings s;
  s.gravity = tr.gravity;
  if (tr.learn_anchor) s.anchor_mode = AnchorMode::learned;
  CorpusFit out;
  out.fit = fit_spring(tr.problem, tr.rotation ? theta_settings(s) : s);
  if (!out.fit.curve) return out;
  const Scaling& sc = out.fit.curve->scaling();
  const FitReport& r = out.fit.report;
  out.keys = unit_keys(tr.problem, sc);
  const double omega = r.value("omega");
  out.spring.omega2 = omega * omega * sc.T * sc.T;
  out.spring.gamma = r.value("damping") / r.value("mass") * sc.T;
  const Parameter* a = r.parameter("anchor");
  out.spring.anchor = sc.y(Eigen::Vector3d(a->value[0], a->value[1], a->value[2]));
  out.spring.gravity = Eigen::Vector3d(tr.gravity[0], tr.gravity[1], tr.gravity[2]) * (sc.T * sc.T / sc.S);
  out.spring.learn_omega = r.parameter("omega")->source == "learned";
  out.spring.learn_gamma = r.parameter("damping")->source == "learned";
  out.spring.learn_anchor = a->source == "learned";
  return out;
}

// The fit's largest distance from an oracle curve over the clip, in units of the keys' extent.
double oracle_distance(const CorpusFit& c, const Optimum& o) {
  const Scaling& sc = c.fit.curve->scaling();
  std::vector<double> times;
  for (int i = 0; i <= 400; ++i) times.push_back(sc.t0 + sc.T * i / 400.0);
  std::vector<Eigen::Vector3d> pos;
  c.fit.curve->evaluate(times, &pos);
  double d = 0;
  for (int i = 0; i <= 400; ++i) d = std::max(d, (sc.y(pos[static_cast<std::size_t>(i)]) - o.at(i / 400.0)).norm());
  return d;
}

// The oracle's grid for judging the corpus: finer than its default, so that the oracle's own discretisation
// error stays well below the tests' bounds on the stiff and hand-placed tracks (32768 cells agree with 8192).
constexpr int kCorpusOracleCells = 8192;

// The oracle's curve at the physics the fit learned (kCorpusOracleCells), the truth the corpus tests judge by.
Optimum oracle_at_learned_physics(const CorpusFit& c) {
  OracleSpring fixed = c.spring;
  fixed.learn_omega = fixed.learn_gamma = fixed.learn_anchor = false;
  OracleOptions oo;
  oo.cells = kCorpusOracleCells;
  return spring_curve(c.keys, fixed, oo);
}

// Path: trained (variable projection, the default). Four tracks of every translation kind of the corpus,
// keys on no single spring: each fit, with the defaults, lies on the optimum of its own objective at the
// physics it learned (the oracle's curve for those values, one solve each), trained, not capped, every
// one within the corpus's acceptance of 1e-4 of the extent. Fails with the ridge off
// (nn::VarproOptions::ridge = 0: the features' near-null directions get weights of 1e13 and the key
// correction's evaluation misses the keys by 1e-2) or with FitSettings::optimizer = Optimizer::lbfgs
// (median 4e-4, capped fits).
TEST(FitSpring, CorpusTracksTrainOntoTheOracleCurveOfTheirLearnedPhysics) {
  std::vector<double> distances;
  for (const corpus::Track& tr : corpus::tracks(4, 0)) {
    const CorpusFit c = fit_corpus_track(tr);
    ASSERT_TRUE(c.fit.curve) << tr.name << ": " << c.fit.report.message;
    EXPECT_EQ(c.fit.report.solver, "trained") << tr.name;
    EXPECT_EQ(c.fit.report.optimizer, "variable-projection") << tr.name;
    EXPECT_FALSE(c.fit.report.capped) << tr.name;
    EXPECT_TRUE(c.fit.report.converged) << tr.name;
    // It ended because the Gauss-Newton model predicted nothing more (or no gradient was left).
    EXPECT_TRUE(c.fit.report.stop == kStopOptimality || c.fit.report.stop == kStopGradient) << tr.name << ": " << c.fit.report.stop;
    const Optimum o = oracle_at_learned_physics(c);
    ASSERT_TRUE(o.valid) << tr.name;
    const double d = oracle_distance(c, o);
    EXPECT_LT(d, 5e-5) << tr.name;
    distances.push_back(d);
  }
  std::sort(distances.begin(), distances.end());
  EXPECT_LT(distances[distances.size() / 2], 5e-7);
}

// Path: trained. Regression: gravity tracks whose loss is nearly all of |Y|^2 (the forcing no curve
// through the keys meets) end where no step realises the model's last predicted reduction, a few 1e-13 of
// the loss, below what the loss's own evaluation resolves; the report called that a line search's
// failure though the fit lies on the oracle's curve. Fails with nn/varpro.cpp's kEvaluationFloor at 0.
TEST(FitSpring, RegressionAFitAtItsOptimumToRoundOffWasReportedAsAFailedLineSearch) {
  const auto track = corpus_track(10, "gravity-9");
  ASSERT_TRUE(track);
  const CorpusFit c = fit_corpus_track(*track);
  ASSERT_TRUE(c.fit.curve) << c.fit.report.message;
  EXPECT_EQ(c.fit.report.optimizer, "variable-projection");
  EXPECT_EQ(c.fit.report.stop, kStopOptimality);
  const Optimum o = oracle_at_learned_physics(c);
  ASSERT_TRUE(o.valid);
  EXPECT_LT(oracle_distance(c, o), 1e-6);
}

// Path: trained. Regression: six keys of two springs superposed (what animators key) leave a large
// projected residual, whose curvature Gauss-Newton's J^T J misses: the steps zig-zagged down a curved
// valley at a linear rate and the fit stopped at the iteration cap, `capped`. With the secant term
// (nn::VarproOptions::secant) it ends on the optimality test, on the oracle's curve and at the oracle's
// own stiffness and damping. Fails with VarproOptions::secant off (capped at 100 steps).
TEST(FitSpring, RegressionSixKeysOffAnySpringZigZaggedToTheIterationCap) {
  const corpus::Track track = sparse_track(15);
  ASSERT_EQ(track.name, "sparse-two-springs-15");
  const CorpusFit c = fit_corpus_track(track);
  ASSERT_TRUE(c.fit.curve) << c.fit.report.message;
  EXPECT_EQ(c.fit.report.optimizer, "variable-projection");
  EXPECT_FALSE(c.fit.report.capped);
  EXPECT_EQ(c.fit.report.stop, kStopOptimality);
  EXPECT_LE(c.fit.report.varpro_iterations, 20);
  const Optimum at_learned = oracle_at_learned_physics(c);
  ASSERT_TRUE(at_learned.valid);
  EXPECT_LT(oracle_distance(c, at_learned), 5e-6);
  ASSERT_TRUE(c.spring.learn_omega && c.spring.learn_gamma);
  const Optimum o = spring_optimum(c.keys, c.spring);
  ASSERT_TRUE(o.valid);
  EXPECT_LT(std::abs(c.spring.omega2 / o.omega2 - 1), 1e-3);
  EXPECT_LT(std::abs(c.spring.gamma / o.gamma - 1), 1e-3);
}

// Path: trained. Regression: after a long step (the stiffness running to its optimum at 0) the secant
// term's update made the damped model indefinite; every damping of it was then rejected until the cap on
// the damping, and the fit ended there, reported `optimality`, with its damping 0.1 of critical off the
// oracle's and the curve 9e-4 of the extent off the oracle's optimum. Such an iteration is Gauss-Newton's
// now (nn/varpro.cpp). Fails without that fallback.
TEST(FitSpring, RegressionAnIndefiniteSecantModelStoppedTheFitOffTheOptimum) {
  const corpus::Track track = sparse_track(9);
  ASSERT_EQ(track.name, "sparse-two-springs-9");
  const CorpusFit c = fit_corpus_track(track);
  ASSERT_TRUE(c.fit.curve) << c.fit.report.message;
  EXPECT_TRUE(c.fit.report.stop == kStopOptimality || c.fit.report.stop == kStopGradient) << c.fit.report.stop;
  const Optimum o = spring_optimum(c.keys, c.spring);
  ASSERT_TRUE(o.valid);
  EXPECT_LT(oracle_distance(c, o), 1e-6);
}

// Path: trained. The stiffness and damping the fit learns are the oracle's (its own search over them,
// on a coarser grid to keep the test short: 1e-5 of the curve), on a damped track and a CUBICSPLINE track
// of the corpus. Measured: both within 1e-4 relative. Fails with the ridge off (nn::VarproOptions::ridge
// = 0: the damped track's stiffness then came out 5e-3 off).
TEST(FitSpring, CorpusTracksLearnTheOraclesStiffnessAndDamping) {
  for (const char* name : {"damped-1", "cubicspline-3"}) {
    const auto track = corpus_track(3, name);
    ASSERT_TRUE(track) << name;
    const CorpusFit c = fit_corpus_track(*track);
    ASSERT_TRUE(c.fit.curve) << name;
    ASSERT_TRUE(c.spring.learn_omega && c.spring.learn_gamma) << name;
    OracleOptions oo;
    oo.cells = 1024;
    const Optimum o = spring_optimum(c.keys, c.spring, oo);
    ASSERT_TRUE(o.valid) << name;
    EXPECT_LT(std::abs(c.spring.omega2 / o.omega2 - 1), 5e-4) << name;
    EXPECT_LT(std::abs(c.spring.gamma / o.gamma - 1), 5e-4) << name;
    EXPECT_LT(oracle_distance(c, o), 5e-5) << name;
  }
}


// Path: trained, the torsional spring's (fit_rotation fits this theta problem with theta_settings). The
// corpus's rotation tracks, three per kind: each lies on the oracle's curve at its learned physics, within
// the acceptance of 1e-4 rad. rot-hand-placed-1 (omega T 59) is 2.9e-4 rad off with 4 features per key
// interval (kFeaturesPerRadian = 0); rot-hand-placed-2 (omega T 54, estimated softer) was 2.2e-4 rad off,
// an error oscillating between its keys, on the basis its start asked for (without the refit, fit_spring).
// Fails with kFeaturesPerRadian = 0, without the refit, or as the translation corpus test does.
TEST(FitSpring, CorpusRotationTracksTrainOntoTheOracleCurveOfTheirLearnedPhysics) {
  std::vector<double> distances;
  for (const corpus::Track& tr : corpus::tracks(0, 3)) {
    const CorpusFit c = fit_corpus_track(tr);
    ASSERT_TRUE(c.fit.curve) << tr.name << ": " << c.fit.report.message;
    EXPECT_EQ(c.fit.report.optimizer, "variable-projection") << tr.name;
    EXPECT_FALSE(c.fit.report.capped) << tr.name;
    const Optimum o = oracle_at_learned_physics(c);
    ASSERT_TRUE(o.valid) << tr.name;
    const double d = oracle_distance(c, o) * c.fit.curve->scaling().S;  // rad
    EXPECT_LT(d, 1e-4) << tr.name;
    distances.push_back(d);
  }
  std::sort(distances.begin(), distances.end());
  EXPECT_LT(distances[distances.size() / 2], 2e-6);
}

// Regression, path: trained. hand-placed-23 of the corpus (13 keys at random positions): the classical
// estimate sees a soft spring (omega T 0.8) and the fit learns omega T 16.9. Trained only on the 48
// features its start asked for, it left its damping in the softplus's tail (1e-28; the oracle's 0.197, 6e-3
// of critical) and lay 1.1e-3 of the extent off the oracle's optimum. Now refit on the basis its learned
// stiffness asks for (kRefitGrowth), after a scan of its damping (kRefitZetas): the curve within 1e-4
// of the oracle's optimum (the oracle's own search over stiffness and damping), the stiffness within 1e-3
// relative, the damping within 1e-3 of critical damping (relative to the oracle's damping is ill-posed
// near 0). Fails without the refit (1.1e-3, the damping 6e-3 of critical off).
TEST(FitSpring, RegressionHandPlacedTrackStifferThanItsStartIsRefitOnABasisSizedForIt) {
  const auto track = corpus_track(23, "hand-placed-23");
  ASSERT_TRUE(track);
  const CorpusFit c = fit_corpus_track(*track);
  ASSERT_TRUE(c.fit.curve) << c.fit.report.message;
  EXPECT_EQ(c.fit.report.solver, "trained");
  EXPECT_EQ(c.fit.report.optimizer, "variable-projection");
  EXPECT_FALSE(c.fit.report.capped);
  ASSERT_TRUE(c.spring.learn_omega && c.spring.learn_gamma);
  const Optimum best = spring_optimum(c.keys, c.spring);
  ASSERT_TRUE(best.valid);
  // The oracle's curve at its optimum's physics on the corpus grid (its search's grid is coarser).
  OracleOptions oo;
  oo.cells = kCorpusOracleCells;
  const Optimum o = spring_curve_at(c.keys, c.spring, best, oo);
  ASSERT_TRUE(o.valid);
  EXPECT_LT(oracle_distance(c, o), 1e-4);
  EXPECT_LT(std::abs(c.spring.omega2 / best.omega2 - 1), 1e-3);
  EXPECT_LT(std::abs(c.spring.gamma - best.gamma) / (2 * std::sqrt(best.omega2)), 1e-3);
}

// Regression (fuzz, UBSan): a stiffness asking for 3e11 features overflowed the cast to int.
TEST(VarproFeatures, AHugeStiffnessAsksForTheMostFeatures) {
  const std::vector<UnitKey> keys(2);
  EXPECT_EQ(varpro_features(keys, 1e24), kMaxFeatures);
  EXPECT_EQ(varpro_features(keys, 0), kMinFeatures);
}

}  // namespace
}  // namespace pinnbake::fit
