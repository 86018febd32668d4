// Stage 3 of a bake: a selected track becomes a fit problem in the node's parent space. Keys are the
// track's key positions; with velocity keys on (or auto on a CUBICSPLINE track) the stored tangents become
// velocity keys (in- and out-tangent averaged at inner keys, with a warning where they disagree: a kink
// has no single velocity). An anchor given as another node is resolved to that node's rest position
// expressed in the baked node's parent space.
#pragma once

#include "bake/options.h"
#include "core/error.h"
#include "fit/problem.h"
#include "gltf/load.h"
#include "gltf/track.h"

namespace pinnbake::bake {

// Throws Error(bad_input) for an anchor node that does not exist (named with `where`).
fit::Problem make_problem(const gltf::Asset& asset, const gltf::Track& track, NodeSettings& settings,
                          Diagnostics& diagnostics);

// True when the settings give this track velocity keys.
bool uses_velocity_keys(const gltf::Track& track, const NodeSettings& settings);

}  // namespace pinnbake::bake
