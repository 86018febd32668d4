// An SVG per baked node, like the thesis's figures: the baked path projected on the plane of largest
// motion (PCA of the samples), colored by time, keys as red dots, the original curve dashed, axes
// labeled in scene units. Plain text, no dependencies, deterministic bytes.
#pragma once

#include <array>
#include <string>
#include <vector>

namespace pinnbake::diag {

struct PlotData {
  std::string title;                              // node name
  std::vector<double> times;                      // baked samples
  std::vector<std::array<double, 3>> baked;       // positions at `times`
  std::vector<std::array<double, 3>> original;    // original curve at `times`
  std::vector<std::array<double, 3>> keys;        // key positions
  std::string subtitle;                           // e.g. "spring exact  w=1.00 rad/s  max key miss 0"
};

std::string plot_svg(const PlotData& data);

}  // namespace pinnbake::diag
