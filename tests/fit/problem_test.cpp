#include "fit/problem.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"

namespace pinnbake::fit {
namespace {

Problem clip(double start, double end) {
  Problem p;
  p.start = start;
  p.end = end;
  return p;
}

// Position keys: the bounding box's middle; the scale is the largest of its half extent and the keys'
// distance from the anchor.
TEST(Scaling, PositionKeysSpanTheUnitProblem) {
  Problem p = clip(1, 3);
  p.keys.push_back(Key{1, Eigen::Vector3d(1, 0, 0), std::nullopt});
  p.keys.push_back(Key{3, Eigen::Vector3d(3, 2, 0), std::nullopt});
  const Scaling s = make_scaling(p, Eigen::Vector3d::Zero());
  EXPECT_EQ(s.t0, 1);
  EXPECT_EQ(s.T, 2);
  EXPECT_EQ(s.center, Eigen::Vector3d(2, 1, 0));
  EXPECT_DOUBLE_EQ(s.S, std::sqrt(13.0));  // |(3, 2, 0) - anchor|
}

// Velocity-only keys: no position to centre on, so the anchor is the centre; the scale is the distance
// the fastest key covers per radian of a one-period clip, |v| T / (2 pi).
TEST(Scaling, VelocityOnlyKeysCentreOnTheAnchor) {
  Problem p = clip(0, 2);
  p.keys.push_back(Key{0, std::nullopt, Eigen::Vector3d(0, 3, 4)});
  p.keys.push_back(Key{2, std::nullopt, Eigen::Vector3d(1, 0, 0)});
  const Eigen::Vector3d anchor(0.5, -1, 2);
  const Scaling s = make_scaling(p, anchor);
  EXPECT_EQ(s.center, anchor);
  EXPECT_DOUBLE_EQ(s.S, 5 * 2 / (2 * M_PI));
  const std::vector<UnitKey> u = unit_keys(p, s);
  ASSERT_EQ(u.size(), 2u);
  EXPECT_FALSE(u[0].has_position);
  EXPECT_TRUE(u[0].has_velocity);
  EXPECT_EQ(u[0].y, Eigen::Vector3d::Zero());
  EXPECT_LE((u[0].v - Eigen::Vector3d(0, 3, 4) * (s.T / s.S)).norm(), 1e-15);
  EXPECT_DOUBLE_EQ(u[1].tau, 1.0);
}

// Mixed keys: only the keys with a position set the centre.
TEST(Scaling, MixedKeysCentreOnThePositionKeys) {
  Problem p = clip(0, 1);
  p.keys.push_back(Key{0, Eigen::Vector3d(2, 2, 2), std::nullopt});
  p.keys.push_back(Key{0.5, std::nullopt, Eigen::Vector3d(0.1, 0, 0)});
  p.keys.push_back(Key{1, Eigen::Vector3d(4, 2, 2), Eigen::Vector3d::Zero()});
  const Scaling s = make_scaling(p, Eigen::Vector3d::Zero());
  EXPECT_EQ(s.center, Eigen::Vector3d(3, 2, 2));
  const std::vector<UnitKey> u = unit_keys(p, s);
  EXPECT_TRUE(u[0].has_position && !u[0].has_velocity);
  EXPECT_TRUE(!u[1].has_position && u[1].has_velocity);
  EXPECT_TRUE(u[2].has_position && u[2].has_velocity);
  EXPECT_LE((s.x(u[2].y) - Eigen::Vector3d(4, 2, 2)).norm(), 1e-15);
}

TEST(CheckProblem, RejectsAKeyWithNeitherPositionNorVelocity) {
  Problem p = clip(0, 1);
  p.keys.push_back(Key{0, Eigen::Vector3d::Zero(), std::nullopt});
  p.keys.push_back(Key{1, std::nullopt, std::nullopt});
  try {
    check_problem(p);
    FAIL() << "accepted a key with neither";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), Exit::bad_input);
    EXPECT_NE(std::string(e.what()).find("key 1"), std::string::npos) << e.what();
  }
  p.keys[1].velocity = Eigen::Vector3d(1, 0, 0);
  EXPECT_NO_THROW(check_problem(p));
  p.keys[1].velocity = Eigen::Vector3d(NAN, 0, 0);
  EXPECT_THROW(check_problem(p), Error);
}

}  // namespace
}  // namespace pinnbake::fit
