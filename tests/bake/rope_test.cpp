#include "bake/rope.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "gltf/extract.h"
#include "test_util.h"

namespace pinnbake::bake {
namespace {

struct Chain {
  gltf::Asset asset = gltf::load(test::testdata("rope_chain.gltf").string());
  std::vector<gltf::Track> tracks = gltf::extract_tracks(asset);
};

// A short fit (the physics is tested in fit/rope_fit_test.cpp): what the bake makes of it.
UnitFit quick_fit(const Chain& c, RopeOutput mode, NodeSettings s = {}) {
  s.method = Method::rope;
  s.rope_output = mode;
  s.fit.lbfgs_iterations = 20;
  FitUnit u = track_unit(c.tracks[0], 0, s);
  u.nodes = rope_chain(c.asset, c.tracks[0].node, s);
  return fit_unit(c.asset, c.tracks, u);
}

// Rotation output: every bone but the last swings, bone lengths stay 0.25 m, new channels in the top's
// animation; the report names the chain.
TEST(Rope, RotationOutputKeepsBoneLengths) {
  const Chain c;
  const UnitFit f = quick_fit(c, RopeOutput::rotation);
  ASSERT_FALSE(f.fell_back) << f.message;
  EXPECT_EQ(f.method, Method::rope);
  ASSERT_EQ(f.outputs.size(), 7u);
  EXPECT_NE(f.message.find("RopeTop, RopeLink1"), std::string::npos);
  const std::vector<double> times = {0.3, 1.1, 1.9};
  std::vector<std::vector<Eigen::Quaterniond>> q(f.outputs.size());
  for (std::size_t k = 0; k < f.outputs.size(); ++k) {
    EXPECT_EQ(f.outputs[k].track, -1);
    EXPECT_EQ(f.outputs[k].added.path, gltf::Path::rotation);
    EXPECT_EQ(f.outputs[k].added.animation, c.tracks[0].animation);
    std::vector<double> v;
    f.outputs[k].model->evaluate(times, &v, nullptr);
    for (std::size_t j = 0; j < times.size(); ++j) q[k].push_back(Eigen::Quaterniond(v[4 * j + 3], v[4 * j], v[4 * j + 1], v[4 * j + 2]));
  }
  // World positions from the rotations and the rest translations (0, -0.25, 0).
  for (std::size_t j = 0; j < times.size(); ++j) {
    Eigen::Quaterniond R = Eigen::Quaterniond::Identity();
    bool swung = false;
    for (std::size_t k = 0; k < q.size(); ++k) {
      EXPECT_NEAR(q[k][j].norm(), 1, 1e-12);
      R = R * q[k][j];
      const Eigen::Vector3d seg = R * Eigen::Vector3d(0, -0.25, 0);
      EXPECT_NEAR(seg.norm(), 0.25, 1e-12);
      swung = swung || std::abs(seg.x()) > 1e-3;
    }
    EXPECT_TRUE(swung) << "t = " << times[j];
  }
}

// Translation output: every node below the top, in its parent's space (the parent unanimated in rotation).
TEST(Rope, TranslationOutputPutsNodesOnTheRope) {
  const Chain c;
  const UnitFit f = quick_fit(c, RopeOutput::translation);
  ASSERT_FALSE(f.fell_back) << f.message;
  ASSERT_EQ(f.outputs.size(), 7u);
  std::vector<double> v;
  f.outputs[0].model->evaluate({0.0}, &v, nullptr);
  // At t = 0 the chain is its input pose: link 1 is 0.25 m below the top.
  EXPECT_NEAR(v[0], 0, 1e-9);
  EXPECT_NEAR(v[1], -0.25, 1e-9);
  EXPECT_NEAR(v[2], 0, 1e-9);
}

// rope_chain.gltf keys only its top: learning is asked for, a warning names the node and each parameter,
// and the report gives the given values, not learned.
TEST(Rope, LearningWithoutKeysBelowTheTopWarnsAndHoldsTheValues) {
  const Chain c;
  NodeSettings s;
  s.rope.learn_wave_speed = s.rope.learn_damping = true;
  s.rope.wave_speed = 40;
  const UnitFit f = quick_fit(c, RopeOutput::rotation, s);
  ASSERT_FALSE(f.fell_back) << f.message;
  ASSERT_EQ(f.warnings.size(), 2u);
  EXPECT_NE(f.warnings[0].find("RopeTop"), std::string::npos) << f.warnings[0];
  EXPECT_NE(f.warnings[0].find("rope-learn-wave-speed"), std::string::npos) << f.warnings[0];
  EXPECT_NE(f.warnings[1].find("rope-learn-damping"), std::string::npos) << f.warnings[1];
  const fit::Parameter* wave = f.report.parameter("wave_speed");
  ASSERT_TRUE(wave);
  EXPECT_FALSE(wave->learned);
  EXPECT_EQ(wave->value[0], 40);
  EXPECT_FALSE(f.report.parameter("damping")->learned);
}

}  // namespace
}  // namespace pinnbake::bake
