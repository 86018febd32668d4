#include "bake/vrm.h"

#include <gtest/gtest.h>

#include <cmath>

namespace pinnbake::bake {
namespace {

// Rounding of a few double operations.
constexpr double kRounding = 1e-12;  // relative

gltf::VrmSpring spring(std::vector<gltf::VrmJoint> joints) {
  gltf::VrmSpring s;
  s.joints = std::move(joints);
  s.bakeable = true;
  return s;
}

gltf::VrmJoint joint(int node, double stiffness, double power, Eigen::Vector3d dir, double drag) {
  gltf::VrmJoint j;
  j.node = node;
  j.stiffness = stiffness;
  j.gravity_power = power;
  j.gravity_dir = dir;
  j.drag_force = drag;
  return j;
}

TEST(VrmRope, DragHalfAFrameIsSixtyLnTwoPerSecond) {
  // One bone, drag 0.5 per frame: velocity halves every 1/60 s, gamma = 60 ln 2 = 41.588830833596716 /s.
  // Gravity 2 along +x: a = 2 gamma / d = 2 x 83.177661667193432 (the tail joint's settings are unused).
  const auto s = vrm_rope_settings(spring({joint(0, 1, 2, {1, 0, 0}, 0.5), joint(1, 9, 9, {0, 0, 1}, 0.9)}), {0.1},
                                   fit::RopeSettings{});
  ASSERT_EQ(s.node_damping.size(), 2u);
  EXPECT_NEAR(s.node_damping[1], 41.588830833596716, kRounding * 41.6);
  EXPECT_NEAR(s.gravity[0], 2 * 83.177661667193432, kRounding * 166);
  EXPECT_EQ(s.gravity[1], 0);
  EXPECT_EQ(s.gravity[2], 0);
  EXPECT_TRUE(s.follow);
  EXPECT_FALSE(s.inextensible);
  // The wave speed keeps the bone within kVrmStrain under the joint's largest pull (stiffness + gravity).
  const double a = (1 + 2) * 83.177661667193432;
  EXPECT_NEAR(s.wave_speed, std::sqrt(a * 0.1 / kVrmStrain), 1e-9 * s.wave_speed);
}

TEST(VrmRope, TheOneFrameStepOfTheMappedRateIsVrmsStep) {
  // The property the mapping is built on: over one frame at 60 fps, dv/dt = a - gamma v with a = F gain
  // takes v to (1 - d) v + F, VRM's own velocity update.
  const double d = 0.4, F = 1.5, v0 = 0.7, dt = 1 / kVrmFrameRate;
  const gltf::VrmJoint j = joint(0, F, 0, {0, -1, 0}, d);
  const double a = F * vrm_gain(j), g = vrm_damping(j);
  const double v1 = a / g + (v0 - a / g) * std::exp(-g * dt);
  EXPECT_NEAR(v1, (1 - d) * v0 + F, kRounding);
}

TEST(VrmRope, NoDragIsTheFrameRateTimesTheForceAndFullDragIsCapped) {
  EXPECT_EQ(vrm_damping(joint(0, 0, 1, {0, 0, -1}, 0)), 0);
  EXPECT_EQ(vrm_gain(joint(0, 0, 1, {0, 0, -1}, 0)), kVrmFrameRate);
  EXPECT_NEAR(vrm_damping(joint(0, 0, 1, {0, -1, 0}, 1)), -kVrmFrameRate * std::log(1 - kVrmMaxDrag), kRounding * 300);
  EXPECT_TRUE(std::isfinite(vrm_gain(joint(0, 0, 1, {0, -1, 0}, 1))));
}

// Per bone: its own damping, stiffness and gravity (less the settings' mean, which the rope applies), the
// rest direction from its child's translation, the rest rotation and scale from the node.
TEST(VrmRope, JointsCarryEachBonesSettings) {
  tinygltf::Model m;
  m.nodes.resize(3);
  m.nodes[0].rotation = {0, 0, std::sin(0.25), std::cos(0.25)};
  m.nodes[1].scale = {1, 2, 0.5};
  m.nodes[1].translation = {0, 0, -0.2};
  m.nodes[2].translation = {0.3, 0, 0};
  const auto sp = spring({joint(0, 1, 0, {0, -1, 0}, 0.2), joint(1, 3, 1, {0, -1, 0}, 0.6), joint(2, 0, 0, {0, -1, 0}, 0)});
  const auto s = vrm_rope_settings(sp, {0.2, 0.3}, fit::RopeSettings{});
  const Eigen::Vector3d mean(s.gravity[0], s.gravity[1], s.gravity[2]);
  EXPECT_NEAR(mean.y(), -0.5 * (-60 * std::log(0.4)) / 0.6, kRounding * 100);
  const auto j = vrm_joints(m, sp, mean);
  ASSERT_EQ(j.size(), 2u);
  EXPECT_NEAR(j[0].damping, -60 * std::log(0.8), kRounding * 20);
  EXPECT_NEAR(j[1].stiffness, 3 * (-60 * std::log(0.4)) / 0.6, kRounding * 500);
  EXPECT_NEAR((j[0].gravity + mean).norm(), 0, kRounding * 100);  // joint 0 has no gravity of its own
  EXPECT_EQ(j[0].axis, Eigen::Vector3d(0, 0, -1));
  EXPECT_EQ(j[1].axis, Eigen::Vector3d(1, 0, 0));
  EXPECT_NEAR(j[0].rest_local.z(), std::sin(0.25), kRounding);
  // The node's scale (the runtime's bone frames carry it).
  EXPECT_EQ(j[0].rest_scale, Eigen::Vector3d::Ones());
  EXPECT_EQ(j[1].rest_scale, Eigen::Vector3d(1, 2, 0.5));
}

TEST(VrmRope, OtherSettingsAreKept) {
  fit::RopeSettings base;
  base.window = 0.125;
  base.points = 20;
  const auto s = vrm_rope_settings(spring({joint(0, 1, 0, {0, -1, 0}, 0.5), joint(1, 0, 0, {0, -1, 0}, 0)}), {0.1}, base);
  EXPECT_EQ(s.window, 0.125);
  EXPECT_EQ(s.points, 20);
}

TEST(VrmRope, SpringFromFindsABakeableSpringByItsFirstJoint) {
  std::vector<gltf::VrmSpring> all = {spring({joint(3, 1, 0, {0, -1, 0}, 0.5), joint(4, 1, 0, {0, -1, 0}, 0.5)}),
                                      spring({joint(5, 1, 0, {0, -1, 0}, 0.5), joint(6, 1, 0, {0, -1, 0}, 0.5)})};
  all[1].index = 1;
  EXPECT_EQ(spring_from(all, 5), &all[1]);
  EXPECT_EQ(spring_from(all, 4), nullptr);
  all[1].bakeable = false;
  EXPECT_EQ(spring_from(all, 5), nullptr);
}

}  // namespace
}  // namespace pinnbake::bake
