#include "gltf/inspect.h"

#include <algorithm>
#include <cstdio>

namespace pinnbake::gltf {

namespace {

std::string g6(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

std::string plural(std::size_t n, const char* word) {
  return std::to_string(n) + " " + word + (n == 1 ? "" : "s");
}

// Fixed-width column: pads `s` to `width`, or leaves it whole when longer (a table never hides data),
// then still a space from the next column.
std::string col(const std::string& s, std::size_t width, bool right = false) {
  if (s.size() >= width) return right ? " " + s : s + " ";
  const std::string pad(width - s.size(), ' ');
  return right ? pad + s : s + pad;
}

}  // namespace

Summary inspect(const Asset& asset, const std::vector<Track>& tracks) {
  const auto& m = asset.model;
  Summary s;
  s.file = asset.path;
  s.binary = asset.binary;
  s.nodes = static_cast<int>(m.nodes.size());
  for (std::size_t a = 0; a < m.animations.size(); ++a) {
    AnimationSummary as;
    as.index = static_cast<int>(a);
    as.name = m.animations[a].name;
    as.channels = static_cast<int>(m.animations[a].channels.size());
    s.animations.push_back(as);
  }
  for (const Track& t : tracks) {
    TrackSummary ts;
    ts.animation = t.animation;
    ts.channel = t.channel;
    ts.node = t.node;
    if (t.node >= 0 && static_cast<std::size_t>(t.node) < m.nodes.size())
      ts.node_name = m.nodes[static_cast<std::size_t>(t.node)].name;
    ts.path = t.path;
    ts.interpolation = t.interpolation;
    ts.components = t.components;
    ts.keys = t.key_count();
    if (!t.times.empty()) ts.start = t.times.front(), ts.end = t.times.back();
    const std::size_t c = static_cast<std::size_t>(std::max(t.components, 0));
    if (c > 0 && t.values.size() >= c) {
      ts.min.assign(t.values.begin(), t.values.begin() + static_cast<std::ptrdiff_t>(c));
      ts.max = ts.min;
      for (std::size_t i = c; i + c <= t.values.size(); i += c)
        for (std::size_t k = 0; k < c; ++k) {
          ts.min[k] = std::min(ts.min[k], t.values[i + k]);
          ts.max[k] = std::max(ts.max[k], t.values[i + k]);
        }
    }
    if (t.animation >= 0 && static_cast<std::size_t>(t.animation) < s.animations.size()) {
      AnimationSummary& as = s.animations[static_cast<std::size_t>(t.animation)];
      as.start = as.tracks == 0 ? ts.start : std::min(as.start, ts.start);
      as.end = as.tracks == 0 ? ts.end : std::max(as.end, ts.end);
      ++as.tracks;
    }
    s.tracks.push_back(std::move(ts));
  }
  return s;
}

nlohmann::json to_json(const Summary& s) {
  nlohmann::json j = {{"file", s.file}, {"binary", s.binary}, {"nodes", s.nodes},
                      {"animations", nlohmann::json::array()}, {"tracks", nlohmann::json::array()}};
  for (const auto& a : s.animations)
    j["animations"].push_back({{"index", a.index}, {"name", a.name}, {"channels", a.channels}, {"tracks", a.tracks},
                               {"start", a.start}, {"end", a.end}});
  for (const auto& t : s.tracks)
    j["tracks"].push_back({{"animation", t.animation}, {"channel", t.channel}, {"node", t.node},
                           {"node_name", t.node_name}, {"path", to_string(t.path)},
                           {"interpolation", to_string(t.interpolation)}, {"components", t.components},
                           {"keys", t.keys}, {"start", t.start}, {"end", t.end}, {"min", t.min}, {"max", t.max}});
  return j;
}

std::string to_text(const Summary& s) {
  std::string out = s.file + ": " + (s.binary ? "GLB" : "glTF") + ", " + plural(static_cast<std::size_t>(s.nodes), "node") +
                    ", " + plural(s.animations.size(), "animation") + ", " + plural(s.tracks.size(), "track") + "\n";
  for (const auto& a : s.animations) {
    out += "animation " + std::to_string(a.index) + (a.name.empty() ? "" : " \"" + a.name + "\"") + ": " +
           plural(static_cast<std::size_t>(a.channels), "channel") + ", " + plural(static_cast<std::size_t>(a.tracks), "track");
    if (a.tracks > 0) out += ", " + g6(a.start) + " .. " + g6(a.end) + " s";
    out += "\n";
  }
  if (s.tracks.empty()) return out;
  out += col("anim", 5, true) + col("ch", 4, true) + "  " + col("node", 18) + col("path", 13) + col("interp", 13) +
         col("keys", 5, true) + "  " + col("time (s)", 16) + "values [min, max] per component\n";
  for (const auto& t : s.tracks) {
    std::string node = std::to_string(t.node);
    if (!t.node_name.empty()) node += " " + t.node_name;
    std::string ranges;
    for (std::size_t k = 0; k < t.min.size() && k < t.max.size(); ++k)
      ranges += (k ? " [" : "[") + g6(t.min[k]) + ", " + g6(t.max[k]) + "]";
    out += col(std::to_string(t.animation), 5, true) + col(std::to_string(t.channel), 4, true) + "  " + col(node, 18) +
           col(to_string(t.path), 13) + col(to_string(t.interpolation), 13) + col(std::to_string(t.keys), 5, true) + "  " +
           col(g6(t.start) + " .. " + g6(t.end), 16) + ranges + "\n";
  }
  return out;
}

}  // namespace pinnbake::gltf
