#include "gltf/scene.h"

#include <Eigen/Geometry>

namespace pinnbake::gltf {

std::vector<int> parents(const tinygltf::Model& model) {
  std::vector<int> p(model.nodes.size(), -1);
  for (size_t i = 0; i < model.nodes.size(); ++i)
    for (int c : model.nodes[i].children)
      if (c >= 0 && static_cast<size_t>(c) < p.size()) p[static_cast<size_t>(c)] = static_cast<int>(i);
  return p;
}

Eigen::Matrix4d local_matrix(const tinygltf::Node& n) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  if (n.matrix.size() == 16) {
    for (int c = 0; c < 4; ++c)
      for (int r = 0; r < 4; ++r) m(r, c) = n.matrix[static_cast<size_t>(4 * c + r)];  // column-major
    return m;
  }
  Eigen::Affine3d a = Eigen::Affine3d::Identity();
  if (n.translation.size() == 3) a.translate(Eigen::Vector3d(n.translation[0], n.translation[1], n.translation[2]));
  if (n.rotation.size() == 4)
    a.rotate(Eigen::Quaterniond(n.rotation[3], n.rotation[0], n.rotation[1], n.rotation[2]).normalized());
  if (n.scale.size() == 3) a.scale(Eigen::Vector3d(n.scale[0], n.scale[1], n.scale[2]));
  return a.matrix();
}

Eigen::Matrix4d rest_world_matrix(const tinygltf::Model& model, int node) {
  const std::vector<int> p = parents(model);
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  size_t steps = 0;
  for (int n = node; n >= 0 && steps <= p.size(); n = p[static_cast<size_t>(n)], ++steps)
    m = local_matrix(model.nodes[static_cast<size_t>(n)]) * m;
  return m;
}

int find_node(const tinygltf::Model& model, const std::string& name) {
  for (size_t i = 0; i < model.nodes.size(); ++i)
    if (model.nodes[i].name == name) return static_cast<int>(i);
  return -1;
}

namespace {

// True when `end` is `from` or below it.
bool leads_to(const tinygltf::Model& model, int from, int end, size_t budget) {
  if (from == end) return true;
  if (budget == 0 || from < 0 || static_cast<size_t>(from) >= model.nodes.size()) return false;
  for (int c : model.nodes[static_cast<size_t>(from)].children)
    if (leads_to(model, c, end, budget - 1)) return true;
  return false;
}

}  // namespace

std::vector<int> chain_from(const tinygltf::Model& model, int top, const std::string& end) {
  const int end_node = end.empty() ? -1 : find_node(model, end);
  std::vector<int> chain;
  const size_t N = model.nodes.size();
  for (int n = top; n >= 0 && static_cast<size_t>(n) < N && chain.size() <= N;) {
    chain.push_back(n);
    if (n == end_node) break;
    const std::vector<int>& kids = model.nodes[static_cast<size_t>(n)].children;
    int next = -1;
    if (kids.size() == 1) next = kids[0];
    else if (end_node >= 0)
      for (int c : kids)
        if (leads_to(model, c, end_node, N)) next = c;
    n = next;
  }
  return chain;
}

// Eigen's formula for the general case (Quaternion::FromTwoVectors, same bits); Eigen's own finds the
// half turn's axis with a 2x3 SVD, which cost bake/rope.cpp two thirds of its compile time.
Eigen::Vector4d shortest_arc(const Eigen::Vector3d& u, const Eigen::Vector3d& d) {
  const Eigen::Vector3d v0 = u.normalized(), v1 = d.normalized();
  const double c = v1.dot(v0);
  if (c < -1 + Eigen::NumTraits<double>::dummy_precision()) {
    const Eigen::Vector3d other = std::abs(v0.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
    const Eigen::Vector3d axis = v0.cross(other).normalized();
    return Eigen::Vector4d(axis.x(), axis.y(), axis.z(), 0);
  }
  const double s = std::sqrt((1 + c) * 2), inv = 1 / s;
  const Eigen::Vector3d v = v0.cross(v1) * inv;
  return Eigen::Vector4d(v.x(), v.y(), v.z(), s * 0.5);
}

}  // namespace pinnbake::gltf
