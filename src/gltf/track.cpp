#include "gltf/track.h"

namespace pinnbake::gltf {

const char* to_string(Path p) {
  switch (p) {
    case Path::translation: return "translation";
    case Path::rotation: return "rotation";
    case Path::scale: return "scale";
    case Path::weights: return "weights";
  }
  return "?";
}

const char* to_string(Interpolation i) {
  switch (i) {
    case Interpolation::step: return "STEP";
    case Interpolation::linear: return "LINEAR";
    case Interpolation::cubic: return "CUBICSPLINE";
  }
  return "?";
}

std::optional<Path> parse_path(std::string_view s) {
  for (Path p : {Path::translation, Path::rotation, Path::scale, Path::weights})
    if (s == to_string(p)) return p;
  return std::nullopt;
}

std::string Track::where() const {
  return "animations[" + std::to_string(animation) + "].channels[" + std::to_string(channel) + "]";
}

}  // namespace pinnbake::gltf
