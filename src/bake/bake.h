// The bake, end to end: load -> validate -> extract -> select tracks -> per-node settings -> fit a model
// per track (in parallel) -> sample -> write the glTF -> EXR diagnostics, SVG plots -> JSON report -> HTML
// page (--html, bake/page.h).
//
// Output bytes (glTF, EXR, SVG) depend only on the inputs and settings: fits are single-threaded and
// written by index, so any --jobs gives the same files. The report adds wall-clock seconds.
// Several inputs: each is baked in turn into the output folder under its own file name; --shard I/N
// keeps the inputs whose position in the sorted input list is I modulo N.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "bake/config.h"
#include "bake/model.h"
#include "bake/options.h"
#include "bake/sample.h"
#include "core/error.h"
#include "diag/exr.h"
#include "gltf/write.h"

namespace pinnbake::bake {

// One fit unit's result (a node's track; a chain reports on its top node).
struct NodeResult {
  UnitFit fit;
  std::string name;  // node name
  int node = -1, animation = -1, channel = -1;
  gltf::Path path = gltf::Path::translation;
  std::string interpolation;  // written interpolation
  NodeStatus status = NodeStatus::ok;
  int keys = 0;     // over the unit's tracks
  int samples = 0;  // written, over the unit's tracks
  double max_key_miss = 0, rms_key_miss = 0;  // scene units, on the written (float32) curves; worst track
  double max_cubic_deviation = 0;             // cubic output: written curve vs the model
  // The written curve against the original as glTF plays both (bake/sample.h), worst track; measured for
  // tracks a physics fit wrote or rejected as implausible (`measured`), not for ropes' new channels.
  Deviation deviation;
  bool deviation_measured = false;
  std::string layer;                          // EXR layer, "" when none
  std::string plot;                           // SVG path, "" when none
  // The report's waterfall and chain planes, moved into the bake's spill file as the fit finished (the
  // report keeps the rest) so a bake holds O(fits in flight) of them; no spill: they stay in the report.
  diag::SpilledPlanes spilled;
};

struct FileResult {
  std::string input, output;
  std::string page;                             // --html page path, "" when none
  std::string input_sha256, output_sha256;
  long long input_bytes = 0, output_bytes = 0;  // output_bytes: every file written for the glTF (.bin too)
  std::vector<std::string> written;             // glTF files written
  std::string diagnostics;                      // EXR path, "" when none
  std::string report;                           // this file's report path, "" when combined
  std::vector<NodeResult> nodes;
  std::vector<std::string> warnings;
  double seconds = 0;
  Exit error = Exit::ok;  // non-ok: this input failed (message in error_message), nothing written
  std::string error_message;
  // With --html, what the page shows that the fields above do not hold, so it is built without reading
  // anything back: the GLB forms of the output and the input (bake::page_glb) and the EXR's layers as
  // written. bake_page_sources() moves them out.
  std::string output_glb, input_glb;
  std::vector<diag::LayerLosses> losses;
};

// Progress: (fits done, fits in this file, file label). Called from worker threads, serialised.
using Progress = std::function<void(int done, int total, const std::string& file)>;

// Bakes one input into `output`. Throws Error for a failing input (nothing is written then).
// `claims`: the files earlier inputs of a batch wrote into the same folder (gltf::WriteOptions::claims).
FileResult bake_file(const std::string& input, const std::string& output, const BakeOptions& options,
                     const Config& config, const Progress& progress = {}, gltf::OutputClaims* claims = nullptr);

// The same bake from bytes in memory to GLB bytes, no file read or written (no diagnostics, no plots):
// the fuzzer's entry. `name` stands for the path in messages; external URIs are refused.
std::string bake_memory(const std::string& bytes, const std::string& name, const BakeOptions& options);

struct RunSummary {
  std::vector<FileResult> files;
  std::string report;  // combined report path (--report with several inputs), "" otherwise
  Exit exit = Exit::ok;
};

// The inputs of this shard, in sorted order.
std::vector<std::string> shard_inputs(std::vector<std::string> inputs, const Shard& shard);

// Bakes every input of the shard; a failing input is recorded and the others go on. Throws Error(usage)
// for inconsistent options (e.g. several inputs without an output folder).
RunSummary bake_all(const BakeOptions& options, const Progress& progress = {});

}  // namespace pinnbake::bake
