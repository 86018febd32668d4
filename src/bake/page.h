// The HTML page of a bake (diag/html.h): gathered from a bake just done (`bake --html`, from what the bake
// holds in memory: it reads no file back) or from the files an earlier bake left (`pinnbake view`), then
// built by the one write_page() and written atomically.
//
// What a page shows and where it comes from:
//   the baked glTF, the original glTF: embedded as GLB when that is at most --html-embed-bytes; else
//     linked (the page then needs an HTTP server to load them): where it lies when it is in the page's
//     folder (a .gltf's .bin and images are beside it, where its URIs name them), else its GLB form (buffers
//     and images inside) is written beside the page as PAGE.baked.glb / PAGE.original.glb and linked by
//     that name, so the page's folder holds everything it links;
//   the table: the report's entry for the file (bake::file_json; `view` reads BAKED.report.json or --report);
//   per node the losses of its layer in the loss-diagnostics EXR (a bake has the layers it wrote;
//     `view` reads the EXR the report names); the page draws the plots itself from the two glTFs.
// Like the report, the page is reproducible but for the fits' wall-clock times in its table.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "bake/bake.h"
#include "diag/exr.h"
#include "diag/html.h"
#include "gltf/write.h"

namespace pinnbake::bake {

struct PageSources {
  std::string baked, original;           // glTF paths (labels; links over the embed limit); original "" none
  std::string baked_glb, original_glb;   // their GLB forms (page_glb)
  nlohmann::json file;                   // the report's entry for the baked file
  std::string diagnostics;               // EXR path, "" none
  std::vector<diag::LayerLosses> losses; // its layers (diag::read_loss_layers)
};

// `bake --html`: from a bake's result (the page fields, which it moves out of `result`). Reads nothing.
PageSources bake_page_sources(FileResult& result);

// `pinnbake view BAKED [--original IN] [--report R]`: the report defaults to BAKED.report.json when it
// exists, the original to the report's input path when that exists. Error(bad_input) naming the file for
// a missing or unreadable glTF, report or EXR.
PageSources view_page_sources(const std::string& baked, const std::string& original, const std::string& report);

// The GLB form of a glTF as the page embeds it: one file, a .gltf's .bin and data URIs inside. Of an asset
// with a bake's replacements it is the baked glTF (gltf::serialize to .glb: what a .glb output holds).
std::string page_glb(const gltf::Asset& asset, const std::vector<gltf::Track>& replacements = {},
                     const gltf::WriteOptions& options = {});

// A file the page links, to be written beside it.
struct PageFile {
  std::string path, bytes;
};

// A glTF for the page: embedded (its GLB form `glb`) when that has at most `embed_bytes` bytes; else linked
// by its file name when it lies in the page's folder, else by the name of its GLB form's copy beside the
// page, PAGE_STEM.<role>.glb, which `copy` receives (its path empty when nothing is to be copied).
diag::PageModel page_model(const std::string& gltf_path, const std::string& glb, const std::string& page_path,
                           long long embed_bytes, const std::string& role, PageFile& copy);

// Error(usage) naming the fix when this pinnbake was built without three.js.
void require_three();

// Builds the page and writes it atomically to `page_path`, after the copies it links (page_model), each
// written atomically too; returns the page's size in bytes. Error(bad_input) naming both when a copy would
// overwrite the baked or the original glTF.
long long write_page(const PageSources& sources, const std::string& page_path, long long embed_bytes);

}  // namespace pinnbake::bake
