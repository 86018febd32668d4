// VRMC_springBone (VRM 1.0): the root extension's springs as chains of nodes, and the extension with some
// springs taken out. Each spring's joints[] is a chain, head first; joint j's settings drive the bone from
// joints[j] to joints[j + 1] (the last joint is only a tail, its settings unused), as the extension's
// README says. Missing settings take the extension schema's defaults.
//
// What this reads is checked: a joint naming no node, a setting that is not a number (gravityDir: not
// three numbers) or out of the schema's range (hitRadius, stiffness, gravityPower >= 0, dragForce in
// [0, 1]), or joints[j + 1] that is not a descendant of joints[j] is Error(bad_input) naming
// "IN: extensions.VRMC_springBone.springs[i].joints[j]...". Valid VRM that a chain cannot bake is a
// warning with the same name and the spring is not offered (bakeable = false): fewer than two joints, or
// joints[j + 1] below joints[j] but not its child (the spec skips the nodes in between; a rope writes
// every chain node).
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

#include "core/error.h"
#include "gltf/load.h"

namespace pinnbake::gltf {

inline constexpr const char* kSpringBone = "VRMC_springBone";

struct VrmJoint {
  int node = -1;
  double hit_radius = 0;
  double stiffness = 1;       // per second: the tail's pull back to its rest direction, 1/s x bone axis
  double gravity_power = 0;   // per second: the tail's pull along gravity_dir
  Eigen::Vector3d gravity_dir{0, -1, 0};  // world space
  double drag_force = 0.5;    // per frame: the fraction of the tail's motion lost each frame, [0, 1]
};

struct VrmSpring {
  int index = 0;  // in springs[]
  std::string name;
  std::vector<VrmJoint> joints;
  bool bakeable = false;          // a parent-child path of at least two nodes
  bool has_colliders = false;     // colliderGroups non-empty: collisions a rope does not model
  bool has_center = false;        // `center` set: VRM evaluates inertia in that node's space
  std::vector<int> nodes() const;
  // "extensions.VRMC_springBone.springs[i]"
  std::string where() const;
};

// The asset's springs, in springs[] order; empty when the extension is absent. Warnings go to `diagnostics`.
std::vector<VrmSpring> read_springs(const Asset& asset, Diagnostics& diagnostics);

// The extension's JSON as the input has it (Asset::extensions) with the springs whose index is in `baked` removed, or null
// when no spring remains (the extension then goes, from extensionsUsed too). The asset must have it.
nlohmann::json springs_removed(const Asset& asset, const std::set<int>& baked);

}  // namespace pinnbake::gltf
