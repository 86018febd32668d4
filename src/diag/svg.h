// An SVG per baked node, like the thesis's figures: the baked path projected on the plane of largest
// motion (PCA of the samples), colored by time, keys as red dots, the original curve dashed, axes
// labeled in scene units (plot_svg); a chain's strobe plot (strobe_svg); or, for rotation tracks, each axis's value against time
// (time_plot_svg: the rotation vector's x, y, z in radians); or a heat map of one number over a table of
// settings (heatmap_svg, `pinnbake explore`). Plain text, no dependencies, deterministic bytes.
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
  std::vector<double> key_times;                  // time_plot_svg: the keys' times
  std::string subtitle;                           // e.g. "spring exact  w=1.00 rad/s  max key miss 0"
};

std::string plot_svg(const PlotData& data);

// A chain at evenly spaced frames (the rope's strobe plot): per frame the chain's node positions (top first)
// as one polyline, light (first frame) to dark (last), projected on the plane of largest motion like
// plot_svg; keys as red dots. Each frame is `<polyline class="frame" data-time="T" data-world="x,y,z ...">`
// with the world positions to 9 digits, so tests and scripts read them back.
struct StrobeData {
  std::string title, subtitle;
  std::vector<double> times;                                 // per frame
  std::vector<std::vector<std::array<double, 3>>> frames;    // per frame, per chain node
  std::vector<std::array<double, 3>> keys;                   // key positions of chain nodes
};
std::string strobe_svg(const StrobeData& data);

// XML (and HTML) text and attribute escaping: & < > " ' as entities, characters XML 1.0 forbids dropped,
// invalid UTF-8 replaced by U+FFFD.
std::string xml_escape(const std::string& s);

// x, y and z against time in one panel: baked solid, original dashed, keys as dots, each axis its colour.
// The curves are written in data units (seconds, the value's unit) as `<polyline class="baked x" ...>`
// under one transform to the plot area, so their points read back as (time, value) to 9 digits.
std::string time_plot_svg(const PlotData& data, const std::string& value_label);

// A table of values as coloured cells (viridis from the smallest finite value to the largest), each cell
// labelled with its value; a non-finite value is a grey cell labelled "n/a" (e.g. a run that is not
// defined). Each cell is `<rect class="cell" data-row="R" data-col="C" data-value="V" ...>` (V to 9
// digits, "nan" for none), so tests and scripts read the numbers back.
struct HeatMap {
  std::string title, subtitle;
  std::string row_title, column_title;    // axis captions
  std::vector<std::string> rows, columns;  // labels, top to bottom / left to right
  std::vector<double> values;              // rows x columns, row-major
  std::string value_label;                 // colour bar caption, e.g. "log10 RMS error (m)"
};
// Throws std::invalid_argument when values.size() != rows x columns.
std::string heatmap_svg(const HeatMap& map);

}  // namespace pinnbake::diag
