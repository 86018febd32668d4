// OpenEXR loss diagnostics: one multi-part scanline file per baked asset, one part per fit unit (a baked
// node's spring, rotation or rope fit), float32 channels, ZIP, written and read through OpenEXRCore
// (OpenEXR's C library); a reader for `pinnbake diag`, `--png` and the HTML page, which also reads the
// single-part layout of older bakes. docs/exr.md is the reference; in short, per unit part, named after the
// unit (the node name sanitised to [A-Za-z0-9_] and made unique):
//   <term>          the training waterfall (fit/result.h), columns x rows, one channel per loss term of the
//                   unit's model (spring: momentum, energy, keys, total)
//   history.<term>  row r = the mean loss term at the row's iteration, repeated along x
//   tu.<term>       chain models only (fit/result.h ChainMap): the final field's residual per term with
//                   time across (the waterfall's columns) and u down (row i = chain node i, top first)
// A part's data window is columns x max(waterfall rows, chain rows); below its own rows a waterfall repeats
// its last row and a chain map is 0. Each part carries the unit's metadata (node, model, status, solver
// counts, parameters, row iterations, column times, chain u, clamped values) as attributes, the first part
// the file's too (version, models, mode, seed, input, unit count).
#pragma once

#include <cstddef>
#include <cstdint>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "fit/result.h"

namespace pinnbake::diag {

class PlaneSpill;

// A fit report's waterfall and chain planes as PlaneSpill::add moved them into its file: float32, clamped
// as the EXR stores them, waterfall rows (row, term, column) then chain rows (row, term, column).
struct SpilledPlanes {
  const PlaneSpill* spill = nullptr;
  std::uint64_t offset = 0;  // of the first waterfall row in the file
  int rows = 0, terms = 0, columns = 0;
  int chain_rows = 0, chain_terms = 0;
  std::vector<int> row_clamps;  // per waterfall row: its values clamped to +-FLT_MAX
  int chain_clamps = 0;
  std::size_t bytes() const;
  void read_row(int row, float* out) const;        // waterfall row: terms x columns
  void read_chain_row(int row, float* out) const;  // chain row: chain_terms x columns
};

// Bytes of waterfall and chain planes a PlaneSpill holds in memory before it spills the rest to its
// file: a small bake never creates the file (its write, row reads and create/unlink would be a noticeable
// part of a bake that takes milliseconds); a 10,000-node bake (~1.3 GB of planes) holds only this much.
inline constexpr std::size_t kSpillMemoryBytes = std::size_t{8} << 20;

// The big part of a bake's fit reports, out of the reports until the EXR is written: the first
// memory_bytes of them in memory, the rest in an unnamed temporary file in `folder`, created when
// first needed (and unlinked as soon as it is created, so it never outlives the process, whatever
// happens), appended to as fits finish, read back row by row (pread). Thread-safe. Throws Error(io).
class PlaneSpill {
 public:
  explicit PlaneSpill(const std::string& folder, std::size_t memory_bytes = kSpillMemoryBytes);
  ~PlaneSpill();
  PlaneSpill(const PlaneSpill&) = delete;
  PlaneSpill& operator=(const PlaneSpill&) = delete;
  // Moves the report's waterfall planes and chain planes into the spill (they are cleared); the rest
  // of the report (terms, times, iterations, history, u) stays.
  SpilledPlanes add(fit::FitReport& report);
  void read(std::uint64_t offset, char* out, std::size_t n) const;
  std::uint64_t size() const;
  bool has_file() const;  // whether anything went past memory_bytes into the file

 private:
  std::string folder_;
  std::size_t memory_bytes_;
  int fd_ = -1;
  mutable std::mutex mutex_;
  // The reports held in memory, by offset: offsets [0, memory_used_); the file holds the ones after, from 0.
  struct Held {
    std::uint64_t offset;
    std::vector<float> floats;
  };
  std::vector<Held> memory_;
  std::uint64_t memory_used_ = 0;
  std::uint64_t end_ = 0;
};

struct NodeDiagnostics {
  NodeDiagnostics() = default;
  NodeDiagnostics(std::string name_, int node_, const fit::FitReport* report_, std::string model_, std::string status_,
                  const SpilledPlanes* spilled_ = nullptr, std::string deviation_ = {})
      : name(std::move(name_)), node(node_), report(report_), model(std::move(model_)), status(std::move(status_)),
        spilled(spilled_), deviation(std::move(deviation_)) {}

  std::string name;  // glTF node name (may be empty or clash: sanitised for the layer name)
  int node = -1;
  const fit::FitReport* report = nullptr;
  std::string model;   // as the report names it: "spring", ...
  std::string status;  // as the report names it: "ok", "capped", ...
  const SpilledPlanes* spilled = nullptr;  // the report's planes when PlaneSpill::add moved them out
  std::string deviation;  // the written curve against the original, as text; "" where not measured
};

struct ExrHeader {
  std::string version;
  std::string model;  // the models of the layers, comma-separated: "spring"
  std::string mode;   // "exact" | "soft"
  unsigned long long seed = 0;
  std::string input;  // input file name, informative
};

struct LayerLosses;

// Throws Error(io) on failure; writes atomically (temp + rename). Nodes without a waterfall are skipped.
// The pixels are streamed out a chunk (16 rows of one part) at a time, from the reports or their spills;
// OpenEXRCore holds the parts' headers.
// Returns the layer name of each node ("" for a skipped one), for the report. `layers`, when given,
// receives what read_loss_layers(path) reads back (float32 values, clamped as written), so a caller that
// renders the file it has just written (bake --html) need not read it.
std::vector<std::string> write_loss_exr(const std::string& path, const ExrHeader& header,
                                        const std::vector<NodeDiagnostics>& nodes,
                                        std::vector<LayerLosses>* layers = nullptr);

// What `pinnbake diag` prints, read back through OpenEXRCore.
struct NodeSummary {
  std::string layer;
  std::string name;
  int node = -1;
  int rows = 0;
  int columns = 0;
  fit::Losses final_loss;     // last own history row, per term (the history channels, sorted by name)
  double worst_time = 0;      // seconds: column of the largest final-row total
  double worst_total = 0;
  std::vector<int> iterations;
  std::vector<double> times;  // column times, seconds (float32 precision)
  std::string params;         // the model's parameters "symbol=value ..." as written (spring: "omega=.. k=.. ...")
  std::string counts;         // "adam=... lbfgs=... evals=..." as written (no wall time: reproducible bytes)
  std::string model, status;  // as the report names them
  std::string solver;          // "closed-form", "trained", "interpolant" ("" in files of the single-part layout)
  std::string optimizer, stop; // as the report names them ("" untrained, and in files written before them)
  std::string deviation;       // the written curve against the original, as written ("" where not measured)
  // Chain units (tu.<term>): per term its largest value over (t, u) and where.
  struct ChainWorst {
    std::string term;
    double value = 0, time = 0, u = 0;
  };
  std::vector<double> u;  // the chain's rows; empty for a node without a chain map
  std::vector<ChainWorst> chain;
};
struct ExrSummary {
  ExrHeader header;
  int width = 0, height = 0;  // the units' shared columns; the tallest part's rows
  int clamped = 0;  // non-finite or out-of-float-range values the writer clamped to +-FLT_MAX
  std::vector<NodeSummary> nodes;
};

// Throws Error(bad_input) for a file that is not a pinnbake diagnostics EXR (either layout), Error(io)
// when unreadable.
ExrSummary read_loss_exr(const std::string& path);

// Every loss term of every unit, for renderers (diag/png.h). The terms are whatever waterfall channels the
// unit's part has, in the file's (sorted) channel order, each with its history rows when present; planes
// are cropped to the unit's own rows. Errors as read_loss_exr.
struct LayerLosses {
  std::string layer, name;
  int node = -1;
  std::string solver;           // as NodeSummary::solver: "closed-form" (nothing trained), "trained", ...
  int rows = 0, columns = 0;
  std::vector<int> iterations;  // per row
  std::vector<double> times;    // per column, seconds
  struct Term {
    std::string name;
    std::vector<float> waterfall;  // rows x columns, row-major
    std::vector<float> history;    // rows; empty when the file has no history channel for the term
  };
  std::vector<Term> terms;
  std::vector<double> u;         // chain rows (u along the chain); empty without a chain map
  std::vector<Term> chain_terms; // the tu.<term> planes, u.size() x columns (no history)
};
std::vector<LayerLosses> read_loss_layers(const std::string& path);

// What the PNG and the page show for a fit solved in closed form instead of a waterfall (one row repeated):
// this, then the fit's final loss per term.
inline constexpr const char* kClosedFormText = "closed form: no training";
// A layer of a fit that trained nothing: solved in closed form (older files without a solver: no row past
// iteration 0).
bool closed_form(const LayerLosses& layer);

std::string sanitize_layer_name(const std::string& name);  // "Arm.L 01" -> "Arm_L_01"; empty -> "node"
// Sanitised, unique layer (part) names for the given node names, in order.
std::vector<std::string> layer_names(const std::vector<std::string>& names);

}  // namespace pinnbake::diag
