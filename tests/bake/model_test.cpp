#include "bake/model.h"

#include <gtest/gtest.h>

#include <cmath>

#include "gltf/evaluate.h"
#include "gltf/extract.h"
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
  // The Hermite curve's rate is close to the spring's x'(t) between knots 0.5 s apart.
  const auto x1 = testdata::appendix_a.velocity(1.25);
  for (int j = 0; j < 3; ++j) EXPECT_NEAR(r[j], x1[j], 2e-2) << j;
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

// The rotational spring on rotation tracks (issue 12); STEP rotations stay STEP (resampled, kept).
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

}  // namespace
}  // namespace pinnbake::bake
