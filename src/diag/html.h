// A bake as one self-contained HTML page (`bake --html`, `pinnbake view`): no network, everything it shows
// is inside the file (or, for a glTF over the embed limit, in the file beside it).
//
// What the page holds, top to bottom:
//   the 3D views of the original and the baked animation, side by side (one camera, one clock) or overlaid
//   in one view (the original ghosted), with play/pause, a time scrubber, speed, loop, a clip selector and
//   the keyboard (left/right one frame, shift ten, space play/pause, Home/End); the original view draws
//   each translation track's original curve (orange), the baked view its baked curve (blue), both every
//   original key (red dots); every animated node and every skin joint as a line skeleton (a dot per
//   node, a line to its parent where that is drawn too), meshes or not; a node's name on hover;
//   the report's table (node, path, model, solver, status, keys, key miss, deviation from the original,
//   the parameters not simply given, iterations, time), statuses colour-coded, sortable by any column; a
//   click on a row selects its node in 3D and scrolls to its plots;
//   per track its plot, drawn by the page from the glTFs' own tracks (x, y, z against time, baked solid,
//   original dashed, keys as dots; rotations as the rotation vector from the first key in degrees; a
//   rope as its strobe, the scene's up upwards) and its loss waterfalls (log10 viridis, a colour bar
//   with a tick per decade) and loss history.
// A node has one name everywhere (table, plots, labels): its glTF name, else "#<index>".
// three.js (core, WebGL renderer, GLTFLoader, OrbitControls) is the pinned npm package's ES modules,
// gzipped into the binary at build time (cmake/embed_js.cmake); the page inflates them with the browser's
// DecompressionStream and imports them from blob: URLs, rewriting their import specifiers. A pinnbake
// built without the package (README command 1) has no modules: three_modules() is empty.
//
// The page exposes window.pinnbake for tests and scripts: ready (a promise), error (a load failure's
// message, or null), firstFrame (performance.now() of the first frame drawn), seek(t), step(frames),
// clips(), selectClip(i), nodePosition(view, name) -> local [x, y, z] ('original' | 'baked'),
// nodeScreen(view, index) -> the node's page position, skeleton(view) -> node indices drawn, rows() ->
// the table as objects, select(index), selected(), overlay(on), show({meshes, textures, skeleton}), canvases() ->
// the views' canvases' page rectangles, plotted() -> per table row what its plot drew.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "diag/exr.h"

namespace pinnbake::diag {

// One gzipped ES module of three.js; `name` is the specifier's file name the page maps imports by.
struct EmbeddedModule {
  const char* name;
  const unsigned char* gz;
  std::size_t size;
};
const std::vector<EmbeddedModule>& three_modules();  // empty: built without the npm package three
extern const char* const kThreeVersion;               // "" when built without it

// RFC 4648 base64 with padding.
std::string base64(std::string_view bytes);

// One glTF the page shows: embedded as GLB bytes, or linked by a path relative to the page (browsers
// load a linked file only when the page is served over HTTP, not from file://).
struct PageModel {
  std::string label;  // file name, shown above its view
  std::string glb;    // the bytes to embed; empty when linked (or absent)
  std::string link;   // relative path; empty when embedded (or absent)
  bool present() const { return !glb.empty() || !link.empty(); }
};

// Per row of the report's node list: its loss diagnostics (losses_json), null none. The page draws them,
// and the plots, itself.
struct PageNode {
  nlohmann::json losses;
};

// A layer of the loss-diagnostics EXR as the page draws it: {rows, columns, iterations, times, terms:
// [{name, lo, hi, history}], u, chain: [{name, lo, hi}], z}. z: every plane (the terms', then the chain
// terms'; rows x columns, or u x columns) at one byte per cell, zlib-compressed, base64: 0 no positive
// value, 255 clamped (non-finite), else 1 + 253 (log10 v - lo) / (hi - lo) rounded, on one scale of whole
// decades [lo, hi] for all the terms (another for the chain terms): it covers their positive values from
// the largest down, at least 6 decades and at most 16, so a term at rounding level beside a real one
// stays at the bottom of the scale instead of being stretched into a pattern; history values to 4 digits.
nlohmann::json losses_json(const LayerLosses& layer);

struct Page {
  std::string title;
  PageModel original, baked;
  nlohmann::json file;          // the report's entry for this file (bake::file_json), its "nodes" the table
  std::vector<PageNode> nodes;  // parallel to file["nodes"] (missing entries: nothing to show)
};

// The page's bytes. Requires three_modules() (callers check, to name the fix in their error).
std::string html_page(const Page& page);

}  // namespace pinnbake::diag
