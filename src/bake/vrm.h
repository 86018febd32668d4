// A VRMC_springBone spring (gltf/vrm.h) as a rope: its joints are the chain and its joint settings become
// the continuous rope's physics, so the bake does not depend on a frame rate the way VRM's update does.
//
// VRM advances each bone's tail once per frame: next = tail + (1 - d)(tail - prev) + dt (s e + p g), then
// puts it back at the bone's length (d dragForce, s stiffness, p gravityPower, g gravityDir, e the bone's
// rest direction turned with its parent). In velocities v = (tail - prev) / dt that is v' = (1 - d) v + F with
// F = s e + p g: the exact one-frame step of dv/dt = a - gamma v when
//     gamma = -f0 ln(1 - d)          (the drag per frame at f0 = 60 fps as a damping rate, 1/s)
//     a     = F gamma / d            (the same terminal velocity F / d; F f0 when d = 0)
// so the rope gets damping gamma and gravity a, with
//   - the bones kept at their lengths: inextensible;
//   - the stiffness taken as a constant pull along the chain's rest direction in world space (first joint to
//     last at rest): exact for a straight chain whose top does not turn; a rope has no bending stiffness;
//   - per chain one value: the mean over the joints that head a bone (the last joint's are unused);
//   - dragForce 1 (no inertia at all) taken as kVrmMaxDrag.
// hitRadius, colliders and `center` are not modelled (bake_asset warns for a baked spring that has them).
#pragma once

#include <Eigen/Core>

#include "fit/rope_fit.h"
#include "gltf/vrm.h"

namespace pinnbake::bake {

// The frame rate VRM's per-frame constants are read at, frames/s (the rate VRM viewers update springs at).
constexpr double kVrmFrameRate = 60;
// The largest drag per frame taken as it is; dragForce 1 would be an infinite damping rate.
constexpr double kVrmMaxDrag = 0.99;

// `base` with the spring's damping, gravity (world space) and inextensible set; `rest_direction` is the
// chain's unit rest direction, world space.
fit::RopeSettings vrm_rope_settings(const gltf::VrmSpring& spring, const Eigen::Vector3d& rest_direction,
                                    fit::RopeSettings base);

// The spring whose first joint is `top` and that a rope can bake, or null.
const gltf::VrmSpring* spring_from(const std::vector<gltf::VrmSpring>& springs, int top);

}  // namespace pinnbake::bake
