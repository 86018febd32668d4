// Plain structs that mirror glTF animation data. A Track is one animation channel with its sampler
// decoded to doubles (exact for every glTF component type), in the node's local (parent) space.
//
// Layout: `values` holds `times.size() * components` numbers, key-major. For CUBICSPLINE,
// `in_tangents` / `out_tangents` have the same layout and are the stored glTF tangents, i.e.
// derivatives per second (the spec multiplies them by the key interval when evaluating).
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace pinnbake::gltf {

enum class Path { translation, rotation, scale, weights };
enum class Interpolation { step, linear, cubic };

// glTF stores times and values as float32: the double a float accessor gives back for v.
inline double as_float32(double v) { return static_cast<double>(static_cast<float>(v)); }

const char* to_string(Path);           // "translation", ...
const char* to_string(Interpolation);  // "STEP", "LINEAR", "CUBICSPLINE"
// The inverse of to_string(Path): a glTF target.path, nullopt for any other string.
std::optional<Path> parse_path(std::string_view);

struct Track {
  int animation = -1;  // index into gltf.animations
  int channel = -1;    // index into animations[animation].channels
  int sampler = -1;    // index into animations[animation].samplers
  int node = -1;       // target node
  Path path = Path::translation;
  Interpolation interpolation = Interpolation::linear;
  int components = 3;  // 3 translation/scale, 4 rotation (x,y,z,w), morph target count for weights
  std::vector<double> times;
  std::vector<double> values;
  std::vector<double> in_tangents;   // cubic only
  std::vector<double> out_tangents;  // cubic only

  int key_count() const { return static_cast<int>(times.size()); }
  // "animations[0].channels[3]": the name warnings and errors use for this track.
  std::string where() const;
};

}  // namespace pinnbake::gltf
