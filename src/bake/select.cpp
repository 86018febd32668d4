#include "bake/select.h"

#include <algorithm>
#include <cctype>
#include <optional>
#include <set>

#include "bake/config.h"
#include "bake/rope.h"
#include "bake/vrm.h"
#include "gltf/scene.h"

namespace pinnbake::bake {

std::vector<gltf::Path> parse_paths(const std::vector<std::string>& names) {
  std::vector<gltf::Path> out;
  for (const std::string& n : names) {
    if (n == "all") return {gltf::Path::translation, gltf::Path::rotation, gltf::Path::scale, gltf::Path::weights};
    const std::optional<gltf::Path> p = gltf::parse_path(n);
    if (!p) fail(Exit::usage, "--paths: unknown path '" + n + "' (expected translation, rotation, scale, weights or all)");
    out.push_back(*p);
  }
  return out;
}

std::string node_label(const gltf::Asset& asset, int node) {
  return "nodes[" + std::to_string(node) + "] '" + asset.model.nodes.at(static_cast<size_t>(node)).name + "'";
}

namespace {

bool is_index(const std::string& s) {
  return !s.empty() && s.size() < 10 && std::all_of(s.begin(), s.end(), [](unsigned char c) { return std::isdigit(c); });
}

bool matches(const std::string& selector, const gltf::Asset& asset, int node) {
  if (is_index(selector)) return std::stoi(selector) == node;
  return glob_match(selector, asset.model.nodes.at(static_cast<size_t>(node)).name);
}

}  // namespace

std::vector<int> select_tracks(const gltf::Asset& asset, const std::vector<gltf::Track>& tracks,
                               const std::vector<std::string>& selectors, const std::vector<gltf::Path>& paths,
                               Diagnostics& diagnostics) {
  std::vector<int> out;
  std::vector<bool> used(selectors.size(), false);
  for (size_t i = 0; i < tracks.size(); ++i) {
    const gltf::Track& t = tracks[i];
    bool chosen = selectors.empty();
    for (size_t s = 0; s < selectors.size(); ++s)
      if (matches(selectors[s], asset, t.node)) chosen = used[s] = true;
    if (!chosen || std::find(paths.begin(), paths.end(), t.path) == paths.end()) continue;
    if (t.key_count() < 2) {
      diagnostics.warn(asset.path + ": " + t.where() + ": " + node_label(asset, t.node) +
                       " has a single key: nothing to interpolate, left unchanged");
      continue;
    }
    out.push_back(static_cast<int>(i));
  }
  for (size_t s = 0; s < selectors.size(); ++s)
    if (!used[s]) fail(Exit::usage, asset.path + ": --nodes " + selectors[s] + ": matches no animated node");
  return out;
}

std::vector<FitUnit> make_units(const gltf::Asset& asset, const std::vector<gltf::Track>& tracks,
                                const std::vector<int>& selected, const std::map<int, NodeSettings>& per_node,
                                const std::vector<gltf::VrmSpring>& springs) {
  std::vector<FitUnit> units;
  // Rope tops first: each takes its chain, whose nodes' selected tracks are then part of it.
  std::set<int> in_chain;
  for (int t : selected) {
    const gltf::Track& track = tracks[static_cast<size_t>(t)];
    const NodeSettings& s = per_node.at(track.node);
    if (s.method != Method::rope || in_chain.count(track.node)) continue;
    // One unit per top: its translation track when selected, else its first selected track.
    bool better = false;
    for (int o : selected)
      if (tracks[static_cast<size_t>(o)].node == track.node && tracks[static_cast<size_t>(o)].path == gltf::Path::translation &&
          tracks[static_cast<size_t>(o)].animation == track.animation && o != t)
        better = track.path != gltf::Path::translation;
    if (better) continue;
    FitUnit u = track_unit(track, t, s);
    if (const gltf::VrmSpring* spring = spring_from(springs, track.node)) {
      u.nodes = spring->nodes();
      const Eigen::Vector3d d = gltf::rest_world_matrix(asset.model, u.nodes.back()).topRightCorner<3, 1>() -
                                gltf::rest_world_matrix(asset.model, u.nodes.front()).topRightCorner<3, 1>();
      u.settings.rope = vrm_rope_settings(*spring, d.normalized(), u.settings.rope);
      u.vrm_spring = spring->index;
    } else {
      u.nodes = rope_chain(asset, track.node, s);
    }
    for (int n : u.nodes) in_chain.insert(n);
    units.push_back(std::move(u));
  }
  for (int t : selected) {
    const gltf::Track& track = tracks[static_cast<size_t>(t)];
    if (in_chain.count(track.node)) continue;
    units.push_back(track_unit(track, t, per_node.at(track.node)));
  }
  return units;
}

}  // namespace pinnbake::bake
