#include "bake/rope.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "gltf/extract.h"
#include "physics/chain.h"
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

// Regression (hostile input): a clip of 2e21 s, or a --rope-window of 1e-9 s from a node's extras, was
// integrated and trained until memory ran out; a wave speed of 1e7 m/s ended in an internal error. The
// per-run limits are checked before anything is integrated.
TEST(Rope, ChainsPastTheCostLimitsAreBadInput) {
  const Chain c;
  NodeSettings s;
  s.max_chain_seconds = 1;
  EXPECT_EQ(test::error_message([&] { quick_fit(c, RopeOutput::rotation, s); }, Exit::bad_input),
            c.asset.path + ": nodes[1] 'RopeTop': a chain over 2 s exceeds --max-chain-seconds 1");
  s = NodeSettings{};
  s.max_rope_windows = 7;  // 2 s in windows of 0.25 s
  EXPECT_EQ(test::error_message([&] { quick_fit(c, RopeOutput::rotation, s); }, Exit::bad_input),
            c.asset.path + ": nodes[1] 'RopeTop': 8 windows of --rope-window 0.25 s exceed --max-rope-windows 7");
  s.max_rope_windows = 8;
  s.max_chain_seconds = 2;
  EXPECT_FALSE(quick_fit(c, RopeOutput::rotation, s).fell_back);
  // The fit's own refusals name the file and the chain.
  s.rope.wave_speed = 1e7;
  EXPECT_EQ(test::error_message([&] { quick_fit(c, RopeOutput::rotation, s); }, Exit::bad_input),
            c.asset.path + ": nodes[1] 'RopeTop': rope: 2 s at wave speed 1e+07 m/s is 6.4e+09 integration steps x nodes, "
                           "more than 5e+07 (the wave speed sets the step)");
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

// End to end through the bake: translation keys on every link of rope_chain.gltf (STEP tracks in the top's
// animation, each key the link's place in the integrator's chain at c = 30 m/s, gamma = 2/s, driven by the
// top as glTF plays it) reach the fit as world-space node keys; learning from 50 m/s and 1/s finds the
// truth (fit/rope_fit_test.cpp measures 30.005 and 2.005 for the same keys) and the written translations
// put every link on its keys.
TEST(Rope, LearnsWaveSpeedAndDampingFromTranslationKeysOnTheChain) {
  Chain c;
  NodeSettings s;
  const std::vector<int> chain = rope_chain(c.asset, c.tracks[0].node, s);
  ASSERT_EQ(chain.size(), 8u);
  physics::ChainSpec truth;
  truth.wave_speed = 30;
  truth.damping = 2;
  const std::vector<std::vector<Eigen::Vector3d>> rest = chain_world_positions(c.asset, c.tracks, 0, chain, {0.0});
  const std::vector<int> top{chain[0]};
  constexpr double h = 1e-6;  // bake/rope.cpp's velocity step
  // The start state as the bake reads it: the rest pose, every link moving with the top (the links' STEP
  // tracks hold their first key until the next).
  const auto top_start = chain_world_positions(c.asset, c.tracks, 0, top, {0.0, h});
  physics::ChainState start;
  start.x = rest[0];
  start.v.assign(chain.size(), (top_start[1][0] - top_start[0][0]) / h);
  for (std::size_t i = 1; i < chain.size(); ++i) truth.rest.push_back((start.x[i] - start.x[i - 1]).norm());
  const physics::TopMotion motion = [&](double t, Eigen::Vector3d* x, Eigen::Vector3d* v) {
    const auto w = chain_world_positions(c.asset, c.tracks, 0, top, {t - h, t, t + h});
    *x = w[1][0];
    *v = (w[2][0] - w[0][0]) / (2 * h);
  };
  std::vector<double> times;
  for (int k = 0; k <= 16; ++k) times.push_back(0.125 * k);
  const std::vector<physics::ChainState> ref = physics::simulate_chain(truth, start, motion, 0, times);
  for (std::size_t i = 1; i < chain.size(); ++i) {
    gltf::Track t = c.tracks[0];
    t.node = chain[i];
    t.path = gltf::Path::translation;
    t.interpolation = gltf::Interpolation::step;
    t.channel = -1;
    t.times = times;
    t.values.clear();
    for (std::size_t k = 0; k < times.size(); ++k) {
      const Eigen::Vector3d local = k == 0 ? Eigen::Vector3d(start.x[i] - start.x[i - 1]) : Eigen::Vector3d(ref[k].x[i] - ref[k].x[i - 1]);
      t.values.insert(t.values.end(), local.data(), local.data() + 3);
    }
    c.tracks.push_back(t);
  }
  s.method = Method::rope;
  s.rope_output = RopeOutput::translation;
  s.rope.wave_speed = 50;
  s.rope.damping = 1;
  s.rope.learn_wave_speed = s.rope.learn_damping = true;
  s.fit.diagnostics = false;
  FitUnit u = track_unit(c.tracks[0], 0, s);
  u.nodes = chain;
  const UnitFit f = fit_unit(c.asset, c.tracks, u);
  ASSERT_FALSE(f.fell_back) << f.message;
  const fit::Parameter* wave = f.report.parameter("wave_speed");
  const fit::Parameter* damping = f.report.parameter("damping");
  ASSERT_TRUE(wave && damping);
  std::printf("learned through the bake: c = %.3f m/s (truth 30), gamma = %.3f /s (truth 2)\n", wave->value[0], damping->value[0]);
  EXPECT_TRUE(wave->learned);
  EXPECT_TRUE(damping->learned);
  EXPECT_NEAR(wave->value[0], 30, 0.3);
  EXPECT_NEAR(damping->value[0], 2, 0.1);
  // The written translations (links 1..7, each in its parent's space) put every link on its keys.
  ASSERT_EQ(f.outputs.size(), 7u);
  const std::vector<double> key_times(times.begin() + 1, times.end());
  std::vector<std::vector<double>> local(7);
  for (std::size_t i = 0; i < 7; ++i) f.outputs[i].model->evaluate(key_times, &local[i], nullptr);
  double worst = 0;
  for (std::size_t k = 0; k < key_times.size(); ++k) {
    Eigen::Vector3d x, v;
    motion(key_times[k], &x, &v);
    for (std::size_t i = 0; i < 7; ++i) {
      x += Eigen::Vector3d(local[i][3 * k], local[i][3 * k + 1], local[i][3 * k + 2]);
      worst = std::max(worst, (x - ref[k + 1].x[i + 1]).norm());
    }
  }
  EXPECT_LT(worst, 1e-6);
}

}  // namespace
}  // namespace pinnbake::bake
