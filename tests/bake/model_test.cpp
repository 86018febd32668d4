#include "bake/model.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>

#include "gltf/evaluate.h"
#include "gltf/extract.h"
#include "physics/torsion.h"
#include "test_util.h"
#include "testdata_motions.h"

namespace pinnbake::bake {
namespace {

struct Loaded {
  gltf::Asset asset;
  std::vector<gltf::Track> tracks;
  explicit Loaded(const std::string& name)
      : asset(gltf::load(test::testdata(name).string())), tracks(gltf::extract_tracks(asset)) {}
};

TEST(Model, OriginalCurveEvaluatesTheTrackAndItsRate) {
  const Loaded l("spring_cubic.glb");  // CUBICSPLINE keys with exact tangents of the spring
  const auto m = original_curve(l.tracks[0]);
  std::vector<double> v, r;
  m->evaluate({1.25}, &v, &r);
  const auto want = gltf::evaluate(l.tracks[0], 1.25);
  for (int j = 0; j < 3; ++j) EXPECT_EQ(v[j], want[j]);
  // At a knot the Hermite curve's rate is its tangent there: the spring's x'(t), stored as float32.
  m->evaluate({1.5}, &v, &r);
  const auto x1 = testdata::appendix_a.velocity(1.5);
  for (int j = 0; j < 3; ++j) EXPECT_NEAR(r[j], x1[j], 1e-5) << j;
}

TEST(Model, SpringFitFollowsTheAnalyticMotion) {
  const Loaded l("spring_keys5.gltf");
  const UnitFit f = fit_unit(l.asset, l.tracks, track_unit(l.tracks[0], 0, NodeSettings{}));
  ASSERT_FALSE(f.fell_back) << f.message;
  EXPECT_EQ(f.method, Method::spring);
  EXPECT_NEAR(f.report.value("omega"), testdata::keys5_spring.omega, 0.01 * testdata::keys5_spring.omega);
  std::vector<double> times, v;
  for (int i = 0; i <= 100; ++i) times.push_back(testdata::keys5_keys.t1 * i / 100);
  f.outputs[0].model->evaluate(times, &v, nullptr);
  double worst = 0, amplitude = 0;
  for (size_t i = 0; i < times.size(); ++i) {
    const auto x = testdata::keys5_spring.position(times[i]);
    worst = std::max(worst, std::hypot(v[3 * i] - x[0], v[3 * i + 1] - x[1], v[3 * i + 2] - x[2]));
    amplitude = std::max(amplitude, std::hypot(x[0], x[1], x[2]));
  }
  EXPECT_LE(worst, 0.01 * amplitude);
}

TEST(Model, RunawayStiffnessFallsBack) {
  const Loaded l("spring_keys5.gltf");
  NodeSettings s;
  s.fit.stiffness = 1e12;  // omega T ~ 5e6, far beyond what a clip can show
  s.fit.learn_stiffness = false;
  s.fit.lbfgs_iterations = 5;
  const UnitFit f = fit_unit(l.asset, l.tracks, track_unit(l.tracks[0], 0, s));
  EXPECT_TRUE(f.fell_back);
  EXPECT_EQ(f.outputs[0].model, nullptr);
  EXPECT_NE(f.message.find("original curve kept"), std::string::npos);
}

TEST(Model, SpringOnAScaleTrackIsResampledWithAWarning) {
  const Loaded l("passthrough.gltf");
  for (size_t i = 0; i < l.tracks.size(); ++i) {
    if (l.tracks[i].path != gltf::Path::scale) continue;
    const UnitFit f = fit_unit(l.asset, l.tracks, track_unit(l.tracks[i], static_cast<int>(i), NodeSettings{}));
    EXPECT_EQ(f.method, Method::resample);
    ASSERT_EQ(f.warnings.size(), 1u);
    EXPECT_NE(f.warnings[0].find("translation and non-STEP rotation only"), std::string::npos);
    return;
  }
  FAIL() << "no scale track in passthrough.gltf";
}

// The rotational spring on rotation tracks; STEP rotations stay STEP (resampled, kept).
TEST(Model, SpringOnARotationTrackFitsTheRotationalSpring) {
  const Loaded l("torsion.gltf");
  int fitted = 0, stepped = 0;
  for (size_t i = 0; i < l.tracks.size(); ++i) {
    const gltf::Track& t = l.tracks[i];
    if (t.path != gltf::Path::rotation) continue;
    const UnitFit f = fit_unit(l.asset, l.tracks, track_unit(t, static_cast<int>(i), NodeSettings{}));
    if (t.interpolation == gltf::Interpolation::step) {
      EXPECT_EQ(f.method, Method::resample);
      ++stepped;
      continue;
    }
    SCOPED_TRACE(l.asset.model.nodes[static_cast<size_t>(t.node)].name);
    EXPECT_EQ(f.method, Method::spring);
    EXPECT_FALSE(f.fell_back) << f.message;
    EXPECT_EQ(f.report.model, "torsion");
    ASSERT_NE(f.outputs[0].model, nullptr);
    EXPECT_EQ(f.outputs[0].model->components(), 4);
    // The rest rotation is the default anchor.
    const fit::Parameter* a = f.report.parameter("anchor");
    ASSERT_NE(a, nullptr);
    const std::vector<double>& rest = l.asset.model.nodes[static_cast<size_t>(t.node)].rotation;
    for (size_t k = 0; k < 4; ++k) EXPECT_NEAR(a->value[k], rest.empty() ? (k == 3 ? 1.0 : 0.0) : rest[k], 1e-7);
    ++fitted;
  }
  EXPECT_EQ(fitted, 4);
  EXPECT_EQ(stepped, 1);
}

gltf::Track track_of(std::vector<double> ys, gltf::Interpolation interpolation = gltf::Interpolation::linear) {
  gltf::Track t;
  t.node = 0;
  t.interpolation = interpolation;
  for (size_t i = 0; i < ys.size(); ++i) {
    t.times.push_back(static_cast<double>(i));
    t.values.insert(t.values.end(), {0.0, ys[i], 0.0});
  }
  if (interpolation == gltf::Interpolation::cubic) t.in_tangents = t.out_tangents = std::vector<double>(t.values.size(), 0.0);
  return t;
}

TEST(Model, HoldsAreMaximalRunsOfKeysWithinTheTolerance) {
  auto holds = [](std::vector<double> ys, double tol) {
    std::vector<std::pair<int, int>> out;
    for (const Hold& h : find_holds(track_of(std::move(ys)), tol)) out.emplace_back(h.first, h.last);
    return out;
  };
  using V = std::vector<std::pair<int, int>>;
  EXPECT_EQ(holds({0, 1, 1, 1, 0}, 1e-4), (V{{1, 3}}));
  EXPECT_EQ(holds({0, 0, 1, 1}, 1e-4), (V{{0, 1}, {2, 3}}));
  EXPECT_EQ(holds({0, 1, 2, 3}, 1e-4), V{});
  EXPECT_EQ(holds({0, 1, 1 + 5e-5, 1 + 1e-4, 2}, 1e-4), (V{{1, 3}}));   // within the tolerance of the run's first key
  EXPECT_EQ(holds({0, 1, 1 + 6e-5, 1 + 1.2e-4, 2}, 1e-4), (V{{1, 2}}));  // the third drifted out
  EXPECT_EQ(holds({0, 1, 1, 2}, 0), (V{{1, 2}}));
}

// Rotation keys q and -q are the same rotation: holds are found by the rotation angle, sign-free.
TEST(Model, RotationHoldsIgnoreTheQuaternionSign) {
  gltf::Track t;
  t.path = gltf::Path::rotation;
  t.components = 4;
  const double s = std::sin(0.25), c = std::cos(0.25);  // 0.5 rad about +Z
  const std::vector<std::array<double, 4>> q{{0, 0, 0, 1}, {0, 0, s, c}, {0, 0, -s, -c}, {0, 0, s, c}, {0, 0, 0, 1}};
  for (size_t i = 0; i < q.size(); ++i) {
    t.times.push_back(static_cast<double>(i));
    t.values.insert(t.values.end(), q[i].begin(), q[i].end());
  }
  const std::vector<Hold> h = find_holds(t, 1e-6);
  ASSERT_EQ(h.size(), 1u);
  EXPECT_EQ(h[0].first, 1);
  EXPECT_EQ(h[0].last, 3);
  t.values[2 * 4 + 2] = -std::sin(0.25 + 1e-4);  // the middle key turned by 2e-4 rad: no longer held
  t.values[2 * 4 + 3] = -std::cos(0.25 + 1e-4);
  EXPECT_TRUE(find_holds(t, 1e-4).empty());
}

// Regression: holds on rotation tracks are respected as on translations. testdata/torsion_holds:
// a torsion swing, a hold (one key of it stored as -q), the swing back. The hold plays key 4's rotation
// exactly; the swings follow the analytic torsion.
constexpr double kHeldTurnSwing = 1e-3;  // rad between keys (the acceptance bound); observed 7.3e-5
TEST(Model, RotationHoldsHoldAndTheSwingsFollowTheTorsion) {
  namespace td = testdata;
  const Loaded l("torsion_holds.gltf");
  ASSERT_EQ(l.tracks.size(), 1u);
  const gltf::Track& t = l.tracks[0];
  const UnitFit f = fit_unit(l.asset, l.tracks, track_unit(t, 0, NodeSettings{}));
  ASSERT_FALSE(f.fell_back) << f.message;
  EXPECT_EQ(f.method, Method::spring);
  EXPECT_EQ(f.model(), "torsion");
  EXPECT_EQ(f.holds, 1);
  ASSERT_NE(f.outputs[0].model, nullptr);
  const auto times_of = td::torsion_hold_times();
  const double from = times_of[td::torsion_hold_first], to = times_of[td::torsion_hold_last];
  std::vector<double> times;
  constexpr int kSamples = 600;
  for (int i = 0; i <= kSamples; ++i) times.push_back(times_of.back() * i / kSamples);
  std::vector<double> v;
  f.outputs[0].model->evaluate(times, &v, nullptr);
  const Eigen::Quaterniond held = physics::from_xyzw(&t.values[4 * td::torsion_hold_first]);
  double worst_hold = 0, worst_swing = 0, worst_sign = 1;
  for (size_t i = 0; i < times.size(); ++i) {
    const Eigen::Quaterniond q = physics::from_xyzw(&v[4 * i]);
    if (times[i] >= from && times[i] <= to) worst_hold = std::max(worst_hold, physics::rotation_angle(q, held));
    else worst_swing = std::max(worst_swing, physics::rotation_angle(q, physics::from_xyzw(td::torsion_hold_rotation(times[i]).data())));
    // One sign throughout: consecutive samples close as 4-vectors, not only as rotations.
    if (i) worst_sign = std::min(worst_sign, q.coeffs().dot(physics::from_xyzw(&v[4 * (i - 1)]).coeffs()));
  }
  EXPECT_EQ(worst_hold, 0);
  EXPECT_LE(worst_swing, kHeldTurnSwing);
  EXPECT_GT(worst_sign, 0.99);
  std::printf("  observed held turn: hold %.2e rad, swings %.2e rad from the analytic torsion\n", worst_hold, worst_swing);
}

TEST(Model, ConstantTracksNeverMove) {
  EXPECT_TRUE(is_constant(track_of({2, 2, 2}), 1e-4));
  EXPECT_FALSE(is_constant(track_of({2, 2, 2.1}), 1e-4));
  EXPECT_TRUE(is_constant(track_of({2, 2}, gltf::Interpolation::cubic), 1e-4));
  gltf::Track moving = track_of({2, 2}, gltf::Interpolation::cubic);
  moving.out_tangents[1] = 1;  // equal values, but the Hermite curve bulges between them
  EXPECT_FALSE(is_constant(moving, 1e-4));
}

// Key times as an exporter stores them: frame / fps in float32, from frame `first`.
gltf::Track sampled(int keys, double fps, int first = 1) {
  gltf::Track t;
  t.node = 0;
  for (int k = 0; k < keys; ++k) {
    const double time = static_cast<float>((first + k) / fps);
    t.times.push_back(time);
    t.values.insert(t.values.end(), {0.0, std::sin(2 * time), 0.3 * time});
  }
  return t;
}

TEST(Model, SampledKeysAreEvenAndAtAFrameRateOrFaster) {
  EXPECT_NEAR(sampled_rate(sampled(49, 24)), 24, 1e-4);  // Blender's default export of frames 1 to 49
  EXPECT_NEAR(sampled_rate(sampled(kSampledMinKeys, 24)), 24, 1e-4);
  EXPECT_EQ(sampled_rate(sampled(kSampledMinKeys - 1, 24)), 0);
  EXPECT_NEAR(sampled_rate(sampled(300, 120)), 120, 1e-3);
  EXPECT_EQ(sampled_rate(sampled(49, 12)), 0);  // keys on twos: slower than any frame rate
  // An hour into the clip float32 times are 2.4e-4 s apart, a seventieth of a frame at 60 fps: still even.
  EXPECT_NEAR(sampled_rate(sampled(61, 60, 60 * 3600)), 60, 0.01);
  gltf::Track moved = sampled(49, 24);
  moved.times[20] += 0.25 / 24;  // a key a quarter frame off the grid: keyed, not sampled
  EXPECT_EQ(sampled_rate(moved), 0);
  gltf::Track still = sampled(1, 24);
  still.times.assign(kSampledMinKeys, 1.0);  // no interval
  EXPECT_EQ(sampled_rate(still), 0);
}

// The spring fitted through sampled keys says they are sampled; one through keyed keys says nothing.
TEST(Model, ASpringThroughSampledKeysWarnsThatTheyAreSampled) {
  gltf::Asset asset;
  asset.path = "sampled.gltf";
  asset.model.nodes.resize(1);
  const std::vector<gltf::Track> tracks = {sampled(49, 24), sampled(6, 24)};
  const UnitFit f = fit_unit(asset, tracks, track_unit(tracks[0], 0, NodeSettings{}));
  ASSERT_EQ(f.method, Method::spring);
  ASSERT_EQ(f.warnings.size(), 1u);
  EXPECT_EQ(f.warnings[0].rfind("sampled.gltf: animations[-1].channels[-1]: 49 keys at 24 per second, evenly spaced: "
                                "sampled, not keyed", 0),
            0u)
      << f.warnings[0];
  EXPECT_TRUE(fit_unit(asset, tracks, track_unit(tracks[1], 1, NodeSettings{})).warnings.empty());
}

TEST(Model, StepAndConstantTracksAreKeptUnlessStepBakeIsAsked) {
  gltf::Asset asset;
  asset.model.nodes.resize(1);
  const std::vector<gltf::Track> tracks = {track_of({0, 1, 2}, gltf::Interpolation::step), track_of({3, 3, 3})};
  NodeSettings s;
  for (int i = 0; i < 2; ++i) {
    const UnitFit f = fit_unit(asset, tracks, track_unit(tracks[static_cast<size_t>(i)], i, s));
    EXPECT_TRUE(f.kept) << i;
    EXPECT_FALSE(f.fitted()) << i;
    EXPECT_EQ(f.outputs.at(0).model, nullptr) << i;
  }
  s.step = StepMode::bake;
  s.method = Method::resample;
  const UnitFit baked = fit_unit(asset, tracks, track_unit(tracks[0], 0, s));
  EXPECT_FALSE(baked.kept);
  EXPECT_NE(baked.outputs.at(0).model, nullptr);
}

// The written curve equals the held value over the hold, at its edges and just inside them; the stretches
// around it are springs that hit their keys.
TEST(Model, ASpringWithAHoldIsStitchedFromStretchesAndTheHold) {
  gltf::Asset asset;
  asset.model.nodes.resize(1);
  const std::vector<gltf::Track> tracks = {track_of({0, 1, 1, 1, 0})};
  const UnitFit f = fit_unit(asset, tracks, track_unit(tracks[0], 0, NodeSettings{}));
  ASSERT_FALSE(f.fell_back) << f.message;
  EXPECT_EQ(f.holds, 1);
  EXPECT_TRUE(f.fitted());
  ASSERT_NE(f.outputs.at(0).model, nullptr);
  std::vector<double> times = {0, 1, 1 + 1e-9, 2, 3 - 1e-9, 3, 4}, values, rates;
  f.outputs[0].model->evaluate(times, &values, &rates);
  const std::vector<double> want_y = {0, 1, 1, 1, 1, 1, 0};
  for (size_t i = 0; i < times.size(); ++i) {
    EXPECT_NEAR(values[3 * i + 1], want_y[i], 1e-9) << "t = " << times[i];
    if (times[i] >= 1 && times[i] <= 3) {
      EXPECT_EQ(values[3 * i + 1], 1.0) << "t = " << times[i];  // exactly the held value
      EXPECT_EQ(rates[3 * i + 1], 0.0) << "t = " << times[i];
    }
  }
  // Arrives and leaves at rest: the stretches' own velocity at the hold edges is zero.
  f.outputs[0].model->evaluate({1 - 1e-6, 3 + 1e-6}, &values, &rates);
  EXPECT_NEAR(rates[1], 0.0, 1e-3);
  EXPECT_NEAR(rates[4], 0.0, 1e-3);
}

// A stitched fit reports how its stretches' training ended: here every stretch trains (no stop, so no
// closed form) to its cap of 3 L-BFGS iterations.
TEST(Model, AStitchedFitReportsItsStretchesStop) {
  gltf::Asset asset;
  asset.model.nodes.resize(1);
  const std::vector<gltf::Track> tracks = {track_of({0, 1, 0.5, 1, 1, 1, 0, 0.4, 0.1})};
  NodeSettings s;
  s.fit.optimizer = fit::Optimizer::lbfgs;
  s.fit.lbfgs_iterations = 3;
  s.fit.convergence = 0;
  const UnitFit f = fit_unit(asset, tracks, track_unit(tracks[0], 0, s));
  ASSERT_FALSE(f.fell_back) << f.message;
  EXPECT_EQ(f.holds, 1);
  EXPECT_EQ(f.report.lbfgs_iterations, 2 * 3);
  EXPECT_EQ(f.report.stop, fit::kStopIterations);
  EXPECT_TRUE(f.report.windows.empty());
}

TEST(Model, StrictFailsOnMissedKeysAndFallBacksOnly) {
  EXPECT_FALSE(strict_failure(NodeStatus::ok));
  EXPECT_FALSE(strict_failure(NodeStatus::capped));
  EXPECT_FALSE(strict_failure(NodeStatus::kept));
  EXPECT_TRUE(strict_failure(NodeStatus::missed_keys));
  EXPECT_TRUE(strict_failure(NodeStatus::fell_back));
}

}  // namespace
}  // namespace pinnbake::bake
