// Stage 6: write an asset with some channels' samplers replaced by new data.
//
// A replacement is a Track naming (animation, channel) with new times/values (and tangents for
// CUBICSPLINE); channel -1 adds a new channel (and sampler) to the animation for (node, path), which no
// channel of that animation may target yet (the rope animates chain nodes the input left unanimated). The writer adds float32 accessors (min/max on every input accessor), shares one time
// accessor per animation between replacements whose times coincide, drops accessors, bufferViews and
// bytes that no longer have a user, and keeps everything else: meshes, skins, materials, textures,
// images (URIs copied beside the output when the output folder differs), cameras, extensions, extras,
// names and all other channels with bit-identical data.
//
// The format follows the output extension: .glb single file; .gltf with a sibling OUT.bin, or data URIs
// with embed. Every file is written to a temporary beside its target and renamed into place, so an
// existing output is only replaced by a complete one; the input is never modified.
#pragma once

#include <string>
#include <vector>

#include "gltf/load.h"
#include "gltf/track.h"

namespace pinnbake::gltf {

struct WriteOptions {
  bool embed = false;          // .gltf only: buffers as data URIs instead of a sibling .bin
  bool keep_original = false;  // add the replacements as new animations "<name> (pinnbake)" and keep the originals
};

// Returns the paths written (the output first). Throws Error(io) on write failure, Error(bad_input)
// for a replacement that names no channel or carries non-finite numbers (nothing is written then).
std::vector<std::string> write(const Asset& in, const std::vector<Track>& replacements, const std::string& out_path,
                               const WriteOptions& options = {});

}  // namespace pinnbake::gltf
