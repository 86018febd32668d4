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
  // Stiffness 1 along the rest direction -y, gravity 2 along +x: F = (2, -1, 0) per second, and
  // a = F gamma / d = F 83.177661667193432.
  const auto s = vrm_rope_settings(spring({joint(0, 1, 2, {1, 0, 0}, 0.5), joint(1, 9, 9, {0, 0, 1}, 0.9)}),
                                   Eigen::Vector3d(0, -1, 0), fit::RopeSettings{});
  EXPECT_NEAR(s.damping, 41.588830833596716, kRounding * 41.6);
  EXPECT_NEAR(s.gravity[0], 2 * 83.177661667193432, kRounding * 166);
  EXPECT_NEAR(s.gravity[1], -83.177661667193432, kRounding * 83);
  EXPECT_EQ(s.gravity[2], 0);  // the tail joint's settings are unused
  EXPECT_TRUE(s.inextensible);
}

TEST(VrmRope, TheOneFrameStepOfTheMappedRateIsVrmsStep) {
  // The property the mapping is built on: over one frame at 60 fps, dv/dt = a - gamma v takes v to
  // (1 - d) v + F, VRM's own velocity update.
  const double d = 0.4, F = 1.5, v0 = 0.7, dt = 1 / kVrmFrameRate;
  const auto s = vrm_rope_settings(spring({joint(0, F, 0, {0, -1, 0}, d), joint(1, 0, 0, {0, -1, 0}, 0)}),
                                   Eigen::Vector3d(0, -1, 0), fit::RopeSettings{});
  const double a = -s.gravity[1], g = s.damping;
  const double v1 = a / g + (v0 - a / g) * std::exp(-g * dt);
  EXPECT_NEAR(v1, (1 - d) * v0 + F, kRounding);
}

TEST(VrmRope, NoDragIsTheFrameRateTimesTheForceAndFullDragIsCapped) {
  auto s = vrm_rope_settings(spring({joint(0, 0, 1, {0, 0, -1}, 0), joint(1, 0, 0, {0, -1, 0}, 0)}), Eigen::Vector3d(0, -1, 0),
                             fit::RopeSettings{});
  EXPECT_EQ(s.damping, 0);
  EXPECT_EQ(s.gravity[2], -kVrmFrameRate);
  s = vrm_rope_settings(spring({joint(0, 0, 1, {0, -1, 0}, 1), joint(1, 0, 0, {0, -1, 0}, 0)}), Eigen::Vector3d(0, -1, 0),
                        fit::RopeSettings{});
  EXPECT_NEAR(s.damping, -kVrmFrameRate * std::log(1 - kVrmMaxDrag), kRounding * 300);
  EXPECT_TRUE(std::isfinite(s.gravity[1]));
}

TEST(VrmRope, ChainValuesAreTheMeanOverTheBones) {
  // Two bones with drag 0.2 and 0.6: mean 0.4; stiffness 1 and 3: mean 2; no gravity. Rest direction +z.
  const auto s = vrm_rope_settings(
      spring({joint(0, 1, 0, {0, -1, 0}, 0.2), joint(1, 3, 0, {0, -1, 0}, 0.6), joint(2, 0, 0, {0, -1, 0}, 0)}),
      Eigen::Vector3d(0, 0, 1), fit::RopeSettings{});
  const double gamma = -60 * std::log(0.6);  // 30.649537425959...
  EXPECT_NEAR(s.damping, gamma, kRounding * 31);
  EXPECT_NEAR(s.gravity[2], 2 * gamma / 0.4, kRounding * 160);
  EXPECT_EQ(s.gravity[0], 0);
}

TEST(VrmRope, OtherSettingsAreKept) {
  fit::RopeSettings base;
  base.window = 0.125;
  base.points = 20;
  const auto s = vrm_rope_settings(spring({joint(0, 1, 0, {0, -1, 0}, 0.5), joint(1, 0, 0, {0, -1, 0}, 0)}),
                                   Eigen::Vector3d(0, -1, 0), base);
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
