#include "bake/problem.h"

#include <Eigen/Geometry>
#include <cmath>

#include "bake/select.h"

namespace pinnbake::bake {

namespace {

// Tangents that differ by more than this (relative to their size) are a deliberate kink.
constexpr double kTangentMismatch = 1e-6;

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

int find_node(const tinygltf::Model& model, const std::string& name) {
  for (size_t i = 0; i < model.nodes.size(); ++i)
    if (model.nodes[i].name == name) return static_cast<int>(i);
  return -1;
}

}  // namespace

Eigen::Matrix4d rest_world_matrix(const tinygltf::Model& model, int node) {
  const std::vector<int> p = parents(model);
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  // Bounded walk: a malformed file with a cycle in children must not hang the bake.
  size_t steps = 0;
  for (int n = node; n >= 0 && steps <= p.size(); n = p[static_cast<size_t>(n)], ++steps)
    m = local_matrix(model.nodes[static_cast<size_t>(n)]) * m;
  return m;
}

bool uses_velocity_keys(const gltf::Track& track, const NodeSettings& settings) {
  if (track.interpolation != gltf::Interpolation::cubic) return false;
  return settings.velocity_keys != VelocityKeys::off;
}

fit::Problem make_problem(const gltf::Asset& asset, const gltf::Track& track, NodeSettings& settings,
                          Diagnostics& diagnostics) {
  if (!settings.anchor_node.empty()) {
    const int a = find_node(asset.model, settings.anchor_node);
    if (a < 0)
      fail(Exit::bad_input, asset.path + ": " + node_label(asset, track.node) + ": anchor node '" +
                                settings.anchor_node + "' does not exist");
    const std::vector<int> p = parents(asset.model);
    const int parent = p[static_cast<size_t>(track.node)];
    Eigen::Matrix4d to_parent = Eigen::Matrix4d::Identity();
    if (parent >= 0) to_parent = rest_world_matrix(asset.model, parent).inverse();
    const Eigen::Vector4d w = to_parent * rest_world_matrix(asset.model, a).col(3);
    settings.fit.anchor = {w[0] / w[3], w[1] / w[3], w[2] / w[3]};
  }
  const bool velocities = uses_velocity_keys(track, settings);
  if (settings.velocity_keys == VelocityKeys::on && track.interpolation != gltf::Interpolation::cubic)
    diagnostics.warn(asset.path + ": " + track.where() + ": --velocity-keys on, but the track is " +
                     gltf::to_string(track.interpolation) + " and has no tangents");
  fit::Problem pr;
  const int n = track.key_count();
  pr.start = track.times.front();
  pr.end = track.times.back();
  bool kink = false;
  for (int k = 0; k < n; ++k) {
    fit::Key key;
    key.time = track.times[static_cast<size_t>(k)];
    key.position = Eigen::Map<const Eigen::Vector3d>(&track.values[static_cast<size_t>(3 * k)]);
    if (velocities) {
      const Eigen::Vector3d in = Eigen::Map<const Eigen::Vector3d>(&track.in_tangents[static_cast<size_t>(3 * k)]);
      const Eigen::Vector3d out = Eigen::Map<const Eigen::Vector3d>(&track.out_tangents[static_cast<size_t>(3 * k)]);
      // The first key's in-tangent and the last key's out-tangent never act on the curve.
      if (k == 0) key.velocity = out;
      else if (k == n - 1) key.velocity = in;
      else {
        key.velocity = 0.5 * (in + out);
        if ((in - out).norm() > kTangentMismatch * std::max(1.0, std::max(in.norm(), out.norm()))) kink = true;
      }
    }
    pr.keys.push_back(key);
  }
  if (kink)
    diagnostics.warn(asset.path + ": " + track.where() +
                     ": in- and out-tangents differ at some keys; their mean is used as the velocity key");
  return pr;
}

}  // namespace pinnbake::bake
