// Stage 2 of a bake: which tracks to bake. A selector is a node index ("3") or a name glob ("Arm*");
// no selectors means every node. Only tracks whose path is in `paths` are taken; tracks with fewer than
// two keys have nothing to interpolate and are left alone (with a warning).
#pragma once

#include <functional>
#include <map>
#include <string>
#include <vector>

#include "bake/model.h"
#include "bake/options.h"
#include "core/error.h"
#include "gltf/load.h"
#include "gltf/track.h"
#include "gltf/vrm.h"

namespace pinnbake::bake {

// Throws Error(usage) for an unknown path name.
std::vector<gltf::Path> parse_paths(const std::vector<std::string>& names);

// Whether a node without keys of its own is a rope top (its settings say --method rope).
using RopeTopTest = std::function<bool(int node)>;

// Indices into `tracks`, in track order. A selector that matches no animated node of this asset is
// Error(usage) naming it (a typo must not bake nothing and succeed), unless it matches a node without keys
// that `rope_top` accepts. Those nodes (every node without keys that `rope_top` accepts when there are no
// selectors) go to `unkeyed_tops`, in node order.
std::vector<int> select_tracks(const gltf::Asset& asset, const std::vector<gltf::Track>& tracks,
                               const std::vector<std::string>& selectors, const std::vector<gltf::Path>& paths,
                               Diagnostics& diagnostics, const RopeTopTest& rope_top = {},
                               std::vector<int>* unkeyed_tops = nullptr);

// Groups the selected tracks into fit units (bake/model.h): first the rope tops (--method rope) in track
// order, each taking its chain (bake/rope.h), whose tracks join it; then the `unkeyed_tops` (rope tops
// without keys of their own, settings in `per_node`); then every other spring or resampled track as its own
// unit, in track order. A rope top that is the first joint of one of `springs` takes that spring's joints
// and physics (bake/vrm.h).
//
// A top without keys moves with its ancestors: it gets one unit per animation that animates an ancestor
// (each clip of an avatar swings its hair; the baked spring leaves the VRM extension, so a clip without its
// own bake would play the chain rigid), playing over that animation's whole time range (the chain settles
// after the ancestors stop) and writing the chain's channels into it. A warning names a top that nothing
// moves, one without children and one whose chain overlaps another rope's; none of them gets a unit.
std::vector<FitUnit> make_units(const gltf::Asset& asset, const std::vector<gltf::Track>& tracks,
                                const std::vector<int>& selected, const std::map<int, NodeSettings>& per_node,
                                const std::vector<gltf::VrmSpring>& springs = {}, const std::vector<int>& unkeyed_tops = {},
                                Diagnostics* diagnostics = nullptr);

// "nodes[3] 'Arm.L'": how reports and messages name a node.
std::string node_label(const gltf::Asset& asset, int node);

}  // namespace pinnbake::bake
