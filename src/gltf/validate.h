// Stage 2: the checks pinnbake needs before it touches animation data, as a flat list of
// single-reason checks. Each finding names one glTF object and one reason, e.g.
//   animations[0].samplers[2].input: times not strictly increasing at key 7
// Runs on a loaded Asset; extract_tracks() may assume every structural check passed (key data may be bad
// in a channel that is not baked: its track is extracted but must not be baked).
// Choices (details at the top of validate.cpp): channels without target.node are ignored; CUBICSPLINE
// needs >= 2 keys (as the Khronos validator), STEP/LINEAR >= 1; times finite, >= 0, strictly increasing;
// rotation keys unit length within the validator's tolerance; each data check reports its first bad key.
// Missing input min/max and byteStride on sampler views are not findings (the data decodes the same).
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "gltf/load.h"

namespace pinnbake::gltf {

struct Finding {
  std::string object;  // JSON pointer-like path: "animations[0].samplers[2].input"
  std::string reason;
  // A key-data finding (times, non-finite or non-unit values) names its sampler: only a channel baked from
  // it makes it an error (require_valid's `baked`). -1: structural, always an error.
  int animation = -1, sampler = -1;
};

std::vector<Finding> validate(const Asset& asset);

// "FILE: object: reason" - the one-line error the CLI prints.
std::string format(const Asset& asset, const Finding& finding);

// Throws Error(bad_input) with the first finding (and the count of the others) if there are any.
// `baked`: the (animation, channel) pairs that will be baked; key-data findings of samplers no baked
// channel uses are then ignored (unbaked channels are written verbatim). Null: every finding counts.
void require_valid(const Asset& asset, const std::vector<std::pair<int, int>>* baked = nullptr);

// Throws Error(bad_input) "PATH: object: reason (and N more)" with the first of `findings`, if there are any.
void require_none(const std::string& path, const std::vector<Finding>& findings);

}  // namespace pinnbake::gltf
