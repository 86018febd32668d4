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

std::string VrmSpring::where() const {
  if (!v0) return springs_where(index);
  return std::string("extensions.") + kVrm0 + ".secondaryAnimation.boneGroups[" + std::to_string(index) + "].bones[" +
         std::to_string(root) + "]";
}

namespace {

Eigen::Vector3d vec3(const json& v, const std::string& where) {
  const auto finite_number = [](const json& x) { return x.is_number() && std::isfinite(x.get<double>()); };
  if (!v.is_array() || v.size() != 3 || !std::all_of(v.begin(), v.end(), finite_number)) fail(Exit::bad_input, where + ": not three numbers");
  return {v[0].get<double>(), v[1].get<double>(), v[2].get<double>()};
}

int node_index(const json& v, int node_count, const std::string& where) {
  if (!v.is_number_integer() || v.get<long long>() < 0 || v.get<long long>() >= node_count)
    fail(Exit::bad_input, where + ": not a node index (the file has " + std::to_string(node_count) + " nodes)");
  return v.get<int>();
}

// VRMC_springBone's colliders[] (spheres and capsules; anything else fails naming it).
std::vector<VrmCollider> colliders_1(const json& root, int node_count, const std::string& prefix) {
  std::vector<VrmCollider> out;
  auto cs = root.find("colliders");
  if (cs == root.end()) return out;
  if (!cs->is_array()) fail(Exit::bad_input, prefix + ".colliders: not an array");
  for (std::size_t i = 0; i < cs->size(); ++i) {
    const json& c = (*cs)[i];
    const std::string at = prefix + ".colliders[" + std::to_string(i) + "]";
    if (!c.is_object()) fail(Exit::bad_input, at + ": not an object");
    VrmCollider col;
    col.node = node_index(c.value("node", json()), node_count, at + ".node");
    const json shape = c.value("shape", json::object());
    const bool sphere = shape.contains("sphere"), capsule = shape.contains("capsule");
    if (sphere == capsule) fail(Exit::bad_input, at + ".shape: neither one sphere nor one capsule");
    const json& sh = shape[sphere ? "sphere" : "capsule"];
    const std::string sat = at + ".shape." + (sphere ? "sphere" : "capsule");
    col.capsule = capsule;
    if (sh.contains("offset")) col.offset = vec3(sh["offset"], sat + ".offset");
    if (capsule && sh.contains("tail")) col.tail = vec3(sh["tail"], sat + ".tail");
    col.radius = joint_number(sh, "radius", 0, sat);
    if (col.radius < 0) fail(Exit::bad_input, sat + ".radius: negative");
    out.push_back(col);
  }
  return out;
}

// The colliders of a spring's collider groups (1.0: indices into colliders[]).
std::vector<VrmCollider> spring_colliders_1(const json& root, const json& spring, const std::vector<VrmCollider>& colliders,
                                            const std::string& prefix, const std::string& where) {
  std::vector<VrmCollider> out;
  auto groups = spring.find("colliderGroups");
  if (groups == spring.end()) return out;
  const json all = root.value("colliderGroups", json::array());
  if (!groups->is_array()) fail(Exit::bad_input, where + ".colliderGroups: not an array");
  for (std::size_t g = 0; g < groups->size(); ++g) {
    const json& gi = (*groups)[g];
    if (!gi.is_number_integer() || gi.get<long long>() < 0 || gi.get<long long>() >= static_cast<long long>(all.size()))
      fail(Exit::bad_input, where + ".colliderGroups[" + std::to_string(g) + "]: not a collider group index");
    const json& group = all[gi.get<std::size_t>()];
    const json members = group.is_object() ? group.value("colliders", json::array()) : json::array();
    for (std::size_t m = 0; m < members.size(); ++m) {
      const json& ci = members[m];
      if (!ci.is_number_integer() || ci.get<long long>() < 0 || ci.get<long long>() >= static_cast<long long>(colliders.size()))
        fail(Exit::bad_input, prefix + ".colliderGroups[" + std::to_string(gi.get<int>()) + "].colliders[" + std::to_string(m) +
                                  "]: not a collider index");
      out.push_back(colliders[ci.get<std::size_t>()]);
    }
  }
  return out;
}

// VRM 0.x: secondaryAnimation's bone groups, each root's descendants as three-vrm walks them.
std::vector<VrmSpring> read_springs_0(const Asset& asset, Diagnostics& diagnostics) {
  const json& vrm = asset.extensions[kVrm0];
  const std::string prefix = asset.path + ": extensions." + kVrm0 + ".secondaryAnimation";
  if (!vrm.is_object() || !vrm.contains("secondaryAnimation")) return {};
  const json& sa = vrm["secondaryAnimation"];
  if (!sa.is_object()) fail(Exit::bad_input, prefix + ": not an object");
  const tinygltf::Model& m = asset.model;
  const int node_count = static_cast<int>(m.nodes.size());
  // colliderGroups: spheres on a node, offset {x, y, z} with z negated (VRM 0.x's z is opposite glTF's).
  std::vector<std::vector<VrmCollider>> groups;
  const json cg = sa.value("colliderGroups", json::array());
  if (!cg.is_array()) fail(Exit::bad_input, prefix + ".colliderGroups: not an array");
  for (std::size_t g = 0; g < cg.size(); ++g) {
    const std::string at = prefix + ".colliderGroups[" + std::to_string(g) + "]";
    if (!cg[g].is_object()) fail(Exit::bad_input, at + ": not an object");
    const int node = node_index(cg[g].value("node", json()), node_count, at + ".node");
    std::vector<VrmCollider> group;
    const json cs = cg[g].value("colliders", json::array());
    for (std::size_t c = 0; c < cs.size(); ++c) {
      const std::string cat = at + ".colliders[" + std::to_string(c) + "]";
      if (!cs[c].is_object()) fail(Exit::bad_input, cat + ": not an object");
      VrmCollider col;
      col.node = node;
      const json off = cs[c].value("offset", json::object());
      if (!off.is_object()) fail(Exit::bad_input, cat + ".offset: not an object");
      col.offset = {joint_number(off, "x", 0, cat + ".offset"), joint_number(off, "y", 0, cat + ".offset"), -joint_number(off, "z", 0, cat + ".offset")};
      col.radius = joint_number(cs[c], "radius", 0, cat);
      if (col.radius < 0) fail(Exit::bad_input, cat + ".radius: negative");
      group.push_back(col);
    }
    groups.push_back(std::move(group));
  }
  std::vector<VrmSpring> out;
  const json bg = sa.value("boneGroups", json::array());
  if (!bg.is_array()) fail(Exit::bad_input, prefix + ".boneGroups: not an array");
  for (std::size_t g = 0; g < bg.size(); ++g) {
    const json& b = bg[g];
    const std::string at = prefix + ".boneGroups[" + std::to_string(g) + "]";
    if (!b.is_object()) fail(Exit::bad_input, at + ": not an object");
    VrmJoint settings;
    settings.drag_force = 0.4;  // three-vrm's default for a missing dragForce
    settings.stiffness = joint_number(b, "stiffiness", settings.stiffness, at);
    settings.gravity_power = joint_number(b, "gravityPower", settings.gravity_power, at);
    settings.drag_force = joint_number(b, "dragForce", settings.drag_force, at);
    settings.hit_radius = joint_number(b, "hitRadius", settings.hit_radius, at);
    if (settings.stiffness < 0 || settings.gravity_power < 0 || settings.hit_radius < 0)
      fail(Exit::bad_input, at + ": stiffiness, gravityPower and hitRadius must be >= 0");
    if (!(settings.drag_force >= 0 && settings.drag_force <= 1)) fail(Exit::bad_input, at + ".dragForce: outside [0, 1]");
    if (auto gd = b.find("gravityDir"); gd != b.end()) {
      if (!gd->is_object()) fail(Exit::bad_input, at + ".gravityDir: not an object");
      settings.gravity_dir = {joint_number(*gd, "x", 0, at + ".gravityDir"), joint_number(*gd, "y", 0, at + ".gravityDir"), joint_number(*gd, "z", 0, at + ".gravityDir")};
    }
    std::vector<VrmCollider> colliders;
    for (const json& gi : b.value("colliderGroups", json::array())) {
      if (!gi.is_number_integer() || gi.get<long long>() < 0 || gi.get<long long>() >= static_cast<long long>(groups.size()))
        fail(Exit::bad_input, at + ".colliderGroups: not a collider group index");
      const auto& members = groups[gi.get<std::size_t>()];
      colliders.insert(colliders.end(), members.begin(), members.end());
    }
    const json bones = b.value("bones", json::array());
    if (!bones.is_array()) fail(Exit::bad_input, at + ".bones: not an array");
    for (std::size_t k = 0; k < bones.size(); ++k) {
      VrmSpring spring;
      spring.v0 = true;
      spring.index = static_cast<int>(g);
      spring.root = static_cast<int>(k);
      spring.name = b.value("comment", json("")).is_string() ? b.value("comment", std::string()) : std::string();
      // three-vrm takes threeNodes[center]: -1 (UniVRM's "none") or any index without a node is no center.
      if (auto c = b.find("center"); c != b.end() && c->is_number_integer() && c->get<long long>() >= 0 && c->get<long long>() < node_count)
        spring.center = c->get<int>();
      spring.colliders = colliders;
      const std::string where = asset.path + ": " + spring.where();
      int node = node_index(bones[k], node_count, where);
      bool branches = false;
      for (int guard = 0; guard <= node_count; ++guard) {
        VrmJoint j = settings;
        j.node = node;
        spring.joints.push_back(j);
        const auto& children = m.nodes[static_cast<std::size_t>(node)].children;
        if (children.empty()) break;
        branches = branches || children.size() > 1;
        node = children.front();
      }
      const tinygltf::Node& leaf = m.nodes[static_cast<std::size_t>(spring.joints.back().node)];
      const Eigen::Vector3d t = leaf.translation.size() == 3 ? Eigen::Vector3d(leaf.translation[0], leaf.translation[1], leaf.translation[2])
                                                             : Eigen::Vector3d::Zero();
      spring.has_virtual_tail = t.norm() > 0;
      if (spring.has_virtual_tail) spring.virtual_tail = t.normalized() * kVrm0TailLength;
      if (branches)
        diagnostics.warn(where + ": its descendants branch (three-vrm swings every branch); a rope is one path, so this root is left to the VRM viewer");
      else if (!spring.has_virtual_tail)
        diagnostics.warn(where + ": its leaf has no translation to put a virtual tail along; left to the VRM viewer");
      spring.bakeable = !branches && spring.has_virtual_tail;
      out.push_back(std::move(spring));
    }
  }
  return out;
}

}  // namespace

std::vector<VrmSpring> read_springs(const Asset& asset, Diagnostics& diagnostics) {
  if (!asset.extensions.is_object()) return {};
  // three-vrm reads VRM 0.x's springs only when the file has no VRMC_springBone.
  if (!asset.extensions.contains(kSpringBone)) return asset.extensions.contains(kVrm0) ? read_springs_0(asset, diagnostics) : std::vector<VrmSpring>{};
  const json& root = asset.extensions[kSpringBone];
  const std::string prefix = asset.path + ": ";
  if (!root.is_object()) fail(Exit::bad_input, prefix + "extensions." + kSpringBone + ": not an object");
  auto springs = root.find("springs");
  if (springs == root.end()) return {};
  if (!springs->is_array()) fail(Exit::bad_input, prefix + "extensions." + kSpringBone + ".springs: not an array");
  const std::vector<int> parents = gltf::parents(asset.model);
  const int node_count = static_cast<int>(asset.model.nodes.size());
  const std::vector<VrmCollider> colliders = colliders_1(root, node_count, prefix + "extensions." + kSpringBone);
  std::vector<VrmSpring> out;
  for (std::size_t i = 0; i < springs->size(); ++i) {
    const json& s = (*springs)[i];
    VrmSpring spring;
    spring.index = static_cast<int>(i);
    const std::string where = prefix + spring.where();
    if (!s.is_object()) fail(Exit::bad_input, where + ": not an object");
    if (auto n = s.find("name"); n != s.end() && n->is_string()) spring.name = n->get<std::string>();
    spring.colliders = spring_colliders_1(root, s, colliders, prefix + "extensions." + kSpringBone, where);
    if (auto c = s.find("center"); c != s.end()) spring.center = node_index(*c, node_count, where + ".center");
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

namespace pinnbake::gltf {

std::pair<std::string, json> baked_removed(const Asset& asset, const std::vector<VrmSpring>& springs, const std::set<int>& baked) {
  std::set<int> v1;
  std::set<std::pair<int, int>> v0;
  for (int id : baked) {
    const VrmSpring& s = springs.at(static_cast<std::size_t>(id));
    if (s.v0) v0.insert({s.index, s.root});
    else v1.insert(s.index);
  }
  if (v0.empty()) return {kSpringBone, springs_removed(asset, v1)};
  json vrm = asset.extensions.at(kVrm0);
  json& groups = vrm["secondaryAnimation"]["boneGroups"];
  json kept = json::array();
  for (std::size_t g = 0; g < groups.size(); ++g) {
    json bones = json::array();
    for (std::size_t k = 0; k < groups[g]["bones"].size(); ++k)
      if (!v0.count({static_cast<int>(g), static_cast<int>(k)})) bones.push_back(groups[g]["bones"][k]);
    if (bones.empty()) continue;
    json group = groups[g];
    group["bones"] = std::move(bones);
    kept.push_back(std::move(group));
  }
  groups = std::move(kept);
  return {kVrm0, vrm};
}

}  // namespace pinnbake::gltf
