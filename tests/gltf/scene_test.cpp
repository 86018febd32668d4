#include "gltf/scene.h"

#include <gtest/gtest.h>

#include <cstdlib>

#include <Eigen/Geometry>

namespace pinnbake::gltf {
namespace {

// 0 -> 1 -> 2 -> {3, 4}, 4 -> 5; 6 alone.
tinygltf::Model tree() {
  tinygltf::Model m;
  m.nodes.resize(7);
  for (size_t i = 0; i < m.nodes.size(); ++i) m.nodes[i].name = "n" + std::to_string(i);
  m.nodes[0].children = {1};
  m.nodes[1].children = {2};
  m.nodes[2].children = {3, 4};
  m.nodes[4].children = {5};
  m.nodes[1].translation = {0, -0.25, 0};
  m.nodes[2].translation = {0, -0.25, 0};
  m.nodes[0].translation = {1, 2, 3};
  m.nodes[0].rotation = {0, 0, std::sin(M_PI / 4), std::cos(M_PI / 4)};  // 90 degrees about z
  return m;
}

TEST(Scene, ParentsOfATree) {
  EXPECT_EQ(parents(tree()), (std::vector<int>{-1, 0, 1, 2, 2, 4, -1}));
}

TEST(Scene, RestWorldMatrixComposesAncestors) {
  // n2 sits 0.5 below n0 in n0's frame; n0 turns -y into +x and sits at (1, 2, 3).
  const Eigen::Vector4d p = rest_world_matrix(tree(), 2).col(3);
  EXPECT_NEAR(p[0], 1.5, 1e-12);
  EXPECT_NEAR(p[1], 2, 1e-12);
  EXPECT_NEAR(p[2], 3, 1e-12);
}

TEST(Scene, ChainsFollowSingleChildrenAndStopAtBranches) {
  const tinygltf::Model m = tree();
  EXPECT_EQ(chain_from(m, 0), (std::vector<int>{0, 1, 2}));
  EXPECT_EQ(chain_from(m, 0, "n5"), (std::vector<int>{0, 1, 2, 4, 5}));
  EXPECT_EQ(chain_from(m, 0, "n1"), (std::vector<int>{0, 1}));
  EXPECT_EQ(chain_from(m, 4), (std::vector<int>{4, 5}));
  EXPECT_EQ(chain_from(m, 6), (std::vector<int>{6}));
}

TEST(Scene, ChainWalkOfALoopIsBounded) {
  tinygltf::Model m = tree();
  m.nodes[5].children = {0};  // malformed: a loop
  EXPECT_LE(chain_from(m, 4).size(), m.nodes.size() + 1);
  EXPECT_EQ(find_node(m, "n3"), 3);
  EXPECT_EQ(find_node(m, "missing"), -1);
}

// Eigen's FromTwoVectors is the reference: the same bits in the general case.
TEST(Scene, ShortestArcMatchesEigenAndRotatesUOntoD) {
  std::srand(7);
  for (int k = 0; k < 200; ++k) {
    const Eigen::Vector3d u = Eigen::Vector3d::Random() * 3, d = Eigen::Vector3d::Random() * 0.5;
    const Eigen::Vector4d a = shortest_arc(u, d);
    const Eigen::Quaterniond e = Eigen::Quaterniond::FromTwoVectors(u, d);
    EXPECT_EQ(a, Eigen::Vector4d(e.x(), e.y(), e.z(), e.w())) << k;
  }
}

TEST(Scene, ShortestArcOfOppositeDirectionsIsAHalfTurn) {
  for (const Eigen::Vector3d& u : {Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(0, -2, 0), Eigen::Vector3d(0.3, 0.4, -5)}) {
    const Eigen::Vector4d a = shortest_arc(u, -u);
    const Eigen::Quaterniond q(a.w(), a.x(), a.y(), a.z());
    EXPECT_NEAR(q.norm(), 1, 1e-15);
    EXPECT_NEAR(a.w(), 0, 1e-15);
    EXPECT_LT((q * u.normalized() + u.normalized()).norm(), 1e-15);
  }
}

TEST(Scene, ShortestArcOfEqualDirectionsIsTheIdentity) {
  const Eigen::Vector4d a = shortest_arc(Eigen::Vector3d(0, 2, 0), Eigen::Vector3d(0, 5, 0));
  EXPECT_EQ(a, Eigen::Vector4d(0, 0, 0, 1));
}

}  // namespace
}  // namespace pinnbake::gltf
