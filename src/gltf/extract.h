// Stage 3: decode every animation channel of a validated asset into Tracks (see track.h), handling
// byteOffset, byteStride, sparse accessors and normalized integer outputs (KHR spec 3.11).
#pragma once

#include <cstddef>
#include <vector>

#include "gltf/load.h"
#include "gltf/track.h"

namespace pinnbake::gltf {

// Tracks in (animation, channel) order. Channels without target.node (an extension's target) are skipped.
std::vector<Track> extract_tracks(const Asset& asset);

// Reads any accessor as doubles (count * components, element-major), sparse and normalized aware.
// Throws Error(bad_input) naming the accessor when it points outside its data (never reads out of bounds).
std::vector<double> read_accessor(const tinygltf::Model& model, int accessor);

// Helpers shared with validate() and the writer. Numbers per element (SCALAR 1 ... MAT4 16), 0 if unknown.
int component_count(int type);
// Bytes per component (1, 2, 4), 0 for an unknown componentType.
int component_byte_size(int component_type);
// Bytes of one tightly packed element, including the column padding the spec requires for byte/short
// matrices (3.6.2.4 data alignment); 0 if type or componentType is unknown.
std::size_t element_byte_size(int type, int component_type);
// Morph target count of the node's mesh (its first primitive's targets), 0 when it has none, -1 when
// the node or its mesh does not resolve.
int morph_target_count(const tinygltf::Model& model, int node);
// Numbers per key of a channel animating `path` on `node`: 3, 4, or morph_target_count() for weights.
int path_components(const tinygltf::Model& model, Path path, int node);

}  // namespace pinnbake::gltf
