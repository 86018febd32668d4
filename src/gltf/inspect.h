// `pinnbake inspect`: a plain summary of an asset's animations and tracks, as JSON or as a readable
// table. Works on tracks from extract_tracks() of a validated asset; value ranges are over the key
// values only (CUBICSPLINE tangents are not values).
#pragma once

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

#include "gltf/load.h"
#include "gltf/track.h"

namespace pinnbake::gltf {

struct AnimationSummary {
  int index = -1;
  std::string name;   // "" when the animation has none
  int channels = 0;   // as stored, including channels pinnbake ignores (no target.node)
  int tracks = 0;     // channels extracted as tracks
  double start = 0.0, end = 0.0;  // s, first and last key time over its tracks (0, 0 without tracks)
};

struct TrackSummary {
  int animation = -1, channel = -1, node = -1;
  std::string node_name;  // "" when the node has none
  Path path = Path::translation;
  Interpolation interpolation = Interpolation::linear;
  int components = 0;
  int keys = 0;
  double start = 0.0, end = 0.0;  // s, first and last key time
  std::vector<double> min, max;   // per component, over the key values
};

struct Summary {
  std::string file;
  bool binary = false;
  int nodes = 0;
  std::vector<AnimationSummary> animations;
  std::vector<TrackSummary> tracks;  // in the order of `tracks` given to inspect()
};

Summary inspect(const Asset& asset, const std::vector<Track>& tracks);

// {"file", "binary", "nodes", "animations": [{"index", "name", "channels", "tracks", "start", "end"}],
//  "tracks": [{"animation", "channel", "node", "node_name", "path", "interpolation", "components", "keys",
//  "start", "end", "min": [...], "max": [...]}]}
nlohmann::json to_json(const Summary& summary);
// A header line, one line per animation, then a table with one row per track.
std::string to_text(const Summary& summary);

}  // namespace pinnbake::gltf
