// Stage 3: decode every animation channel of a validated asset into Tracks (see track.h), handling
// byteOffset, byteStride, sparse accessors and normalized integer outputs (KHR spec 3.11).
#pragma once

#include <vector>

#include "gltf/load.h"
#include "gltf/track.h"

namespace pinnbake::gltf {

// Tracks in (animation, channel) order.
std::vector<Track> extract_tracks(const Asset& asset);

// Reads any accessor as doubles (count * components, element-major), sparse and normalized aware.
std::vector<double> read_accessor(const tinygltf::Model& model, int accessor);

}  // namespace pinnbake::gltf
