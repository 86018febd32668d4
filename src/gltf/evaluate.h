// Evaluate a track at any time exactly as glTF 2.0 Appendix C says: STEP, LINEAR (slerp on the
// shortest path for rotations), CUBICSPLINE (Hermite, tangents scaled by the key interval, rotations
// normalised after), clamped to the first/last key outside the key range.
#pragma once

#include <vector>

#include "gltf/track.h"

namespace pinnbake::gltf {

// Writes track.components numbers to out.
void evaluate(const Track& track, double t, double* out);
std::vector<double> evaluate(const Track& track, double t);

}  // namespace pinnbake::gltf
