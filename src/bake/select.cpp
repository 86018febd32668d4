#include "bake/select.h"

#include <algorithm>
#include <cctype>
#include <map>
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
                               Diagnostics& diagnostics, const RopeTopTest& rope_top, std::vector<int>* unkeyed_tops) {
  std::vector<int> out;
  std::vector<bool> used(selectors.size(), false);
  std::map<gltf::Path, int> other_paths;  // chosen nodes' tracks that --paths leaves out, per path
  for (size_t i = 0; i < tracks.size(); ++i) {
    const gltf::Track& t = tracks[i];
    bool chosen = selectors.empty();
    for (size_t s = 0; s < selectors.size(); ++s)
      if (matches(selectors[s], asset, t.node)) chosen = used[s] = true;
    if (!chosen) continue;
    if (std::find(paths.begin(), paths.end(), t.path) == paths.end()) {
      ++other_paths[t.path];
      continue;
    }
    if (t.key_count() < 2) {
      diagnostics.warn(asset.path + ": " + t.where() + ": " + node_label(asset, t.node) +
                       " has a single key: nothing to interpolate, left unchanged");
      continue;
    }
    out.push_back(static_cast<int>(i));
  }
  if (rope_top && unkeyed_tops) {
    std::vector<bool> keyed(asset.model.nodes.size(), false);
    for (const gltf::Track& t : tracks) keyed[static_cast<size_t>(t.node)] = true;
    for (int node = 0; node < static_cast<int>(keyed.size()); ++node) {
      if (keyed[static_cast<size_t>(node)]) continue;
      bool named = selectors.empty();
      for (const std::string& s : selectors) named = named || matches(s, asset, node);
      if (!named || !rope_top(node)) continue;
      unkeyed_tops->push_back(node);
      for (size_t s = 0; s < selectors.size(); ++s)
        if (matches(selectors[s], asset, node)) used[s] = true;
    }
  }
  for (size_t s = 0; s < selectors.size(); ++s)
    if (!used[s]) fail(Exit::usage, asset.path + ": --nodes " + selectors[s] + ": matches no animated node");
  // An animated file that bakes nothing because of the default --paths (translation) would otherwise say
  // only "0 tracks": name what it animates and how to bake it.
  if (out.empty() && !other_paths.empty() && (!unkeyed_tops || unkeyed_tops->empty())) {
    std::string kept;
    int count = 0;
    for (const auto& [path, n] : other_paths) {
      kept += std::string(kept.empty() ? "" : ", ") + gltf::to_string(path) + " " + std::to_string(n);
      count += n;
    }
    std::string asked, chosen;
    for (gltf::Path p : paths) asked += std::string(asked.empty() ? "" : ",") + gltf::to_string(p);
    for (const std::string& s : selectors) chosen += std::string(chosen.empty() ? "" : ",") + s;
    // With --nodes the count is of the chosen nodes' tracks, not the file's: say whose.
    const std::string whose = selectors.empty() ? "" : " of --nodes " + chosen;
    diagnostics.warn(asset.path + ": nothing baked: --paths " + asked + " selects none of " +
                     (selectors.empty() ? "its " : "the ") + std::to_string(count) + (count == 1 ? " track" : " tracks") +
                     whose + " (" + kept + "), left unchanged; --paths all bakes every path");
  }
  return out;
}

namespace {

// The chain of a rope top and its physics: a VRM spring's joints when the top heads one, else rope_chain.
void set_chain(const gltf::Asset& asset, const std::vector<gltf::VrmSpring>& springs, FitUnit& u) {
  const int top = u.nodes.front();
  if (const gltf::VrmSpring* spring = spring_from(springs, top)) {
    u.nodes = spring->nodes();
    // The bones' rest lengths in world space (a 0.x leaf's virtual tail the last).
    std::vector<Eigen::Vector3d> x;
    for (int n : u.nodes) x.push_back(gltf::rest_world_matrix(asset.model, n).topRightCorner<3, 1>());
    if (spring->has_virtual_tail)
      x.push_back((gltf::rest_world_matrix(asset.model, u.nodes.back()) * spring->virtual_tail.homogeneous()).head<3>());
    std::vector<double> rest;
    for (std::size_t i = 1; i < x.size(); ++i) rest.push_back((x[i] - x[i - 1]).norm());
    u.settings.rope = vrm_rope_settings(*spring, rest, u.settings.rope);
    u.vrm_spring = static_cast<int>(spring - springs.data());
    u.spring = std::make_shared<const gltf::VrmSpring>(*spring);
  } else {
    u.nodes = rope_chain(asset, top, u.settings);
  }
}

// Per animation, whether it animates a node that moves `top` (an ancestor; weights move nothing), and its
// time range over all its tracks.
struct AnimationSpan {
  bool any = false;    // it has a track
  bool moves = false;  // one of them moves an ancestor
  double start = 0, end = 0;
};

std::vector<AnimationSpan> spans_moving(const gltf::Asset& asset, const std::vector<gltf::Track>& tracks, int top) {
  const std::vector<int> parent = gltf::parents(asset.model);
  std::set<int> ancestors;
  for (int n = parent[static_cast<size_t>(top)]; n >= 0 && ancestors.size() < parent.size(); n = parent[static_cast<size_t>(n)])
    ancestors.insert(n);
  std::vector<AnimationSpan> out(asset.model.animations.size());
  for (const gltf::Track& t : tracks) {
    AnimationSpan& a = out[static_cast<size_t>(t.animation)];
    a.start = a.any ? std::min(a.start, t.times.front()) : t.times.front();
    a.end = a.any ? std::max(a.end, t.times.back()) : t.times.back();
    a.any = true;
    if (t.path != gltf::Path::weights && t.times.back() > t.times.front() && ancestors.count(t.node)) a.moves = true;
  }
  return out;
}

}  // namespace

std::vector<FitUnit> make_units(const gltf::Asset& asset, const std::vector<gltf::Track>& tracks,
                                const std::vector<int>& selected, const std::map<int, NodeSettings>& per_node,
                                const std::vector<gltf::VrmSpring>& springs, const std::vector<int>& unkeyed_tops,
                                Diagnostics* diagnostics) {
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
    set_chain(asset, springs, u);
    for (int n : u.nodes) in_chain.insert(n);
    units.push_back(std::move(u));
  }
  // Tops without keys, ancestors first, so that a selected descendant is part of its ancestor's chain.
  std::vector<int> tops = unkeyed_tops;
  const auto depth = [parent = gltf::parents(asset.model)](int n) {
    int d = 0;
    for (; n >= 0 && d <= static_cast<int>(parent.size()); n = parent[static_cast<size_t>(n)]) ++d;
    return d;
  };
  std::stable_sort(tops.begin(), tops.end(), [&](int a, int b) { return depth(a) < depth(b); });
  const auto warn = [&](int top, const std::string& why) {
    if (diagnostics) diagnostics->warn(asset.path + ": " + node_label(asset, top) + ": --method rope: " + why + ": nothing baked");
  };
  for (int top : tops) {
    if (in_chain.count(top)) continue;
    FitUnit u;
    u.method = Method::rope;
    u.nodes = {top};
    u.settings = per_node.at(top);
    set_chain(asset, springs, u);
    if (u.nodes.size() < 2) {
      warn(top, "the node has no children");
      continue;
    }
    if (std::any_of(u.nodes.begin(), u.nodes.end(), [&](int n) { return in_chain.count(n) > 0; })) {
      warn(top, "its chain overlaps another rope's");
      continue;
    }
    const std::vector<AnimationSpan> spans = spans_moving(asset, tracks, top);
    bool moved = false;
    for (size_t a = 0; a < spans.size(); ++a) {
      if (!spans[a].moves) continue;
      moved = true;
      FitUnit v = u;
      v.animation = static_cast<int>(a);
      v.start = spans[a].start;
      v.end = spans[a].end;
      units.push_back(std::move(v));
    }
    if (!moved) {
      warn(top, "neither the node nor any of its ancestors is animated");
      continue;
    }
    for (int n : u.nodes) in_chain.insert(n);
  }
  for (int t : selected) {
    const gltf::Track& track = tracks[static_cast<size_t>(t)];
    if (in_chain.count(track.node)) continue;
    units.push_back(track_unit(track, t, per_node.at(track.node)));
  }
  return units;
}

}  // namespace pinnbake::bake
