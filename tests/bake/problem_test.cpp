#include "bake/problem.h"

#include <gtest/gtest.h>

#include "gltf/scene.h"
#include "gltf/synthetic.h"
#include "test_util.h"

namespace pinnbake::bake {
namespace {

using nlohmann::json;

gltf::Track cubic_track() {
  gltf::Track t;
  t.animation = 0;
  t.channel = 0;
  t.node = 0;
  t.interpolation = gltf::Interpolation::cubic;
  t.times = {0, 1, 2};
  t.values = {0, 0, 0, 1, 1, 1, 2, 0, 0};
  t.in_tangents = {9, 9, 9, 1, 0, 0, 0, 0, 3};
  t.out_tangents = {1, 2, 3, 1, 0, 0, 7, 7, 7};
  return t;
}

gltf::Asset one_node(const test::TempDir& dir) {
  test::Gltf g;
  g.node({{"name", "N"}});
  g.write_embedded(dir / "n.gltf");
  return gltf::load((dir / "n.gltf").string());
}

TEST(Problem, CubicTangentsBecomeVelocityKeys) {
  test::TempDir dir;
  const gltf::Asset a = one_node(dir);
  NodeSettings s;
  Diagnostics d;
  const fit::Problem p = make_problem(a, cubic_track(), s, d);
  ASSERT_EQ(p.keys.size(), 3u);
  EXPECT_EQ(p.start, 0);
  EXPECT_EQ(p.end, 2);
  ASSERT_TRUE(p.keys[0].velocity && p.keys[1].velocity && p.keys[2].velocity);
  EXPECT_EQ(*p.keys[0].velocity, Eigen::Vector3d(1, 2, 3));  // first key: out-tangent
  EXPECT_EQ(*p.keys[1].velocity, Eigen::Vector3d(1, 0, 0));  // inner: in == out
  EXPECT_EQ(*p.keys[2].velocity, Eigen::Vector3d(0, 0, 3));  // last key: in-tangent
  EXPECT_TRUE(d.warnings.empty());
  EXPECT_EQ(*p.keys[1].position, Eigen::Vector3d(1, 1, 1));
}

TEST(Problem, DifferingTangentsAreAveragedWithAWarning) {
  test::TempDir dir;
  const gltf::Asset a = one_node(dir);
  gltf::Track t = cubic_track();
  t.out_tangents[3] = 3;  // key 1: in (1,0,0), out (3,0,0)
  NodeSettings s;
  Diagnostics d;
  const fit::Problem p = make_problem(a, t, s, d);
  EXPECT_EQ(*p.keys[1].velocity, Eigen::Vector3d(2, 0, 0));
  ASSERT_EQ(d.warnings.size(), 1u);
  EXPECT_NE(d.warnings[0].find("animations[0].channels[0]"), std::string::npos);
}

TEST(Problem, VelocityKeysOffOrNotCubic) {
  test::TempDir dir;
  const gltf::Asset a = one_node(dir);
  NodeSettings s;
  s.velocity_keys = VelocityKeys::off;
  Diagnostics d;
  EXPECT_FALSE(make_problem(a, cubic_track(), s, d).keys[0].velocity);
  gltf::Track linear = cubic_track();
  linear.interpolation = gltf::Interpolation::linear;
  s.velocity_keys = VelocityKeys::on;
  EXPECT_FALSE(make_problem(a, linear, s, d).keys[0].velocity);
  EXPECT_EQ(d.warnings.size(), 1u);  // "on" for a track without tangents says so
}

TEST(Problem, AnchorNodeIsExpressedInTheParentSpace) {
  // Root R: T(1,2,3) S(2); R -> P: T(0,1,0) -> B (baked); R -> A: T(1,0,0) (anchor).
  // A in world: (1,2,3) + 2 (1,0,0) = (3,2,3); P's world: R T(0,1,0); A in P space: T(0,-1,0) (1,0,0) = (1,-1,0).
  test::TempDir dir;
  test::Gltf g;
  g.node({{"name", "R"}, {"translation", {1, 2, 3}}, {"scale", {2, 2, 2}}, {"children", {1, 3}}});
  g.node({{"name", "P"}, {"translation", {0, 1, 0}}, {"children", {2}}});
  g.node({{"name", "B"}});
  g.node({{"name", "A"}, {"matrix", {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 1, 0, 0, 1}}});
  g.write_embedded(dir / "h.gltf");
  const gltf::Asset a = gltf::load((dir / "h.gltf").string());
  gltf::Track t = cubic_track();
  t.node = 2;
  NodeSettings s;
  apply_setting(s, "anchor", "node:A", "--anchor");
  Diagnostics d;
  make_problem(a, t, s, d);
  EXPECT_NEAR(s.fit.anchor[0], 1, 1e-15);
  EXPECT_NEAR(s.fit.anchor[1], -1, 1e-15);
  EXPECT_NEAR(s.fit.anchor[2], 0, 1e-15);
  EXPECT_EQ(s.fit.anchor_mode, fit::AnchorMode::point);
  const Eigen::Vector4d aw = gltf::rest_world_matrix(a.model, 3).col(3);
  EXPECT_EQ(aw.head<3>(), Eigen::Vector3d(3, 2, 3));

  apply_setting(s, "anchor", "node:Nobody", "--anchor");
  EXPECT_NE(test::error_message([&] { make_problem(a, t, s, d); }, Exit::bad_input).find("anchor node 'Nobody' does not exist"),
            std::string::npos);
}

}  // namespace
}  // namespace pinnbake::bake
