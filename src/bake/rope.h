// The rope in a bake: a node with --method rope is the top of a chain (gltf::chain_from, `rope-end`),
// fitted by fit/rope_fit.h in world space and written back per chain node as local rotations (each bone
// swings to point along the rope, its length kept, so skinned chains bend) or local translations.
//
//   - the top's world motion is composed from its animated ancestors and its own tracks (the unit's
//     animation), evaluated as glTF plays them; the clip is the unit's (FitUnit::start, end): the top
//     track's key range, or for a top without keys the animation's (bake/select.h);
//   - the start state is the chain's world pose at the clip start and its velocity (nodes without their
//     own animation move with their parents);
//   - translation keys on chain nodes below the top (same animation) are the fit's node keys, in world space.
// Parent transforms are taken as rotation times scale without shear (what a rig's bones are).
#pragma once

#include <Eigen/Core>
#include <vector>

#include "bake/model.h"

namespace pinnbake::bake {

// The chain of a rope unit's top node (top first): chain_from(top, rope-end).
std::vector<int> rope_chain(const gltf::Asset& asset, int top, const NodeSettings& settings);

// World positions of `chain` (out[time][chain index]) at `times` as glTF plays `tracks`' animation
// `animation` over the asset's rest pose: with the baked tracks, what a viewer shows.
std::vector<std::vector<Eigen::Vector3d>> chain_world_positions(const gltf::Asset& asset, const std::vector<gltf::Track>& tracks,
                                                                int animation, const std::vector<int>& chain,
                                                                const std::vector<double>& times);

// fit_unit()'s rope case. Falls back (the chain keeps its curves) when the fit diverges.
UnitFit fit_rope_unit(const gltf::Asset& asset, const std::vector<gltf::Track>& tracks, UnitFit out);

}  // namespace pinnbake::bake
