// A bake as one self-contained HTML page (`bake --html`, `pinnbake view`): no network, everything it shows
// is inside the file (or, for a glTF over the embed limit, in the file beside it).
//
// What the page holds, top to bottom:
//   two synchronised three.js views, the original and the baked animation, with play/pause, a time
//   scrubber, speed, loop and a clip selector; in both, every translation key of the original as a marker
//   and every baked translation path as a line (both in the node's parent space);
//   the report's summary table (node, path, model, status, keys, key miss, residual, omega, iterations,
//   time), statuses colour-coded, sortable by any column;
//   per baked node its SVG plot and its waterfall PNG (diag/png.h: each loss term's waterfall on a log
//   viridis scale, and the loss history).
// three.js (core, WebGL renderer, GLTFLoader, OrbitControls) is the pinned npm package's ES modules,
// gzipped into the binary at build time (cmake/embed_js.cmake); the page inflates them with the browser's
// DecompressionStream and imports them from blob: URLs, rewriting their import specifiers. A pinnbake
// built without the package (README command 1) has no modules: three_modules() is empty.
//
// The page exposes window.pinnbake for tests and scripts: ready (a promise), seek(t), clips(),
// nodePosition(view, name) -> local [x, y, z] ('original' | 'baked'), rows() -> the table as objects,
// canvases() -> the two canvases' page rectangles, error (a load failure's message, or null).
#pragma once

#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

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

// Per row of the report's node list: what the node's section shows (either may be empty).
struct PageNode {
  std::string svg;  // plot (diag/svg.h)
  std::string png;  // waterfall and loss history (diag::waterfall_png)
};

struct Page {
  std::string title;
  PageModel original, baked;
  nlohmann::json file;          // the report's entry for this file (bake::file_json), its "nodes" the table
  std::vector<PageNode> nodes;  // parallel to file["nodes"] (missing entries: nothing to show)
};

// The page's bytes. Requires three_modules() (callers check, to name the fix in their error).
std::string html_page(const Page& page);

}  // namespace pinnbake::diag
