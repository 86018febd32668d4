#include "gltf/vrm.h"

#include <algorithm>
#include <cmath>

#include "gltf/scene.h"

namespace pinnbake::gltf {

using nlohmann::json;

namespace {

std::string springs_where(int i) { return std::string("extensions.") + kSpringBone + ".springs[" + std::to_string(i) + "]"; }

double joint_number(const json& joint, const char* key, double fallback, const std::string& where) {
  auto it = joint.find(key);
  if (it == joint.end()) return fallback;
  if (!it->is_number() || !std::isfinite(it->get<double>())) fail(Exit::bad_input, where + "." + key + ": not a finite number");
  return it->get<double>();
}

// The parent of `node` up to `ancestor`: 0 when it is the parent, the number of nodes in between when it is
// a further ancestor, -1 when it is no ancestor.
int nodes_between(const std::vector<int>& parents, int ancestor, int node) {
  int between = 0;
  for (int n = parents[static_cast<std::size_t>(node)], guard = 0; n >= 0 && guard <= static_cast<int>(parents.size());
       n = parents[static_cast<std::size_t>(n)], ++guard, ++between)
    if (n == ancestor) return between;
  return -1;
}

}  // namespace

std::vector<int> VrmSpring::nodes() const {
  std::vector<int> out;
  for (const VrmJoint& j : joints) out.push_back(j.node);
  return out;
}

std::string VrmSpring::where() const { return springs_where(index); }

std::vector<VrmSpring> read_springs(const Asset& asset, Diagnostics& diagnostics) {
  if (!asset.extensions.is_object() || !asset.extensions.contains(kSpringBone)) return {};
  const json& root = asset.extensions[kSpringBone];
  const std::string prefix = asset.path + ": ";
  if (!root.is_object()) fail(Exit::bad_input, prefix + "extensions." + kSpringBone + ": not an object");
  auto springs = root.find("springs");
  if (springs == root.end()) return {};
  if (!springs->is_array()) fail(Exit::bad_input, prefix + "extensions." + kSpringBone + ".springs: not an array");
  const std::vector<int> parents = gltf::parents(asset.model);
  const int node_count = static_cast<int>(asset.model.nodes.size());
  std::vector<VrmSpring> out;
  for (std::size_t i = 0; i < springs->size(); ++i) {
    const json& s = (*springs)[i];
    VrmSpring spring;
    spring.index = static_cast<int>(i);
    const std::string where = prefix + spring.where();
    if (!s.is_object()) fail(Exit::bad_input, where + ": not an object");
    if (auto n = s.find("name"); n != s.end() && n->is_string()) spring.name = n->get<std::string>();
    if (auto c = s.find("colliderGroups"); c != s.end()) spring.has_colliders = c->is_array() && !c->empty();
    spring.has_center = s.contains("center");
    auto joints = s.find("joints");
    bool skipped = false;
    if (joints == s.end() || !joints->is_array()) fail(Exit::bad_input, where + ".joints: not an array");
    for (std::size_t j = 0; j < joints->size(); ++j) {
      const json& jj = (*joints)[j];
      const std::string at = where + ".joints[" + std::to_string(j) + "]";
      if (!jj.is_object()) fail(Exit::bad_input, at + ": not an object");
      auto node = jj.find("node");
      if (node == jj.end() || !node->is_number_integer() || node->get<long long>() < 0 || node->get<long long>() >= node_count)
        fail(Exit::bad_input, at + ".node: not a node index (the file has " + std::to_string(node_count) + " nodes)");
      VrmJoint joint;
      joint.node = node->get<int>();
      joint.hit_radius = joint_number(jj, "hitRadius", joint.hit_radius, at);
      joint.stiffness = joint_number(jj, "stiffness", joint.stiffness, at);
      joint.gravity_power = joint_number(jj, "gravityPower", joint.gravity_power, at);
      // The extension's schema: minimum 0 for all three.
      if (joint.hit_radius < 0) fail(Exit::bad_input, at + ".hitRadius: negative");
      if (joint.stiffness < 0) fail(Exit::bad_input, at + ".stiffness: negative");
      if (joint.gravity_power < 0) fail(Exit::bad_input, at + ".gravityPower: negative");
      joint.drag_force = joint_number(jj, "dragForce", joint.drag_force, at);
      if (!(joint.drag_force >= 0 && joint.drag_force <= 1)) fail(Exit::bad_input, at + ".dragForce: outside [0, 1]");
      if (auto g = jj.find("gravityDir"); g != jj.end()) {
        const auto finite_number = [](const json& v) { return v.is_number() && std::isfinite(v.get<double>()); };
        if (!g->is_array() || g->size() != 3 || !std::all_of(g->begin(), g->end(), finite_number))
          fail(Exit::bad_input, at + ".gravityDir: not three numbers");
        for (int k = 0; k < 3; ++k) joint.gravity_dir[k] = (*g)[static_cast<std::size_t>(k)].get<double>();
      }
      if (j > 0) {
        const int between = nodes_between(parents, spring.joints.back().node, joint.node);
        if (between < 0)
          fail(Exit::bad_input, at + ": nodes[" + std::to_string(joint.node) + "] is not a descendant of joints[" +
                                    std::to_string(j - 1) + "]'s nodes[" + std::to_string(spring.joints.back().node) + "]");
        if (between > 0 && !skipped) {
          diagnostics.warn(at + ": nodes[" + std::to_string(joint.node) + "] is below joints[" + std::to_string(j - 1) +
                           "] but not its child; a rope writes every chain node, so this spring is left to the VRM viewer");
          skipped = true;
        }
      }
      spring.joints.push_back(joint);
    }
    if (spring.joints.size() < 2)
      diagnostics.warn(where + ".joints: fewer than two joints, no bone to swing; left to the VRM viewer");
    spring.bakeable = !skipped && spring.joints.size() >= 2;
    out.push_back(std::move(spring));
  }
  return out;
}

json springs_removed(const Asset& asset, const std::set<int>& baked) {
  json root = asset.extensions.at(kSpringBone);
  json kept = json::array();
  const json& springs = root["springs"];
  for (std::size_t i = 0; i < springs.size(); ++i)
    if (!baked.count(static_cast<int>(i))) kept.push_back(springs[i]);
  if (kept.empty()) return nullptr;
  root["springs"] = std::move(kept);
  return root;
}

}  // namespace pinnbake::gltf
