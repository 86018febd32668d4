// The rotational spring fit against analytic torsion (tools/testdata_motions.h, in double precision here;
// the baked float32 files are tested through the CLI): keys hold to rounding, the motion between keys
// follows the true oscillator, tangents enter as rotation-vector velocities, sign flips change nothing.
#include "fit/rotation_fit.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"
#include "physics/torsion.h"
#include "testdata_motions.h"

namespace pinnbake::fit {
namespace {

namespace td = pinnbake::testdata;
using Eigen::Quaterniond;

Quaterniond quat(const td::Quat& q) { return physics::from_xyzw(q.data()); }

// Exact keys on the closed-form path: misses are round-off of theta -> q (rad), ~5x what it gives.
constexpr double kKeyExact = 3e-15;
// Between keys (rad) on the closed-form path: keys on the torsion spring are answered by its free
// oscillation, so the curve is the analytic oscillator to ~5x its rounding. The acceptance bound of the
// baked file, 1e-3 rad as played, is checked on float32 keys (tests/tools/cli_bake_test.cpp,
// cli_playback_test.cpp).
constexpr double kSingleAxis = 7e-13;

RotationProblem single_axis(bool flip, bool rates) {
  RotationProblem p;
  p.start = td::torsion_keys.t0;
  p.end = td::torsion_keys.t1;
  p.anchor = quat(td::torsion_rest);
  for (int k = 0; k < td::torsion_keys.count; ++k) {
    RotationKey key;
    key.time = td::torsion_keys.time(k);
    key.rotation = quat(td::torsion_rotation(key.time));
    if (rates) key.rate = physics::to_xyzw(quat(td::torsion_rotation_rate(key.time)));
    if (flip && k % 2) {
      key.rotation.coeffs() *= -1;
      if (key.rate) *key.rate *= -1;
    }
    p.keys.push_back(key);
  }
  return p;
}

struct Errors {
  double keys = 0, between = 0;
};

template <class Truth>
Errors errors(const RotationCurve& c, const RotationProblem& p, const Truth& truth) {
  Errors e;
  std::vector<double> key_times;
  for (const RotationKey& k : p.keys) key_times.push_back(k.time);
  std::vector<Quaterniond> q;
  c.evaluate(key_times, &q);
  for (size_t k = 0; k < q.size(); ++k) e.keys = std::max(e.keys, physics::rotation_angle(q[k], p.keys[k].rotation));
  std::vector<double> times;
  for (int i = 0; i <= 600; ++i) times.push_back(p.start + (p.end - p.start) * i / 600);
  c.evaluate(times, &q);
  for (size_t i = 0; i < times.size(); ++i) e.between = std::max(e.between, physics::rotation_angle(q[i], truth(times[i])));
  return e;
}

TEST(RotationFit, KeysBecomeRotationVectorsAboutTheAnchor) {
  const Problem theta = rotation_vector_problem(single_axis(true, true));
  const Eigen::Vector3d axis(td::torsion_axis[0], td::torsion_axis[1], td::torsion_axis[2]);
  for (const Key& k : theta.keys) {
    EXPECT_LT((*k.position - td::torsion_angle.position(k.time)[0] * axis).norm(), 1e-12) << k.time;
    ASSERT_TRUE(k.velocity.has_value());
    EXPECT_LT((*k.velocity - td::torsion_angle.velocity(k.time)[0] * axis).norm(), 1e-12) << k.time;
  }
}

// Path: closed form (keys on the torsion spring, with or without tangents). Fails with
// FitSettings::baseline false (fit/settings.h): the network alone is 4.7e-4 rad off between keys, omega 7e-5 off.
TEST(RotationFit, SingleAxisOscillatorFollowsTheAnalyticSolution) {
  for (bool rates : {false, true}) {
    SCOPED_TRACE(rates ? "with tangents" : "keys only");
    const RotationProblem p = single_axis(false, rates);
    const RotationFit f = fit_rotation(p, FitSettings{});
    ASSERT_TRUE(f.curve) << f.report.message;
    EXPECT_EQ(f.report.model, "torsion");
    const Errors e = errors(*f.curve, p, [](double t) { return quat(td::torsion_rotation(t)); });
    EXPECT_LE(e.keys, kKeyExact);
    EXPECT_LE(f.report.max_key_miss, kKeyExact);
    EXPECT_LE(e.between, kSingleAxis);
    EXPECT_NEAR(f.report.value("omega"), td::torsion_angle.omega, 7e-15);
    std::printf("  observed single axis %s: keys %.2e rad, between %.2e rad, omega %.6f\n", rates ? "cubic" : "linear",
                e.keys, e.between, f.report.value("omega"));
  }
}

TEST(RotationFit, SignFlippedKeysFitTheSameCurve) {
  const RotationFit a = fit_rotation(single_axis(false, false), FitSettings{});
  const RotationFit b = fit_rotation(single_axis(true, false), FitSettings{});
  ASSERT_TRUE(a.curve && b.curve);
  std::vector<double> times;
  for (int i = 0; i <= 200; ++i) times.push_back(td::torsion_keys.t1 * i / 200);
  std::vector<Quaterniond> qa, qb;
  a.curve->evaluate(times, &qa);
  b.curve->evaluate(times, &qb);
  for (size_t i = 0; i < times.size(); ++i) {
    EXPECT_LT((qa[i].coeffs() - qb[i].coeffs()).norm(), 1e-12) << times[i];
    // Consecutive samples a 1/200 of a period apart: no spin, the same sign.
    if (i) {
      EXPECT_GT(qb[i].coeffs().dot(qb[i - 1].coeffs()), 0.99) << times[i];
    }
  }
}

// Path: closed form. The bound is ~5x the central difference's own error at h = 1e-6 on this curve.
TEST(RotationFit, RatesAreTheExactDerivativeOfTheRotation) {
  const RotationFit f = fit_rotation(single_axis(false, false), FitSettings{});
  ASSERT_TRUE(f.curve);
  const double h = 1e-6;
  for (double t : {0.1, 0.9, 1.7, 2.9}) {
    std::vector<Quaterniond> q, qp, qm;
    std::vector<Eigen::Vector4d> dq;
    f.curve->evaluate({t}, &q, &dq);
    f.curve->evaluate({t + h}, &qp);
    f.curve->evaluate({t - h}, &qm);
    const Eigen::Vector4d fd = (physics::to_xyzw(qp[0]) - physics::to_xyzw(qm[0])) / (2 * h);
    EXPECT_LT((dq[0] - fd).norm(), 5e-10 * std::max(1.0, fd.norm())) << t;
    EXPECT_NEAR(q[0].norm(), 1.0, 1e-15);
  }
}

// Path: closed form (keys on a damped torsion spring: the estimate's frequency and damping, then its free
// oscillation; far within the 1 % the name promises, to ~5x its rounding). Fails with
// FitSettings::baseline false (fit/settings.h) (4.5e-5 rad).
TEST(RotationFit, DampedThreeAxisSmallAnglesWithinOnePercentOfTheAmplitude) {
  RotationProblem p;
  p.start = td::torsion_damped_keys.t0;
  p.end = td::torsion_damped_keys.t1;
  for (int k = 0; k < td::torsion_damped_keys.count; ++k)
    p.keys.push_back({td::torsion_damped_keys.time(k), quat(td::torsion_damped_rotation(td::torsion_damped_keys.time(k))), {}});
  FitSettings s;
  s.learn_damping = true;
  const RotationFit f = fit_rotation(p, s);
  ASSERT_TRUE(f.curve) << f.report.message;
  double amplitude = 0;
  for (int i = 0; i <= 600; ++i) {
    const td::Vec3 x = td::torsion_damped.position(p.end * i / 600);
    amplitude = std::max(amplitude, std::sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]));
  }
  const Errors e = errors(*f.curve, p, [](double t) { return quat(td::torsion_damped_rotation(t)); });
  EXPECT_LE(e.keys, kKeyExact);
  EXPECT_LE(e.between, 1e-15);
  std::printf("  observed damped 3-axis: keys %.2e rad, between %.3f %% of the amplitude %.3g rad, damping %.4g\n", e.keys,
              100 * e.between / amplitude, amplitude, f.report.value("damping"));
}

TEST(RotationFit, ReportsRotationalParameters) {
  FitSettings s;
  s.torsion.inertia = 2.5;
  const RotationFit f = fit_rotation(single_axis(false, false), s);
  for (const char* name : {"omega", "torsion_stiffness", "inertia", "damping", "anchor"}) EXPECT_NE(f.report.parameter(name), nullptr) << name;
  EXPECT_DOUBLE_EQ(f.report.value("inertia"), 2.5);
  EXPECT_NEAR(f.report.value("torsion_stiffness"), 2.5 * f.report.value("omega") * f.report.value("omega"), 1e-9);
  EXPECT_EQ(f.report.parameter("anchor")->value.size(), 4u);
}

// --rotation-anchor learned: the single-axis oscillator about an anchor orientation 0.3 rad
// about the oscillation axis away from the rest rotation, q(t) = rest exp((0.3 + a(t)) axis / 2), keyed
// every 45 degrees of phase from the exact motion. In the rotation-vector model that is a spring about the
// point 0.3 axis, which a learned anchor (started at the rest rotation) finds; the anchor kept at the rest
// rotation forces a spring about the wrong orientation through the same exact keys, far off between them.
// Path: closed form with the learned anchor (the estimate's free oscillation about a free anchor meets the
// keys), trained with the anchor at rest (no free oscillation about it does). The learned anchor's bounds
// are ~5x the closed form's rounding; fails with FitSettings::baseline false (fit/settings.h) (anchor 3.4e-4 rad off, curve
// 9.3e-4 rad).
constexpr double kAnchorOffset = 0.3;    // rad, true anchor from the rest rotation
constexpr double kLearnedAnchor = 5e-13; // rad, learned anchor from the true one
constexpr double kLearnedCurve = 1.5e-13; // rad
constexpr double kRestAnchorWorse = 10;  // the rest-anchored curve's error over the learned one's, at least

TEST(RotationFit, LearnedAnchorFindsAnOffsetAnchorOrientation) {
  const Eigen::Vector3d axis(td::torsion_axis[0], td::torsion_axis[1], td::torsion_axis[2]);
  const Quaterniond rest = quat(td::torsion_rest);
  const Quaterniond truth_anchor = rest * physics::rotation_exp(kAnchorOffset * axis);
  auto truth = [&](double t) { return rest * physics::rotation_exp((kAnchorOffset + td::torsion_angle.position(t)[0]) * axis); };
  RotationProblem p;
  p.start = td::torsion_keys.t0;
  p.end = td::torsion_keys.t1;
  p.anchor = rest;
  constexpr int kKeys = 13;
  for (int k = 0; k < kKeys; ++k) {
    const double t = p.start + (p.end - p.start) * k / (kKeys - 1);
    p.keys.push_back({t, truth(t), {}});
  }
  FitSettings learned;
  learned.torsion.learn_anchor = true;
  const RotationFit f = fit_rotation(p, learned);
  ASSERT_TRUE(f.curve) << f.report.message;
  const Parameter* a = f.report.parameter("anchor");
  ASSERT_NE(a, nullptr);
  ASSERT_EQ(a->value.size(), 4u);
  EXPECT_TRUE(a->learned);
  const double anchor_error = physics::rotation_angle(physics::from_xyzw(a->value.data()), truth_anchor);
  EXPECT_LE(anchor_error, kLearnedAnchor);
  const Errors e = errors(*f.curve, p, truth);
  EXPECT_LE(e.keys, kKeyExact);
  EXPECT_LE(e.between, kLearnedCurve);

  const RotationFit at_rest = fit_rotation(p, FitSettings{});
  ASSERT_TRUE(at_rest.curve) << at_rest.report.message;
  EXPECT_FALSE(at_rest.report.parameter("anchor")->learned);
  const Errors r = errors(*at_rest.curve, p, truth);
  EXPECT_LE(r.keys, 1e-9);  // trained: the exact keys' round-off
  EXPECT_GE(r.between, kRestAnchorWorse * e.between);
  std::printf("  observed learned anchor: %.2e rad from the true anchor, curve %.2e rad (%.2f s); anchor at rest: curve %.2e rad\n",
              anchor_error, e.between, f.report.seconds, r.between);
}

TEST(RotationFit, BadKeysAndSettingsAreRefused) {
  RotationProblem p = single_axis(false, false);
  p.keys[2].rotation.coeffs().setZero();
  try {
    fit_rotation(p, FitSettings{});
    FAIL() << "a zero quaternion was accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), Exit::bad_input);
  }
  FitSettings s;
  s.torsion.inertia = 0;
  try {
    fit_rotation(single_axis(false, false), s);
    FAIL() << "a zero inertia was accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), Exit::usage);
  }
}

}  // namespace
}  // namespace pinnbake::fit

namespace pinnbake::fit {
namespace {

// The slerp three.js plays between two keys: the short way (b negated when a . b < 0).
Quaterniond played_slerp(const Quaterniond& a, const Quaterniond& b, double u) { return a.slerp(u, b); }

// Closed-form path. BoxAnimated's lid: two keys 180 degrees apart, (0, 0, 0, -1) then (1, 0, 0, ~0).
// Two keys hold no more values than the start state, so the torsion constant is held (least motion), and
// the turn goes the way playback slerps the keys as stored, for either sign of the second key. Before the
// hold the estimate took omega = 2 pi / 1.25 s and the lid spun up to 179 degrees away from its slerp.
TEST(RotationFit, RegressionTwoKeys180DegreesApartTurnAsPlaybackSlerpsThem) {
  for (double sign : {1.0, -1.0}) {
    RotationProblem p;
    p.start = 1.25;
    p.end = 2.5;
    RotationKey a, b;
    a.time = 1.25;
    a.rotation = Quaterniond(-1, 0, 0, 0);
    b.time = 2.5;
    b.rotation = Quaterniond(sign * 4.4896593387466766e-11, sign, 0, 0);
    p.keys = {a, b};
    const RotationFit f = fit_rotation(p, FitSettings{});
    ASSERT_TRUE(f.curve);
    EXPECT_EQ(f.report.solver, "closed-form");
    EXPECT_EQ(f.report.parameter("torsion_stiffness")->source, "held");
    double worst = 0;
    for (int i = 0; i <= 100; ++i) {
      const double u = i / 100.0;
      std::vector<Quaterniond> q;
      f.curve->evaluate({p.start + u * (p.end - p.start)}, &q);
      worst = std::max(worst, physics::rotation_angle(q[0], played_slerp(a.rotation, b.rotation, u)));
    }
    // The linear rotation vector through the keys is the slerp: the held least-motion spring's optimum is
    // the straight line, to ~5x its rounding. Fails with FitSettings::baseline false (fit/settings.h) (training bows 2e-5 rad off).
    EXPECT_LT(worst, 4e-15) << sign;
  }
}

}  // namespace
}  // namespace pinnbake::fit
