// PNG renderings of the loss diagnostics, for people without an EXR viewer. One image per EXR layer
// (node), top to bottom:
//   a title line (node name, layer, index);
//   per loss term the file has (discovered from its channels, not a fixed list): the waterfall as a
//   heat map - time across, training progress (the rows' iterations) down, log10 of the value through
//   viridis - with tick labels, axis names and a colour bar in decades;
//   the loss history: every term's mean loss per row as a line, log10 scale, with a legend;
//   chain layers: per chain term its (t, u) map, time across and u (the chain's nodes) down.
// A fit solved in closed form trained nothing: instead of the waterfalls and the history (one row
// repeated) its image holds a note saying so, with the final loss per term (png_closed_form_height).
// 8-bit RGB through stb_image_write, deterministic bytes; labels in stb_easy_font (upper and lower case) at
// 2 pixels per stroke.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "diag/colour.h"
#include "diag/exr.h"

namespace pinnbake::diag {

// Layout, in pixels (the image is kPngWidth x png_height(terms)).
namespace png_layout {
constexpr int kPlotLeft = 88, kPlotWidth = 384;   // plot area of every panel, x
constexpr int kPlotTop = 24, kPlotHeight = 160;   // plot area, y within its panel
constexpr int kPanelHeight = kPlotTop + kPlotHeight + 40;
constexpr int kTitleHeight = 24;                  // above the first panel
constexpr int kPngWidth = kPlotLeft + kPlotWidth + 136;
constexpr int kNoteLine = 20;                     // a closed-form fit's note: a line of text
constexpr int kNoteTermsPerLine = 2;              // its final loss, this many terms per line
}  // namespace png_layout
constexpr int png_height(int terms, int chain_terms = 0) {
  return png_layout::kTitleHeight + (terms + 1 + chain_terms) * png_layout::kPanelHeight;
}
// A fit solved in closed form (diag::closed_form): the title, a note "closed form: no training" with the
// final loss per term (kNoteTermsPerLine a line), then its chain maps if any.
constexpr int png_note_height(int terms) {
  return 12 + (1 + (terms + png_layout::kNoteTermsPerLine - 1) / png_layout::kNoteTermsPerLine) * png_layout::kNoteLine;
}
constexpr int png_closed_form_height(int terms, int chain_terms = 0) {
  return png_layout::kTitleHeight + png_note_height(terms) + chain_terms * png_layout::kPanelHeight;
}

// The PNG bytes of one layer (the HTML report embeds the same images).
std::string waterfall_png(const LayerLosses& layer);

// Writes DIR/<exr stem>.<layer>.png for every layer of the diagnostics file (DIR is created, every
// file written atomically); returns the paths in layer order. Errors as read_loss_layers, Error(io) for DIR.
std::vector<std::string> write_waterfall_pngs(const std::string& exr_path, const std::string& dir);

}  // namespace pinnbake::diag
