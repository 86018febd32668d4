// Stage 2: the checks pinnbake needs before it touches animation data, as a flat list of
// single-reason checks. Each finding names one glTF object and one reason, e.g.
//   animations[0].samplers[2].input: times not strictly increasing at key 7
// Runs on a loaded Asset; extract_tracks() may assume every check passed.
// Choices (details at the top of validate.cpp): channels without target.node are ignored; CUBICSPLINE
// needs >= 2 keys (as the Khronos validator), STEP/LINEAR >= 1; times finite, >= 0, strictly increasing;
// rotation keys unit length within the validator's tolerance; each data check reports its first bad key.
// Missing input min/max and byteStride on sampler views are not findings (the data decodes the same).
#pragma once

#include <string>
#include <vector>

#include "gltf/load.h"

namespace pinnbake::gltf {

struct Finding {
  std::string object;  // JSON pointer-like path: "animations[0].samplers[2].input"
  std::string reason;
};

std::vector<Finding> validate(const Asset& asset);

// "FILE: object: reason" - the one-line error the CLI prints.
std::string format(const Asset& asset, const Finding& finding);

// Throws Error(bad_input) with the first finding (and the count of the others) if there are any.
void require_valid(const Asset& asset);

}  // namespace pinnbake::gltf
