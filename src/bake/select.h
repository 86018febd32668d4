// Stage 2 of a bake: which tracks to bake. A selector is a node index ("3") or a name glob ("Arm*");
// no selectors means every node. Only tracks whose path is in `paths` are taken; tracks with fewer than
// two keys have nothing to interpolate and are left alone (with a warning).
#pragma once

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

// Indices into `tracks`, in track order. A selector that matches no animated node of this asset is
// Error(usage) naming it (a typo must not bake nothing and succeed).
std::vector<int> select_tracks(const gltf::Asset& asset, const std::vector<gltf::Track>& tracks,
                               const std::vector<std::string>& selectors, const std::vector<gltf::Path>& paths,
                               Diagnostics& diagnostics);

// Groups the selected tracks into fit units (bake/model.h), in track order: each spring or resampled track
// is its own unit; a rope top (--method rope) takes its chain (bake/rope.h), whose tracks join it. A rope
// top that is the first joint of one of `springs` takes that spring's joints and physics (bake/vrm.h).
std::vector<FitUnit> make_units(const gltf::Asset& asset, const std::vector<gltf::Track>& tracks,
                                const std::vector<int>& selected, const std::map<int, NodeSettings>& per_node,
                                const std::vector<gltf::VrmSpring>& springs = {});

// "nodes[3] 'Arm.L'": how reports and messages name a node.
std::string node_label(const gltf::Asset& asset, int node);

}  // namespace pinnbake::bake
