#include "bake/problem.h"

#include <Eigen/Geometry>
#include <cmath>

#include "bake/select.h"
#include "gltf/scene.h"

namespace pinnbake::bake {

namespace {

// Tangents that differ by more than this (relative to their size) are a deliberate kink.
constexpr double kTangentMismatch = 1e-6;

}  // namespace

bool uses_velocity_keys(const gltf::Track& track, const NodeSettings& settings) {
  if (track.interpolation != gltf::Interpolation::cubic) return false;
  return settings.velocity_keys != VelocityKeys::off;
}

fit::Problem make_problem(const gltf::Asset& asset, const gltf::Track& track, NodeSettings& settings,
                          Diagnostics& diagnostics) {
  if (!settings.anchor_node.empty()) {
    const int a = gltf::find_node(asset.model, settings.anchor_node);
    if (a < 0)
      fail(Exit::bad_input, asset.path + ": " + node_label(asset, track.node) + ": anchor node '" +
                                settings.anchor_node + "' does not exist");
    const std::vector<int> p = gltf::parents(asset.model);
    const int parent = p[static_cast<size_t>(track.node)];
    Eigen::Matrix4d to_parent = Eigen::Matrix4d::Identity();
    if (parent >= 0) to_parent = gltf::rest_world_matrix(asset.model, parent).inverse();
    const Eigen::Vector4d w = to_parent * gltf::rest_world_matrix(asset.model, a).col(3);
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
