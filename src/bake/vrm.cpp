#include "bake/vrm.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

namespace pinnbake::bake {

double vrm_damping(const gltf::VrmJoint& joint) { return -kVrmFrameRate * std::log1p(-std::min(joint.drag_force, kVrmMaxDrag)); }

double vrm_gain(const gltf::VrmJoint& joint) {
  const double d = std::min(joint.drag_force, kVrmMaxDrag);
  return d > 0 ? vrm_damping(joint) / d : kVrmFrameRate;
}

fit::RopeSettings vrm_rope_settings(const gltf::VrmSpring& spring, const std::vector<double>& rest, fit::RopeSettings base) {
  const std::size_t bones = rest.size();
  Eigen::Vector3d gravity = Eigen::Vector3d::Zero();
  double amax = 0, lmax = 0;
  base.node_damping.assign(bones + 1, 0);
  for (std::size_t j = 0; j < bones; ++j) {
    const gltf::VrmJoint& joint = spring.joints[std::min(j, spring.joints.size() - 1)];
    base.node_damping[j + 1] = vrm_damping(joint);
    const Eigen::Vector3d g = joint.gravity_power * vrm_gain(joint) * joint.gravity_dir;
    gravity += g / static_cast<double>(bones);
    amax = std::max(amax, g.norm() + joint.stiffness * vrm_gain(joint));
    lmax = std::max(lmax, rest[j]);
  }
  base.node_damping[0] = base.node_damping[1];
  base.damping = base.node_damping[1];
  base.gravity = {gravity[0], gravity[1], gravity[2]};
  base.follow = true;
  base.inextensible = false;
  // At least the default wave speed's stiffness per length, so a chain without forces still holds its bones.
  base.wave_speed = std::max(std::sqrt(std::max(amax, 9.81) * lmax / kVrmStrain), 1.0);
  base.learn_wave_speed = base.learn_damping = false;
  return base;
}

std::vector<physics::SpringBoneJoint> vrm_joints(const tinygltf::Model& model, const gltf::VrmSpring& spring,
                                                 const Eigen::Vector3d& mean_gravity) {
  const auto translation = [&](int node) {
    const auto& t = model.nodes[static_cast<std::size_t>(node)].translation;
    return t.size() == 3 ? Eigen::Vector3d(t[0], t[1], t[2]) : Eigen::Vector3d::Zero();
  };
  std::vector<physics::SpringBoneJoint> out;
  const std::size_t bones = spring.joints.size() - (spring.has_virtual_tail ? 0 : 1);
  for (std::size_t j = 0; j < bones; ++j) {
    const gltf::VrmJoint& joint = spring.joints[j];
    physics::SpringBoneJoint b;
    const auto& r = model.nodes[static_cast<std::size_t>(joint.node)].rotation;
    if (r.size() == 4) b.rest_local = Eigen::Quaterniond(r[3], r[0], r[1], r[2]).normalized();
    const auto& sc = model.nodes[static_cast<std::size_t>(joint.node)].scale;
    if (sc.size() == 3) b.rest_scale = Eigen::Vector3d(sc[0], sc[1], sc[2]);
    const Eigen::Vector3d child = j + 1 < spring.joints.size() ? translation(spring.joints[j + 1].node) : spring.virtual_tail;
    b.axis = child.norm() > 0 ? Eigen::Vector3d(child.normalized()) : Eigen::Vector3d(0, -1, 0);
    b.damping = vrm_damping(joint);
    b.stiffness = joint.stiffness * vrm_gain(joint);
    b.gravity = joint.gravity_power * vrm_gain(joint) * joint.gravity_dir - mean_gravity;
    b.hit_radius = joint.hit_radius;
    for (std::size_t c = 0; c < spring.colliders.size(); ++c) b.colliders.push_back(static_cast<int>(c));
    out.push_back(b);
  }
  return out;
}

const gltf::VrmSpring* spring_from(const std::vector<gltf::VrmSpring>& springs, int top) {
  for (const gltf::VrmSpring& s : springs)
    if (s.bakeable && s.joints.front().node == top) return &s;
  return nullptr;
}

}  // namespace pinnbake::bake
