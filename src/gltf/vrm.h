// VRM spring bones as chains of nodes, and the extension with the baked ones taken out: VRMC_springBone
// (VRM 1.0) springs, or, in a file without it, VRM 0.x's extensions.VRM.secondaryAnimation boneGroups (as
// three-vrm reads them: each of a group's `bones` is a root whose descendants are joints, each a bone to its
// first child, the group's stiffiness [sic], gravityPower, gravityDir, dragForce, hitRadius and center on
// every joint, the leaf swinging a virtual tail 7 cm along its own translation; a root whose descendants
// branch is not offered, with a warning; a group's `center` that names no node, -1 in UniVRM's files, is
// none). Colliders (1.0: colliders[] spheres and capsules through colliderGroups; 0.x: colliderGroups'
// spheres on their node, offset z negated as three-vrm does) are resolved per spring. Each spring's
// joints[] is a chain, head first; joint j's settings drive the bone from joints[j] to joints[j + 1] (the
// last joint is only a tail, its settings unused), as the extension's README says. Missing settings take
// the extension schema's defaults.
//
// What this reads is checked: a joint or a 1.0 spring's center naming no node, a setting that is not a
// number (gravityDir: not three numbers) or out of the schema's range (hitRadius, stiffness, gravityPower
// >= 0, dragForce in [0, 1]), or joints[j + 1] that is not a descendant of joints[j] is Error(bad_input)
// naming "IN: extensions.VRMC_springBone.springs[i].joints[j]...". Valid VRM that a chain cannot bake is a
// warning with the same name and the spring is not offered (bakeable = false): fewer than two joints, or
// joints[j + 1] below joints[j] but not its child (the spec skips the nodes in between; a rope writes
// every chain node).
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <set>
#include <utility>
#include <string>
#include <vector>

#include "core/error.h"
#include "gltf/load.h"

namespace pinnbake::gltf {

inline constexpr const char* kSpringBone = "VRMC_springBone";
inline constexpr const char* kVrm0 = "VRM";
// The virtual tail of a VRM 0.x group's leaf, m along its translation (three-vrm, UniVRM).
inline constexpr double kVrm0TailLength = 0.07;

struct VrmCollider {
  int node = -1;
  bool capsule = false;
  Eigen::Vector3d offset = Eigen::Vector3d::Zero(), tail = Eigen::Vector3d::Zero();  // in the node's frame
  double radius = 0;
};

struct VrmJoint {
  int node = -1;
  double hit_radius = 0;
  double stiffness = 1;       // per second: the tail's pull back to its rest direction, 1/s x bone axis
  double gravity_power = 0;   // per second: the tail's pull along gravity_dir
  Eigen::Vector3d gravity_dir{0, -1, 0};  // world space
  double drag_force = 0.5;    // per frame: the fraction of the tail's motion lost each frame, [0, 1]
};

struct VrmSpring {
  int index = 0;  // in springs[] (1.0) or secondaryAnimation.boneGroups[] (0.x)
  bool v0 = false;
  int root = 0;   // 0.x: the position of its root in the group's bones[]
  std::string name;
  std::vector<VrmJoint> joints;
  bool bakeable = false;          // a parent-child path of at least two nodes (0.x: one joint and its tail)
  int center = -1;                // `center`: the node whose space VRM keeps the tails in (inertia there), or -1
  std::vector<VrmCollider> colliders;  // of its collider groups
  // 0.x: the leaf's virtual tail in its frame (kVrm0TailLength along its translation); the chain's last
  // joint then swings too.
  bool has_virtual_tail = false;
  Eigen::Vector3d virtual_tail = Eigen::Vector3d::Zero();
  std::vector<int> nodes() const;
  // "extensions.VRMC_springBone.springs[i]" or "extensions.VRM.secondaryAnimation.boneGroups[g].bones[k]"
  std::string where() const;
};

// The asset's springs, in springs[] order (0.x: groups, then roots, in order); empty when neither extension
// is there. Warnings go to `diagnostics`.
std::vector<VrmSpring> read_springs(const Asset& asset, Diagnostics& diagnostics);

// The extension the springs came from ("VRMC_springBone" or "VRM") with the springs `baked` (indices into
// read_springs' list) removed, to write in its place: 1.0 as springs_removed; 0.x with the baked roots
// out of their groups' bones[] and the groups left without bones out of boneGroups (the rest of
// extensions.VRM, the humanoid included, as the input has it). Null: the extension goes.
std::pair<std::string, nlohmann::json> baked_removed(const Asset& asset, const std::vector<VrmSpring>& springs,
                                                     const std::set<int>& baked);

// The extension's JSON as the input has it (Asset::extensions) with the springs whose index is in `baked` removed, or null
// when no spring remains (the extension then goes, from extensionsUsed too). The asset must have it.
nlohmann::json springs_removed(const Asset& asset, const std::set<int>& baked);

}  // namespace pinnbake::gltf
