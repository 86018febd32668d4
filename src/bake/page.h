// The HTML page of a bake (diag/html.h): gathered from a bake just done (`bake --html`) or from the files
// an earlier bake left (`pinnbake view`), written atomically.
//
// What a page shows and where it comes from:
//   the baked glTF, the original glTF: embedded as GLB when that is at most --html-embed-bytes, else
//     linked by their path relative to the page (the page then needs an HTTP server to load them);
//   the table: the report's entry for the file (bake::file_json; `view` reads BAKED.report.json or --report);
//   per node the SVG plot (a bake renders it in memory; `view` reads the file the report names, if any)
//     and the waterfall PNG of its layer in the loss-diagnostics EXR (the one the report names).
// Like the report, the page is reproducible but for the fits' wall-clock times in its table.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "bake/bake.h"
#include "diag/html.h"

namespace pinnbake::bake {

struct PageSources {
  std::string baked, original;   // glTF paths; original may be "" (the page says so)
  nlohmann::json file;           // the report's entry for the baked file
  std::string diagnostics;       // EXR path, "" none
  std::vector<std::string> svgs; // per entry of file["nodes"], "" none
};

// `bake --html`: from a bake's result (FileResult::nodes' plot_svg).
PageSources bake_page_sources(const FileResult& result);

// `pinnbake view BAKED [--original IN] [--report R]`: the report defaults to BAKED.report.json when it
// exists, the original to the report's input path when that exists. Error(bad_input) naming the file for
// a missing or unreadable glTF or report.
PageSources view_page_sources(const std::string& baked, const std::string& original, const std::string& report);

// A glTF for the page: embedded (GLB bytes) when its GLB form has at most `embed_bytes` bytes, else
// linked by its path relative to the page's folder. Error(bad_input) for a file that is not glTF.
diag::PageModel page_model(const std::string& gltf_path, const std::string& page_path, long long embed_bytes);

// Error(usage) naming the fix when this pinnbake was built without three.js.
void require_three();

// Builds the page and writes it atomically to `page_path`; returns its size in bytes.
long long write_page(const PageSources& sources, const std::string& page_path, long long embed_bytes);

}  // namespace pinnbake::bake
