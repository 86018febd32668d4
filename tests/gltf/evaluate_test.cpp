#include "gltf/evaluate.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "../../tools/testdata_motions.h"
#include "core/error.h"
#include "gltf/extract.h"
#include "gltf/load.h"
#include "test_util.h"

namespace pinnbake::gltf {
namespace {

// Rounding of a few double operations on values of order 1-10. Dimensionless / metres.
constexpr double arithmetic_tol = 1e-12;
// float32 keys of magnitude <= 6: half an ulp is 2.4e-7. Metres (or dimensionless for rotations).
constexpr double float_key_tol = 5e-7;

Track track(Path path, Interpolation interp, int components, std::vector<double> times, std::vector<double> values) {
  Track t;
  t.animation = 0, t.channel = 0, t.sampler = 0, t.node = 0;
  t.path = path, t.interpolation = interp, t.components = components;
  t.times = std::move(times), t.values = std::move(values);
  return t;
}

void expect_near(const std::vector<double>& got, const std::vector<double>& want, double tol, const std::string& what) {
  ASSERT_EQ(got.size(), want.size()) << what;
  for (std::size_t i = 0; i < got.size(); ++i) EXPECT_NEAR(got[i], want[i], tol) << what << " component " << i;
}

TEST(Evaluate, StepHoldsEachKeyUntilTheNextAndClamps) {
  const Track t = track(Path::translation, Interpolation::step, 3, {1, 2, 4}, {1, 1, 1, 2, 2, 2, 3, 3, 3});
  EXPECT_EQ(evaluate(t, 0.0), (std::vector<double>{1, 1, 1}));
  EXPECT_EQ(evaluate(t, 1.0), (std::vector<double>{1, 1, 1}));
  EXPECT_EQ(evaluate(t, 1.999), (std::vector<double>{1, 1, 1}));
  EXPECT_EQ(evaluate(t, 2.0), (std::vector<double>{2, 2, 2}));
  EXPECT_EQ(evaluate(t, 3.9), (std::vector<double>{2, 2, 2}));
  EXPECT_EQ(evaluate(t, 4.0), (std::vector<double>{3, 3, 3}));
  EXPECT_EQ(evaluate(t, 100.0), (std::vector<double>{3, 3, 3}));
}

TEST(Evaluate, LinearInterpolatesOnUnevenIntervalsAndClamps) {
  const Track t = track(Path::scale, Interpolation::linear, 3, {0, 1, 3}, {0, 0, 0, 1, 2, 3, -1, 6, 3});
  expect_near(evaluate(t, 0.25), {0.25, 0.5, 0.75}, arithmetic_tol, "first interval");
  expect_near(evaluate(t, 1.5), {0.5, 3.0, 3.0}, arithmetic_tol, "second interval, s = 1/4");
  expect_near(evaluate(t, 1.0), {1, 2, 3}, 0.0, "at a key");
  expect_near(evaluate(t, -2.0), {0, 0, 0}, 0.0, "before");
  expect_near(evaluate(t, 7.0), {-1, 6, 3}, 0.0, "after");
}

TEST(Evaluate, SingleKeyIsConstant) {
  const Track t = track(Path::translation, Interpolation::linear, 3, {2}, {4, 5, 6});
  for (double time : {0.0, 2.0, 9.0}) EXPECT_EQ(evaluate(t, time), (std::vector<double>{4, 5, 6}));
}

TEST(Evaluate, NanTimeGivesTheFirstKey) {
  const Track t = track(Path::translation, Interpolation::linear, 3, {0, 1}, {1, 2, 3, 4, 5, 6});
  EXPECT_EQ(evaluate(t, std::numeric_limits<double>::quiet_NaN()), (std::vector<double>{1, 2, 3}));
}

TEST(Evaluate, WeightsInterpolateEveryMorphTarget) {
  const Track t = track(Path::weights, Interpolation::linear, 2, {0, 2}, {1, 0, 0, 1});
  expect_near(evaluate(t, 0.5), {0.75, 0.25}, arithmetic_tol, "weights");
}

// Rotation about +Y by `angle` radians, (x, y, z, w).
std::vector<double> about_y(double angle) { return {0, std::sin(angle / 2), 0, std::cos(angle / 2)}; }

std::vector<double> concat(std::vector<double> a, const std::vector<double>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

TEST(Evaluate, LinearRotationIsSlerp) {
  // Slerp between rotations about one axis turns at constant rate: angle(s) = a0 + s (a1 - a0).
  const Track t = track(Path::rotation, Interpolation::linear, 4, {0, 2}, concat(about_y(0.2), about_y(2.6)));
  for (double s : {0.1, 0.25, 0.5, 0.9}) expect_near(evaluate(t, 2 * s), about_y(0.2 + s * 2.4), arithmetic_tol, "slerp");
}

TEST(Evaluate, SlerpTakesTheShortestPath) {
  // -q is the same rotation as q; with the second key negated slerp must still turn the short way.
  std::vector<double> q1 = about_y(1.0);
  for (double& c : q1) c = -c;
  const Track t = track(Path::rotation, Interpolation::linear, 4, {0, 1}, concat(about_y(0.0), q1));
  const auto r = evaluate(t, 0.5);
  // The result may be q or -q; compare the rotation through |dot| = 1.
  const auto want = about_y(0.5);
  double dot = 0;
  for (int i = 0; i < 4; ++i) dot += r[static_cast<std::size_t>(i)] * want[static_cast<std::size_t>(i)];
  // The long way round passes through angle 0.5 - 2 pi / 2 ... : |dot| = |cos(pi/2)|, far from 1.
  EXPECT_NEAR(std::abs(dot), 1.0, arithmetic_tol);
}

TEST(Evaluate, SlerpOfNearlyEqualKeysStaysUnit) {
  const Track t = track(Path::rotation, Interpolation::linear, 4, {0, 1}, concat(about_y(0.3), about_y(0.3 + 1e-12)));
  const auto r = evaluate(t, 0.5);
  expect_near(r, about_y(0.3 + 0.5e-12), arithmetic_tol, "tiny angle");
}

TEST(Evaluate, RepeatedSlightlyNonUnitRotationKeysComeBackAsStored) {
  // SimpleSkin.gltf holds (0, 0, 0.707, 0.707) twice in a row (length 0.99985): a hold, not a turn.
  const std::vector<double> q = {0, 0, 0.707, 0.707};
  const Track t = track(Path::rotation, Interpolation::linear, 4, {0, 1, 2}, concat(concat(about_y(0.0), q), q));
  EXPECT_EQ(evaluate(t, 1.0), q);
  expect_near(evaluate(t, 1.5), q, arithmetic_tol, "between equal keys");
}

// x(t) = t^3 - 2 t on keys with its exact derivative as tangents: a cubic Hermite reproduces any cubic
// exactly, but only when the tangents are scaled by the key interval (here 2 s and 0.5 s).
TEST(Evaluate, CubicSplineIsHermiteWithTangentsScaledByTheInterval) {
  const auto x = [](double t) { return t * t * t - 2 * t; };
  const auto dx = [](double t) { return 3 * t * t - 2; };
  Track t = track(Path::translation, Interpolation::cubic, 3, {1, 3, 3.5}, {});
  for (double k : t.times) {
    for (double v : {x(k), 2 * x(k), -x(k)}) t.values.push_back(v);
    for (double v : {dx(k), 2 * dx(k), -dx(k)}) t.in_tangents.push_back(v), t.out_tangents.push_back(v);
  }
  for (double time : {1.0, 1.3, 2.0, 2.9, 3.0, 3.2, 3.5})
    expect_near(evaluate(t, time), {x(time), 2 * x(time), -x(time)}, 1e3 * arithmetic_tol, "t = " + std::to_string(time));
  expect_near(evaluate(t, 0.0), {x(1), 2 * x(1), -x(1)}, 0.0, "clamped before");
  expect_near(evaluate(t, 4.0), {x(3.5), 2 * x(3.5), -x(3.5)}, 0.0, "clamped after");
}

TEST(Evaluate, CubicUsesOutTangentOfTheFirstAndInTangentOfTheSecondKey) {
  // One component, keys at 0 and 2: p0 = 0, b0 = 1 /s, p1 = 1, a1 = 0. At s = 1/2:
  // h10 td b0 + h01 p1 = (1/8 - 1/2 + 1/2) 2 + (-1/4 + 3/4) = 0.75. The unused tangents are poison.
  Track t = track(Path::weights, Interpolation::cubic, 1, {0, 2}, {0, 1});
  t.in_tangents = {1e6, 0};
  t.out_tangents = {1, -1e6};
  EXPECT_NEAR(evaluate(t, 1.0)[0], 0.75, arithmetic_tol);
}

TEST(Evaluate, CubicRotationIsNormalised) {
  // Tangents along the keys pull the curve inside the unit sphere; evaluate() must bring it back.
  Track t = track(Path::rotation, Interpolation::cubic, 4, {0, 1}, concat(about_y(0.0), about_y(1.0)));
  t.in_tangents = concat(about_y(0.0), about_y(1.0));
  t.out_tangents = t.in_tangents;
  const auto r = evaluate(t, 0.5);
  // At s = 1/2: h00 = h01 = 1/2, h10 = 1/8, h11 = -1/8, td = 1, so before normalising
  // p = q0/2 + q1/2 + (q0 - q1)/8 = 0.625 q0 + 0.375 q1 (length < 1).
  std::vector<double> p(4);
  const auto q0 = about_y(0.0), q1 = about_y(1.0);
  for (std::size_t i = 0; i < 4; ++i) p[i] = 0.625 * q0[i] + 0.375 * q1[i];
  const double len = std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2] + p[3] * p[3]);
  ASSERT_LT(len, 0.99);
  for (double& c : p) c /= len;
  expect_near(r, p, arithmetic_tol, "normalised Hermite");
}

TEST(Evaluate, InconsistentTrackIsAnError) {
  Track t = track(Path::translation, Interpolation::linear, 3, {0, 1}, {1, 2, 3});
  EXPECT_THROW(evaluate(t, 0.5), Error);
  t = track(Path::translation, Interpolation::cubic, 3, {0, 1}, {1, 2, 3, 4, 5, 6});
  EXPECT_THROW(evaluate(t, 0.5), Error);
}

// --- testdata against the analytic motions ---

TEST(EvaluateTestdata, KeysReproduceTheStoredValuesAndLinearErrorIsBounded) {
  const auto t = extract_tracks(load(test::testdata("spring_linear.gltf").string())).at(0);
  const auto& s = testdata::appendix_a;
  // Linear interpolation error <= h^2/8 max|x''| = h^2/8 w^2 max|x|, with |x| <= sqrt(x0^2 + (v0/w)^2).
  const testdata::Keys& k = testdata::linear_keys;
  const double h = (k.t1 - k.t0) / (k.count - 1), amp = std::sqrt(34.0);
  const double bound = h * h / 8 * amp + float_key_tol;
  double worst = 0;
  for (int i = 0; i + 1 < t.key_count(); ++i) {
    const double t0 = t.times[static_cast<std::size_t>(i)];
    expect_near(evaluate(t, t0), {t.values.begin() + 3 * i, t.values.begin() + 3 * i + 3}, 0.0, "key");
    for (double f : {0.25, 0.5, 0.75}) {
      const double time = t0 + f * h;
      const auto got = evaluate(t, time);
      const auto want = s.position(time);
      for (int c = 0; c < 3; ++c)
        worst = std::max(worst, std::abs(got[static_cast<std::size_t>(c)] - want[static_cast<std::size_t>(c)]));
    }
  }
  EXPECT_LE(worst, bound);
  EXPECT_GT(worst, 0.1 * bound);  // the bound is tight enough to notice e.g. STEP instead of LINEAR
}

TEST(EvaluateTestdata, CubicSplineMatchesTheSpringWithinTheHermiteBound) {
  const auto t = extract_tracks(load(test::testdata("spring_cubic.glb").string())).at(0);
  const auto& s = testdata::appendix_a;
  // Hermite with exact tangents: error <= h^4/384 max|x''''| = h^4/384 w^4 max|x|, h the key spacing.
  const testdata::Keys& k = testdata::cubic_keys;
  const double h = (k.t1 - k.t0) / (k.count - 1), amp = std::sqrt(34.0);
  const double bound = std::pow(h, 4) / 384 * amp + 4 * float_key_tol;
  for (double time = 0.0; time <= 3.0; time += 0.01) {
    const auto got = evaluate(t, time);
    const auto want = s.position(time);
    for (int c = 0; c < 3; ++c)
      EXPECT_NEAR(got[static_cast<std::size_t>(c)], want[static_cast<std::size_t>(c)], bound) << time;
  }
}

TEST(EvaluateTestdata, StepAndClampingOnMultiAnim) {
  const auto step = extract_tracks(load(test::testdata("spring_step.gltf").string())).at(0);
  const auto key = testdata::appendix_a.position(0.3);
  const auto got = evaluate(step, 0.3 + 0.09);
  for (std::size_t c = 0; c < 3; ++c) EXPECT_NEAR(got[c], key[c], float_key_tol);

  // Sway starts at 0.5 s: before it, its first key; after 3.5 s, its last.
  const auto m = extract_tracks(load(test::testdata("multi_anim.glb").string()));
  const auto& sway = m.at(1);
  const auto first = testdata::sway_spring.position(0.5), last = testdata::sway_spring.position(3.5);
  const auto before = evaluate(sway, 0.0), after = evaluate(sway, 10.0);
  for (std::size_t c = 0; c < 3; ++c) {
    EXPECT_NEAR(before[c], first[c], float_key_tol);
    EXPECT_NEAR(after[c], last[c], float_key_tol);
  }
}

TEST(EvaluateTestdata, PassthroughRotationsAndWeights) {
  const auto t = extract_tracks(load(test::testdata("passthrough.gltf").string()));
  const Track& slerp = t.at(2);
  const Track& cubic = t.at(3);
  const Track& weights = t.at(4);
  // Keys every 0.25 s; the angle a(t) = cos(1.5 t) turns at most 1.5 rad/s, so slerp between keys is
  // off the analytic rotation by at most h^2/8 max|a''| / 2 (half-angle) = 0.25^2/8 * 2.25 / 2.
  const double slerp_bound = 0.25 * 0.25 / 8 * 2.25 / 2 + float_key_tol;
  // Cubic with exact tangents on a quaternion curve whose 4th derivative is <= (|a'|/2 + ...)^4: a
  // generous bound, still 50x below the slerp one.
  const double cubic_bound = 2e-4;
  for (double time = 0.0; time <= 2.0; time += 0.05) {
    const auto want = testdata::passthrough_rotation(time);
    const auto a = evaluate(slerp, time), b = evaluate(cubic, time);
    const double lb = std::sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2] + b[3] * b[3]);
    EXPECT_NEAR(lb, 1.0, float_key_tol) << time;  // at a key: the stored float32 key, as is
    for (std::size_t c = 0; c < 4; ++c) {
      EXPECT_NEAR(a[c], want[c], slerp_bound) << time;
      EXPECT_NEAR(b[c], want[c], cubic_bound) << time;
    }
    const auto w = evaluate(weights, time);
    EXPECT_NEAR(w[0] + w[1], 1.0, 2 * float_key_tol) << time;  // linear in each, and w0 + w1 = 1 at keys
  }
}

}  // namespace
}  // namespace pinnbake::gltf
