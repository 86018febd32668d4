#include "bake/vrm.h"

#include <algorithm>
#include <cmath>

namespace pinnbake::bake {

fit::RopeSettings vrm_rope_settings(const gltf::VrmSpring& spring, const Eigen::Vector3d& rest_direction,
                                    fit::RopeSettings base) {
  double drag = 0, stiffness = 0;
  Eigen::Vector3d pull = Eigen::Vector3d::Zero();
  const std::size_t heads = spring.joints.size() - 1;
  for (std::size_t j = 0; j < heads; ++j) {
    const gltf::VrmJoint& joint = spring.joints[j];
    drag += std::min(joint.drag_force, kVrmMaxDrag);
    stiffness += joint.stiffness;
    pull += joint.gravity_power * joint.gravity_dir;
  }
  const double n = static_cast<double>(heads);
  drag /= n;
  const Eigen::Vector3d F = pull / n + stiffness / n * rest_direction;
  const double gamma = -kVrmFrameRate * std::log1p(-drag);
  const double gain = drag > 0 ? gamma / drag : kVrmFrameRate;
  const Eigen::Vector3d a = F * gain;
  base.damping = gamma;
  base.gravity = {a[0], a[1], a[2]};
  base.inextensible = true;
  return base;
}

const gltf::VrmSpring* spring_from(const std::vector<gltf::VrmSpring>& springs, int top) {
  for (const gltf::VrmSpring& s : springs)
    if (s.bakeable && s.joints.front().node == top) return &s;
  return nullptr;
}

}  // namespace pinnbake::bake
