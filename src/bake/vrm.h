// A VRM spring (gltf/vrm.h: VRMC_springBone 1.0 or VRM 0.x secondaryAnimation) as a rope: its joints are
// the chain (a 0.x leaf's virtual tail its last point) and its joint settings the chain's physics in
// continuous time (physics/spring_bone.h has the model): a follow-the-leader chain (each bone's tail
// follows its head and never pulls it), per joint
//     gamma_j = -f0 ln(1 - d_j)               the drag per frame at f0 = kVrmFrameRate as a damping rate, 1/s
//     A_j     = (s_j e_j + p_j g_j) gamma_j / d_j   (f0 (...) when d_j = 0)
// e_j the bone's rest direction in its parent's current frame, and the spring's colliders pushing the
// tails out. The bones keep their lengths to within kVrmStrain (an extensible rope whose wave speed is
// chosen per chain; the inextensible limit's stand-in would need a 20-fold finer step on short bones).
// dragForce 1 (no inertia at all) is taken as kVrmMaxDrag. A spring's `center` measures the inertia in that
// node's space (the drag on the velocity relative to it and its frame's acceleration, physics/spring_bone.h).
#pragma once

#include <Eigen/Core>
#include <vector>

#include "fit/rope_fit.h"
#include "gltf/load.h"
#include "gltf/vrm.h"
#include "physics/spring_bone.h"

namespace pinnbake::bake {

// The frame rate VRM's per-frame constants are read at, frames/s (the rate VRM viewers update springs at).
constexpr double kVrmFrameRate = 60;
// The largest drag per frame taken as it is; dragForce 1 would be an infinite damping rate.
constexpr double kVrmMaxDrag = 0.99;
// The bones' stretch under the largest joint acceleration: the wave speed is sqrt(a l / kVrmStrain).
constexpr double kVrmStrain = 1e-3;

// gamma_j and the factor gamma_j / d_j of joint j's settings.
double vrm_damping(const gltf::VrmJoint& joint);
double vrm_gain(const gltf::VrmJoint& joint);

// `base` with the spring's physics for a chain of segments `rest` (world lengths; one per bone): follow,
// per-node damping, the wave speed, gravity the mean of the joints' gravity accelerations.
fit::RopeSettings vrm_rope_settings(const gltf::VrmSpring& spring, const std::vector<double>& rest, fit::RopeSettings base);

// Per bone its physics/spring_bone.h joint from the asset's rest pose and the spring's settings, gravity
// less `mean_gravity` (what the settings' gravity already applies); collider indices are into
// spring.colliders.
std::vector<physics::SpringBoneJoint> vrm_joints(const tinygltf::Model& model, const gltf::VrmSpring& spring,
                                                 const Eigen::Vector3d& mean_gravity);

// The spring whose first joint is `top` and that a rope can bake, or null.
const gltf::VrmSpring* spring_from(const std::vector<gltf::VrmSpring>& springs, int top);

}  // namespace pinnbake::bake
