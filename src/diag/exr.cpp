// OpenEXR loss diagnostics. File layout (one single-part scanline file, ZIP or ZIPS, FLOAT channels):
//
//   data window   (0,0)-(columns-1, rows-1): columns = the shared waterfall time grid, rows = the
//                 largest waterfall's row count; a node with fewer rows repeats its last row.
//   channels      <L>.momentum <L>.energy <L>.keys <L>.total                 waterfall pixels
//                 <L>_history.momentum|energy|keys|total                     row r = history[r], along x
//                 <L>_tu.momentum|constitutive|keys                          chains: time x u (exr.h)
//                 L = sanitize_layer_name(node name), made unique with _2, _3, ... so that none of L,
//                 L_history, L_tu equals another node's. L is [A-Za-z0-9_] only, so the
//                 '.' is the one layer separator and EXR's name sort keeps each layer's channels together.
//   attributes    pinnbakeVersion  string      pinnbake version that wrote the file
//                 pinnbakeModel    string      "spring"
//                 pinnbakeMode     string      "exact" | "soft"
//                 pinnbakeSeed     string      decimal uint64 (no 64-bit integer attribute in EXR)
//                 pinnbakeInput    string      input file name
//                 pinnbakeNodes    stringvector "L=index:name", one per layer, in write order; the marker
//                                              that makes a file a pinnbake diagnostics file
//                 pinnbakeClamped  int         values clamped to +-FLT_MAX (non-finite in the report)
//                 pinnbake.L.iterations floatvector  row iterations (exact: checked <= 2^24)
//                 pinnbake.L.times      floatvector  column times, seconds
//                 pinnbake.L.params     string "omega=.. k=.. m=.. c=.. anchor=x,y,z L0=.."
//                 pinnbake.L.counts     string "adam=.. lbfgs=.. evals=.." (no wall time: bytes reproducible)
//                 pinnbake.L.model      string the model as the report names it ("spring", ...)
//                 pinnbake.L.status     string the node's status as the report names it ("ok", "capped", ...)
//                 pinnbake.L.u          floatvector  chain layers only: u of each row of <L>_tu.<term>
//   A bake without any waterfall gets a 1x1 file with the one channel "empty" and an empty table.
//   Layer names are capped at kMaxLayerChars so every attribute name stays far below EXR's 255-character
//   limit for names.
//
// Written by pinnbake itself (diag/exr_format.h: the header and ZIP chunks; the bytes OpenEXRCore wrote for
// the same file, without its int16_t channel count and its quadratic attribute lists), read with
// OpenEXRCore, OpenEXR's C library, not its C++ classes (Imf), which cost every pinnbake start 2.7 ms, a
// third of `pinnbake --version` (bench/README.md, "Process start"); its ZIP chunks are taken apart here
// too (exr_format.h), other compressions by OpenEXRCore's decoder.
//
// The file is streamed a row at a time into an AtomicFile (core/fs.h), so the temporary-then-rename and
// the cleanup of the temporary on failure are the same code every other writer uses, and a 10,000-node
// file is never whole in memory (bake spills the waterfalls: PlaneSpill, exr.h); reading goes
// through read_file too, which separates "cannot read the bytes" (io) from "the bytes are not a
// pinnbake diagnostics EXR" (bad_input).
#include "diag/exr.h"

#include <openexr.h>

#include <dlfcn.h>
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cfloat>
#include <cstdint>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <set>
#include <stdexcept>

#include "core/error.h"
#include "core/fs.h"
#include "diag/exr_format.h"

namespace pinnbake::diag {

namespace {

// Long enough for any sensible node name, short enough that "pinnbake.<L>_history..." and the
// attribute names stay well inside EXR's 255 characters per name.
constexpr std::size_t kMaxLayerChars = 48;
// Floats represent every integer up to 2^24 exactly; iteration counts are stored as floats.
constexpr int kMaxExactIteration = 1 << 24;
// Bytes of one 16-row ZIP block (16 rows of every channel of every node) above which the file is ZIPS
// (1-row blocks). OpenEXR holds a block and two compressor buffers of its size while writing, about
// 140 KB per node with ZIP: 2 GB for a 10,000-node bake. 16-row blocks compress a small file twice as
// well (a 1-node waterfall: 21 KB against 41 KB); from ~100 nodes the two are the same size (1,000 nodes:
// 37.8 MB ZIP, 37.7 MB ZIPS). So small files keep ZIP and the write's memory stays under ~3 x this.
constexpr std::size_t kMaxZipBlockBytes = std::size_t{4} << 20;
// zlib's fastest level: the default (6) spent ~3 ms of a 40 ms single-node bake deflating one 128 x 64
// waterfall, for a file only ~10 % smaller.
constexpr int kZipLevel = 1;
// Bytes of chunks gathered before each write of the file.
constexpr std::size_t kWriteBuffer = std::size_t{1} << 20;
// Reader guard against corrupt headers announcing absurd data windows (pixels per channel).
constexpr long long kMaxPixels = 1LL << 26;

constexpr const char* kAttrNodes = "pinnbakeNodes";
constexpr const char* kEmptyChannel = "empty";  // the one channel of a file without nodes
const std::string kHistorySuffix = "_history";
const std::string kChainSuffix = "_tu";

// float32 conversion that never produces inf/NaN (and never converts an out-of-range double, which
// is undefined behaviour): such values become +-FLT_MAX and are counted.
struct Clamper {
  int count = 0;
  float operator()(double v) {
    if (std::isnan(v)) {
      ++count;
      return FLT_MAX;
    }
    if (v > static_cast<double>(FLT_MAX)) {
      ++count;
      return FLT_MAX;
    }
    if (v < -static_cast<double>(FLT_MAX)) {
      ++count;
      return -FLT_MAX;
    }
    return static_cast<float>(v);
  }
};

std::string fmt_g(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return buf;
}

std::string one_line(std::string s) {
  std::replace(s.begin(), s.end(), '\n', ' ');
  std::replace(s.begin(), s.end(), '\r', ' ');
  return s;
}

std::string params_string(const fit::FitReport& r) {
  std::string out;
  for (const fit::Parameter& p : r.parameters) {
    out += (out.empty() ? "" : " ") + p.symbol + "=";
    for (std::size_t i = 0; i < p.value.size(); ++i) out += (i ? "," : "") + fmt_g(p.value[i]);
  }
  return out;
}

std::string counts_string(const fit::FitReport& r) {
  return "adam=" + std::to_string(r.adam_iterations) + " lbfgs=" + std::to_string(r.lbfgs_iterations) +
         " evals=" + std::to_string(r.evaluations);  // no seconds: the file must be byte-identical between runs
}

std::string attr_name(const std::string& layer, const char* what) { return "pinnbake." + layer + "." + what; }

// Row y of planes (each rows x cols, row-major) as the file stores it: float32 clamped by Clamper, term
// after term, into out (planes.size() x cols). Returns how many values were clamped. The spill, the
// header's count and the in-memory write all go through it, so they agree.
template <class T>
int clamped_row(const std::vector<std::vector<T>>& planes, int y, std::size_t cols, float* out) {
  Clamper clamp;
  for (const std::vector<T>& p : planes)
    for (std::size_t x = 0; x < cols; ++x) *out++ = clamp(p[static_cast<std::size_t>(y) * cols + x]);
  return clamp.count;
}

struct Layer {
  const NodeDiagnostics* node;
  std::string name;
};

// OpenEXRCore reads the files (pinnbake writes them itself, diag/exr_format.h), and is loaded by its
// soname on the first read, not linked: a library the process maps costs every start, `pinnbake
// --version` and every bake, which never read an EXR (bench/README.md, "Issue 10 on this machine (5)":
// ~0.25 ms with the zlib it needs, which pinnbake links statically for its own deflate).
#define PINNBAKE_CORE_FUNCTIONS(X)                                                                        \
  X(exr_start_read) X(exr_finish) X(exr_get_error_code_as_string) X(exr_get_storage) X(exr_get_data_window) \
  X(exr_get_channels) X(exr_get_attribute_by_name) X(exr_get_scanlines_per_chunk) X(exr_get_compression)    \
  X(exr_read_scanline_chunk_info) X(exr_decoding_initialize) X(exr_decoding_update)        \
  X(exr_decoding_choose_default_routines) X(exr_decoding_run) X(exr_decoding_destroy)

struct Core {
#define PINNBAKE_CORE_POINTER(f) decltype(&::f) f = nullptr;
  PINNBAKE_CORE_FUNCTIONS(PINNBAKE_CORE_POINTER)
#undef PINNBAKE_CORE_POINTER
};

// Throws Error(io) when the library or one of its functions is missing (then the next call tries again).
const Core& core() {
  static const Core loaded = [] {
    void* lib = ::dlopen(PINNBAKE_OPENEXRCORE, RTLD_NOW | RTLD_LOCAL);
    if (!lib) fail(Exit::io, std::string("cannot load OpenEXR's C library, which reads EXR files: ") + ::dlerror());
    Core c;
#define PINNBAKE_CORE_LOAD(f)                                                                  \
  c.f = reinterpret_cast<decltype(&::f)>(::dlsym(lib, #f));                                     \
  if (!c.f) fail(Exit::io, std::string(PINNBAKE_OPENEXRCORE ": no function " #f));
    PINNBAKE_CORE_FUNCTIONS(PINNBAKE_CORE_LOAD)
#undef PINNBAKE_CORE_LOAD
    return c;
  }();
  return loaded;
}

// What OpenEXRCore's callbacks share with the code that called into the library: the library's last
// error message (it reports through return codes and this callback). While it lives, it is this thread's
// stream: the error callback cannot ask the context for its user data, whose lock the library holds
// while it reports (exr_get_user_data there deadlocks).
struct CoreStream {
  CoreStream() : outer_(current) { current = this; }
  CoreStream(const CoreStream&) = delete;
  CoreStream& operator=(const CoreStream&) = delete;
  ~CoreStream() { current = outer_; }
  // The message for a failed call.
  std::string failure(exr_result_t rv) const {
    return one_line(message.empty() ? core().exr_get_error_code_as_string(rv) : message);
  }
  std::string message;
  static thread_local CoreStream* current;

 private:
  CoreStream* outer_;
};
thread_local CoreStream* CoreStream::current = nullptr;

void on_core_error(exr_const_context_t, exr_result_t code, const char* msg) {
  if (CoreStream::current) CoreStream::current->message = msg ? msg : core().exr_get_error_code_as_string(code);
}

// A failed OpenEXRCore call, or a file the reader cannot take: reported as bad_input.
struct CoreFailure : std::runtime_error {
  using std::runtime_error::runtime_error;
};

void check(const CoreStream& stream, exr_result_t rv) {
  if (rv == EXR_ERR_SUCCESS) return;
  throw CoreFailure(stream.failure(rv));
}

// An OpenEXRCore (read) context, finished on every path.
class CoreContext {
 public:
  CoreContext() = default;
  CoreContext(const CoreContext&) = delete;
  CoreContext& operator=(const CoreContext&) = delete;
  ~CoreContext() {
    if (ctx) core().exr_finish(&ctx);
  }
  exr_context_t ctx = nullptr;
};

// An OpenEXRCore decode pipeline, destroyed on every path; end() is the checked destroy.
struct Decoder {
  explicit Decoder(exr_decode_pipeline_t initial) : p(initial) {}
  Decoder(const Decoder&) = delete;
  Decoder& operator=(const Decoder&) = delete;
  ~Decoder() { end(); }
  exr_result_t end() {
    if (!ctx) return EXR_ERR_SUCCESS;
    const exr_result_t rv = core().exr_decoding_destroy(ctx, &p);
    ctx = nullptr;
    return rv;
  }
  exr_decode_pipeline_t p;
  exr_const_context_t ctx = nullptr;  // set once initialised
};

// The caller's side of one channel of an OpenEXRCore codec: float32 pixels, rows `line` floats apart.
void float_strides(exr_coding_channel_info_t& c, std::size_t line) {
  c.user_pixel_stride = sizeof(float);
  c.user_line_stride = static_cast<int32_t>(line * sizeof(float));
  c.user_data_type = EXR_PIXEL_FLOAT;
  c.user_bytes_per_element = sizeof(float);
}

}  // namespace

std::size_t SpilledPlanes::bytes() const {
  return (static_cast<std::size_t>(rows) * terms + static_cast<std::size_t>(chain_rows) * chain_terms) *
         static_cast<std::size_t>(columns) * sizeof(float);
}

void SpilledPlanes::read_row(int row, float* out) const {
  const std::size_t n = static_cast<std::size_t>(terms) * static_cast<std::size_t>(columns) * sizeof(float);
  spill->read(offset + static_cast<std::uint64_t>(row) * n, reinterpret_cast<char*>(out), n);
}

void SpilledPlanes::read_chain_row(int row, float* out) const {
  const std::size_t n = static_cast<std::size_t>(chain_terms) * static_cast<std::size_t>(columns) * sizeof(float);
  const std::uint64_t chain = offset + static_cast<std::uint64_t>(rows) * terms * columns * sizeof(float);
  spill->read(chain + static_cast<std::uint64_t>(row) * n, reinterpret_cast<char*>(out), n);
}

PlaneSpill::PlaneSpill(const std::string& folder, std::size_t memory_bytes)
    : folder_(folder.empty() ? "." : folder), memory_bytes_(memory_bytes) {}

PlaneSpill::~PlaneSpill() {
  if (fd_ >= 0) ::close(fd_);
}

std::uint64_t PlaneSpill::size() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return end_;
}

bool PlaneSpill::has_file() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return fd_ >= 0;
}

SpilledPlanes PlaneSpill::add(fit::FitReport& report) {
  fit::Waterfall& w = report.waterfall;
  fit::ChainMap& cm = report.chain;
  SpilledPlanes sp;
  sp.spill = this;
  sp.rows = w.rows();
  sp.terms = static_cast<int>(w.planes.size());
  sp.columns = w.columns();
  sp.chain_rows = cm.planes.empty() ? 0 : cm.rows();
  sp.chain_terms = static_cast<int>(cm.planes.size());
  const std::size_t cols = static_cast<std::size_t>(sp.columns);
  for (const std::vector<float>& p : w.planes)
    if (p.size() != static_cast<std::size_t>(sp.rows) * cols) fail(Exit::internal, "spill: a waterfall plane is not rows x columns");
  for (const std::vector<double>& p : cm.planes)
    if (p.size() != static_cast<std::size_t>(sp.chain_rows) * cols) fail(Exit::internal, "spill: a chain plane is not rows x columns");
  std::vector<float> bytes(sp.bytes() / sizeof(float));
  float* out = bytes.data();
  for (int y = 0; y < sp.rows; ++y, out += w.planes.size() * cols) sp.row_clamps.push_back(clamped_row(w.planes, y, cols, out));
  for (int y = 0; y < sp.chain_rows; ++y, out += cm.planes.size() * cols) sp.chain_clamps += clamped_row(cm.planes, y, cols, out);
  const std::size_t n = bytes.size() * sizeof(float);
  std::uint64_t file_offset = 0;
  bool to_file = true;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    sp.offset = end_;
    end_ += n;
    // Memory until a report does not fit; from then on every report goes to the file.
    if (fd_ < 0 && memory_used_ + n <= memory_bytes_) {
      memory_used_ += n;
      memory_.push_back({sp.offset, std::move(bytes)});
      to_file = false;
    } else {
      if (fd_ < 0) {
        std::string tmpl = (std::filesystem::path(folder_) / ".pinnbake-spill-XXXXXX").string();
        fd_ = ::mkstemp(tmpl.data());
        if (fd_ < 0) fail(Exit::io, folder_ + ": cannot create the diagnostics spill file: " + std::strerror(errno));
        ::unlink(tmpl.c_str());  // the open descriptor keeps it; no name is left to clean up
      }
      file_offset = sp.offset - memory_used_;
    }
  }
  if (to_file && !write_all_at(fd_, reinterpret_cast<const char*>(bytes.data()), n, file_offset))
    fail(Exit::io, folder_ + ": cannot write the diagnostics spill file: " + std::strerror(errno));
  std::vector<std::vector<float>>().swap(w.planes);
  std::vector<std::vector<double>>().swap(cm.planes);
  return sp;
}

void PlaneSpill::read(std::uint64_t offset, char* out, std::size_t n) const {
  // Reads come after the adds (the EXR is written once every fit is done), so nothing here moves.
  if (offset < memory_used_) {
    const auto held = std::upper_bound(memory_.begin(), memory_.end(), offset,
                                       [](std::uint64_t o, const Held& h) { return o < h.offset; }) - 1;
    const std::uint64_t at = offset - held->offset;
    if (at + n > held->floats.size() * sizeof(float)) fail(Exit::internal, "spill: a read past its report's planes");
    std::memcpy(out, reinterpret_cast<const char*>(held->floats.data()) + at, n);
    return;
  }
  if (!read_all_at(fd_, out, n, offset - memory_used_))
    fail(Exit::io, folder_ + ": cannot read the diagnostics spill file: " + (errno ? std::strerror(errno) : "truncated"));
}

std::string sanitize_layer_name(const std::string& name) {
  std::string out;
  for (std::size_t i = 0; i < name.size(); ++i) {
    const unsigned char c = static_cast<unsigned char>(name[i]);
    if (c >= 0x80) {
      // One '_' per UTF-8 code point: skip its continuation bytes.
      while (i + 1 < name.size() && (static_cast<unsigned char>(name[i + 1]) & 0xC0) == 0x80) ++i;
      out += '_';
    } else if ((c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_') {
      out += static_cast<char>(c);
    } else {
      out += '_';
    }
  }
  if (out.empty()) return "node";
  // A leading digit would make the layer look like a number to tools that parse channel names.
  if (out[0] >= '0' && out[0] <= '9') out.insert(out.begin(), '_');
  if (out.size() > kMaxLayerChars) out.resize(kMaxLayerChars);
  return out;
}

std::vector<std::string> layer_names(const std::vector<std::string>& names) {
  std::set<std::string> used;
  std::vector<std::string> out;
  for (const std::string& name : names) {
    const std::string base = sanitize_layer_name(name);
    std::string layer = base;
    for (int k = 2; used.count(layer) || used.count(layer + kHistorySuffix) || used.count(layer + kChainSuffix); ++k)
      layer = base + "_" + std::to_string(k);
    used.insert(layer);
    used.insert(layer + kHistorySuffix);
    used.insert(layer + kChainSuffix);
    out.push_back(layer);
  }
  return out;
}

namespace {
// Indices of `names` in the order EXR stores channels (sorted by name), as the reader finds them.
std::vector<std::size_t> channel_order(const std::vector<std::string>& names) {
  std::vector<std::size_t> order(names.size());
  for (std::size_t t = 0; t < order.size(); ++t) order[t] = t;
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return names[a] < names[b]; });
  return order;
}
}  // namespace

std::vector<std::string> write_loss_exr(const std::string& path, const ExrHeader& header,
                                        const std::vector<NodeDiagnostics>& nodes, std::vector<LayerLosses>* read_back) {
  std::vector<Layer> layers;
  int columns = -1, height = 0;
  for (const NodeDiagnostics& nd : nodes) {
    if (!nd.report) continue;
    const fit::Waterfall& w = nd.report->waterfall;
    if (w.rows() == 0 || w.columns() == 0) continue;
    const std::string who = path + ": node " + std::to_string(nd.node) + " \"" + nd.name + "\": waterfall ";
    const std::size_t n = static_cast<std::size_t>(w.rows()) * static_cast<std::size_t>(w.columns());
    const SpilledPlanes* sp = nd.spilled;
    if (w.terms.empty()) fail(Exit::internal, who + "has no terms");
    if (sp) {
      if (sp->terms != static_cast<int>(w.terms.size()) || sp->rows != w.rows() || sp->columns != w.columns() ||
          sp->row_clamps.size() != static_cast<std::size_t>(w.rows()) || !w.planes.empty())
        fail(Exit::internal, who + "its spilled planes do not match the report's waterfall");
    } else {
      if (w.planes.size() != w.terms.size())
        fail(Exit::internal, who + "has " + std::to_string(w.planes.size()) + " planes for " + std::to_string(w.terms.size()) + " terms");
      for (std::size_t t = 0; t < w.terms.size(); ++t)
        if (w.planes[t].size() != n)
          fail(Exit::internal, who + w.terms[t] + " has " + std::to_string(w.planes[t].size()) +
                                   " values, expected rows x columns = " + std::to_string(n));
    }
    if (w.history.size() != static_cast<std::size_t>(w.rows()))
      fail(Exit::internal, who + "history has " + std::to_string(w.history.size()) + " rows, expected " +
                               std::to_string(w.rows()));
    for (const std::vector<double>& h : w.history)
      if (h.size() != w.terms.size()) fail(Exit::internal, who + "a history row does not have one value per term");
    for (int it : w.iterations)
      if (it < 0 || it > kMaxExactIteration)
        fail(Exit::internal, who + "iteration " + std::to_string(it) + " is not storable exactly as float");
    if (columns >= 0 && w.columns() != columns)
      fail(Exit::internal, who + "has " + std::to_string(w.columns()) + " columns, other nodes " +
                               std::to_string(columns) + ": the diagnostic grid must be shared");
    columns = w.columns();
    height = std::max(height, w.rows());
    const fit::ChainMap& cm = nd.report->chain;
    if (cm.rows() > 0) {
      if (cm.columns() != w.columns() ||
          (sp ? sp->chain_rows != cm.rows() || sp->chain_terms != static_cast<int>(cm.terms.size()) || !cm.planes.empty()
              : cm.planes.size() != cm.terms.size()))
        fail(Exit::internal, who + "its chain map does not match the waterfall's columns");
      for (const std::vector<double>& p : cm.planes)
        if (p.size() != static_cast<std::size_t>(cm.rows()) * static_cast<std::size_t>(cm.columns()))
          fail(Exit::internal, who + "a chain map plane is not rows x columns");
      height = std::max(height, cm.rows());
    }

    layers.push_back({&nd, ""});
  }
  {
    std::vector<std::string> names;
    for (const Layer& l : layers) names.push_back(l.node->name);
    names = layer_names(names);
    for (std::size_t i = 0; i < layers.size(); ++i) layers[i].name = names[i];
  }
  // A bake where every node fell back still gets a file (1x1, an empty node table), so `pinnbake
  // diag` can say so instead of failing on a missing file; EXR needs a channel, hence kEmptyChannel.
  const int width = layers.empty() ? 1 : columns;
  if (layers.empty()) height = 1;

  // The header counts the clamped values before any pixel is written: per layer its chain's, and for
  // every file row the clamps of the waterfall row it repeats (its own or its last) and of that row's history.
  Clamper clamp;
  std::vector<std::vector<int>> row_clamps(layers.size());  // per layer, per own waterfall row
  for (std::size_t li = 0; li < layers.size(); ++li) {
    const NodeDiagnostics& nd = *layers[li].node;
    const fit::Waterfall& w = nd.report->waterfall;
    const fit::ChainMap& cm = nd.report->chain;
    row_clamps[li].assign(static_cast<std::size_t>(w.rows()), 0);
    if (nd.spilled) {
      row_clamps[li] = nd.spilled->row_clamps;
      clamp.count += nd.spilled->chain_clamps;
    } else {
      const std::size_t cols = static_cast<std::size_t>(width);
      std::vector<float> scratch(std::max(w.planes.size(), cm.planes.size()) * cols);
      for (int y = 0; y < w.rows(); ++y) row_clamps[li][static_cast<std::size_t>(y)] = clamped_row(w.planes, y, cols, scratch.data());
      for (int y = 0; y < cm.rows(); ++y) clamp.count += clamped_row(cm.planes, y, cols, scratch.data());
    }
    for (int y = 0; y < w.rows(); ++y) {
      Clamper history;
      for (double v : w.history[static_cast<std::size_t>(y)]) history(v);
      row_clamps[li][static_cast<std::size_t>(y)] += history.count;
    }
    for (int y = 0; y < height; ++y) clamp.count += row_clamps[li][static_cast<std::size_t>(std::min(y, w.rows() - 1))];
  }
  std::vector<std::vector<float>> times(layers.size());  // per layer: its column times as written
  std::vector<std::vector<float>> us(layers.size());     // per layer: u of its chain rows, if any
  for (std::size_t li = 0; li < layers.size(); ++li) {
    for (double t : layers[li].node->report->waterfall.times) times[li].push_back(clamp(t));
    for (double v : layers[li].node->report->chain.u) us[li].push_back(clamp(v));
  }

  // What read_loss_layers finds in the file, filled row by row as the rows are written: each layer's own
  // rows of its planes, its terms in the file's channel order (EXR sorts channel names).
  std::vector<std::vector<std::size_t>> term_at(layers.size()), chain_at(layers.size());  // term -> read_back index
  if (read_back) {
    read_back->clear();
    for (std::size_t li = 0; li < layers.size(); ++li) {
      const Layer& l = layers[li];
      const fit::Waterfall& w = l.node->report->waterfall;
      const fit::ChainMap& cm = l.node->report->chain;
      LayerLosses& out = read_back->emplace_back();
      out.layer = l.name;
      out.name = l.node->name;
      out.node = l.node->node;
      out.rows = w.rows();
      out.columns = width;
      out.iterations = w.iterations;  // checked above: exact as float
      out.times.assign(times[li].begin(), times[li].end());
      term_at[li].resize(w.terms.size());
      for (std::size_t t : channel_order(w.terms)) {
        term_at[li][t] = out.terms.size();
        out.terms.push_back({w.terms[t], {}, {}});
      }
      if (cm.rows() > 0) {
        out.u.assign(us[li].begin(), us[li].end());
        chain_at[li].resize(cm.terms.size());
        for (std::size_t t : channel_order(cm.terms)) {
          chain_at[li][t] = out.chain_terms.size();
          out.chain_terms.push_back({cm.terms[t], {}, {}});
        }
      }
    }
  }

  try {
    // One file row of every channel: per layer its terms' waterfall row, their history values along x,
    // then its chain map's row. Rows are gathered a chunk at a time (16 rows for ZIP, 1 for ZIPS) and
    // each chunk is encoded from there.
    std::vector<std::size_t> first(layers.size());  // per layer: its first channel in a row
    std::size_t channels = 0;
    for (std::size_t li = 0; li < layers.size(); ++li) {
      first[li] = channels;
      channels += 2 * layers[li].node->report->waterfall.terms.size() + layers[li].node->report->chain.terms.size();
    }
    const std::size_t zip_block = 16 * channels * static_cast<std::size_t>(width) * sizeof(float);

    // Every channel's name and its place in a row; the file lists them sorted.
    std::vector<std::pair<std::string, std::size_t>> named;
    for (std::size_t li = 0; li < layers.size(); ++li) {
      const Layer& l = layers[li];
      const std::vector<std::string>& terms = l.node->report->waterfall.terms;
      const fit::ChainMap& cm = l.node->report->chain;
      for (std::size_t t = 0; t < 2 * terms.size() + cm.terms.size(); ++t)
        named.emplace_back(t < 2 * terms.size() ? (t < terms.size() ? l.name : l.name + kHistorySuffix) + "." + terms[t % terms.size()]
                                                : l.name + kChainSuffix + "." + cm.terms[t - 2 * terms.size()],
                           first[li] + t);
    }
    if (layers.empty()) named.emplace_back(kEmptyChannel, 0);
    std::sort(named.begin(), named.end());
    std::vector<std::string> channel_names;
    std::vector<std::size_t> slot_of;  // the file's channel c -> its place in a row
    for (auto& [name, at] : named) {
      channel_names.push_back(std::move(name));
      slot_of.push_back(at);
    }

    // The header, in the order OpenEXRCore wrote it when it wrote these files: its required attributes,
    // pinnbake's, each layer's, the channel list after the first layer's (where the first channel was
    // added), the clamp count.
    const bool zips = zip_block > kMaxZipBlockBytes;
    ExrHeaderWriter h;
    h.string("type", "scanlineimage");
    h.compression(zips ? kExrZips : kExrZip);
    h.box2i("dataWindow", 0, 0, width - 1, height - 1);
    h.box2i("displayWindow", 0, 0, width - 1, height - 1);
    h.increasing_y();
    h.real("pixelAspectRatio", 1.0f);
    h.v2f("screenWindowCenter", 0.0f, 0.0f);
    h.real("screenWindowWidth", 1.0f);
    h.string("pinnbakeVersion", header.version);
    h.string("pinnbakeModel", header.model);
    h.string("pinnbakeMode", header.mode);
    h.string("pinnbakeSeed", std::to_string(header.seed));
    h.string("pinnbakeInput", header.input);
    std::vector<std::string> table;
    for (const Layer& l : layers) table.push_back(l.name + "=" + std::to_string(l.node->node) + ":" + l.node->name);
    h.string_vector(kAttrNodes, table);
    for (std::size_t li = 0; li < layers.size(); ++li) {
      const Layer& l = layers[li];
      const fit::FitReport& r = *l.node->report;
      h.float_vector(attr_name(l.name, "iterations"), std::vector<float>(r.waterfall.iterations.begin(), r.waterfall.iterations.end()));
      h.float_vector(attr_name(l.name, "times"), times[li]);
      h.string(attr_name(l.name, "params"), params_string(r));
      h.string(attr_name(l.name, "counts"), counts_string(r));
      h.string(attr_name(l.name, "model"), l.node->model);
      h.string(attr_name(l.name, "status"), l.node->status);
      if (r.chain.rows() > 0) h.float_vector(attr_name(l.name, "u"), us[li]);
      if (li == 0) h.float_channels(channel_names);
    }
    h.integer("pinnbakeClamped", clamp.count);
    if (layers.empty()) h.float_channels(channel_names);

    // Then the chunks' offsets, written last, and the chunks, each its first y, its size and its bytes,
    // appended through a buffer (a ZIPS chunk is one row).
    AtomicFile out(path);
    const std::string head = h.finish();
    out.write_at(0, head.data(), head.size());
    const int chunk_rows = zips ? 1 : 16;
    const std::size_t chunks = static_cast<std::size_t>((height + chunk_rows - 1) / chunk_rows);
    std::vector<std::uint64_t> offsets;  // of each chunk in the file
    std::uint64_t end = head.size() + sizeof(std::uint64_t) * chunks;
    std::string pending;
    const auto flush = [&] {
      out.write_at(end - pending.size(), pending.data(), pending.size());
      pending.clear();
    };

    const std::size_t row_floats = std::max<std::size_t>(channels, 1) * static_cast<std::size_t>(width);
    std::vector<float> chunk(static_cast<std::size_t>(chunk_rows) * row_floats, 0.0f);
    // The chunk's scanlines as the file stores them: each its channels in the file's order. EXR is
    // little-endian, as the floats are here (the reader copies them back alike).
    static_assert(std::endian::native == std::endian::little, "EXR pixels are little-endian");
    std::vector<float> raw(chunk.size());
    ZipChunkPacker packer(kZipLevel);
    const auto encode = [&](int y0, int lines) {
      float* o = raw.data();
      for (int line = 0; line < lines; ++line)
        for (std::size_t at : slot_of)
          o = std::copy_n(chunk.data() + static_cast<std::size_t>(line) * row_floats + at * static_cast<std::size_t>(width), width, o);
      const std::string_view bytes =
          packer.pack(reinterpret_cast<const std::uint8_t*>(raw.data()), static_cast<std::size_t>(o - raw.data()) * sizeof(float));
      if (bytes.size() > static_cast<std::size_t>(INT32_MAX))  // the format's chunk size is an int32
        throw std::runtime_error("a chunk of " + std::to_string(bytes.size()) + " bytes at y=" + std::to_string(y0));
      offsets.push_back(end);
      const std::int32_t y_size[2] = {y0, static_cast<std::int32_t>(bytes.size())};
      pending.append(reinterpret_cast<const char*>(y_size), sizeof y_size).append(bytes);
      end += sizeof y_size + bytes.size();
      if (pending.size() >= kWriteBuffer) flush();
    };

    Clamper quiet;  // counted above
    for (int y = 0; y < height; ++y) {
      const int y0 = y - y % chunk_rows;
      float* line = chunk.data() + static_cast<std::size_t>(y - y0) * row_floats;
      for (std::size_t li = 0; li < layers.size(); ++li) {
        const NodeDiagnostics& nd = *layers[li].node;
        const fit::Waterfall& w = nd.report->waterfall;
        const fit::ChainMap& cm = nd.report->chain;
        const std::size_t terms = w.terms.size(), cols = static_cast<std::size_t>(width);
        const int src = std::min(y, w.rows() - 1);
        float* dst = line + first[li] * cols;
        if (nd.spilled) nd.spilled->read_row(src, dst);
        else clamped_row(w.planes, src, cols, dst);
        for (std::size_t t = 0; t < terms; ++t)
          std::fill_n(dst + (terms + t) * cols, cols, quiet(w.history[static_cast<std::size_t>(src)][t]));
        float* chain = dst + 2 * terms * cols;
        if (y >= cm.rows()) {
          std::fill_n(chain, cm.terms.size() * cols, 0.0f);
        } else if (nd.spilled) {
          nd.spilled->read_chain_row(y, chain);
        } else {
          clamped_row(cm.planes, y, cols, chain);
        }
        if (!read_back) continue;
        LayerLosses& rb = (*read_back)[li];
        if (y < w.rows())
          for (std::size_t t = 0; t < terms; ++t) {
            LayerLosses::Term& term = rb.terms[term_at[li][t]];
            term.waterfall.insert(term.waterfall.end(), dst + t * cols, dst + (t + 1) * cols);
            term.history.push_back(dst[(terms + t) * cols]);
          }
        if (y < cm.rows())
          for (std::size_t t = 0; t < cm.terms.size(); ++t) {
            LayerLosses::Term& term = rb.chain_terms[chain_at[li][t]];
            term.waterfall.insert(term.waterfall.end(), chain + t * cols, chain + (t + 1) * cols);
          }
      }
      if (y + 1 == height || y + 1 - y0 == chunk_rows) encode(y0, y + 1 - y0);
    }
    flush();
    out.write_at(head.size(), reinterpret_cast<const char*>(offsets.data()), offsets.size() * sizeof(std::uint64_t));
    out.commit();
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    fail(Exit::io, path + ": cannot encode OpenEXR: " + one_line(e.what()));
  }
  std::vector<std::string> names(nodes.size());
  for (const Layer& l : layers) names[static_cast<std::size_t>(l.node - nodes.data())] = l.name;
  return names;
}

namespace {

[[noreturn]] void bad(const std::string& path, const std::string& why) { fail(Exit::bad_input, path + ": " + why); }

// OpenEXRCore's input from the bytes of a file already in memory (read_file: io errors are the file's).
struct MemoryStream : CoreStream {
  const std::string* bytes = nullptr;
  static int64_t read(exr_const_context_t, void* user, void* out, uint64_t n, uint64_t offset, exr_stream_error_func_ptr_t) {
    const std::string& b = *static_cast<MemoryStream*>(user)->bytes;
    if (offset >= b.size()) return 0;
    const std::size_t got = static_cast<std::size_t>(std::min<uint64_t>(n, b.size() - offset));
    std::memcpy(out, b.data() + offset, got);
    return static_cast<int64_t>(got);
  }
  static int64_t size(exr_const_context_t, void* user) {
    return static_cast<int64_t>(static_cast<MemoryStream*>(user)->bytes->size());
  }
};

// A scanline EXR's first part, opened from its bytes: its attributes, its channels, whole channels on
// request. Every failure of the library is a CoreFailure.
class ExrFile {
 public:
  ExrFile(const std::string& path, const std::string& bytes) {
    stream_.bytes = &bytes;
    exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
    init.user_data = &stream_;
    init.read_fn = &MemoryStream::read;
    init.size_fn = &MemoryStream::size;
    init.error_handler_fn = &on_core_error;
    check(stream_, core().exr_start_read(&exr_.ctx, path.c_str(), &init));
    exr_storage_t storage = EXR_STORAGE_LAST_TYPE;
    check(stream_, core().exr_get_storage(exr_.ctx, 0, &storage));
    if (storage != EXR_STORAGE_SCANLINE) throw CoreFailure("not a scanline image");
    check(stream_, core().exr_get_data_window(exr_.ctx, 0, &window_));
    check(stream_, core().exr_get_channels(exr_.ctx, 0, &channels_));
    for (int c = 0; c < channels_->num_channels; ++c)
      names_.emplace_back(channels_->entries[c].name.str, static_cast<std::size_t>(channels_->entries[c].name.length));
    std::sort(names_.begin(), names_.end());  // EXR's order; sorted here too, so that lookups may rely on it
  }
  long long width() const { return static_cast<long long>(window_.max.x) - window_.min.x + 1; }
  long long height() const { return static_cast<long long>(window_.max.y) - window_.min.y + 1; }

  // The attribute, or nullptr when the file has none of that name and type.
  const exr_attribute_t* attribute(const std::string& name, exr_attribute_type_t type) const {
    const exr_attribute_t* a = nullptr;
    if (core().exr_get_attribute_by_name(exr_.ctx, 0, name.c_str(), &a) != EXR_ERR_SUCCESS || !a || a->type != type) return nullptr;
    return a;
  }
  bool has_channel(const std::string& name) const { return std::binary_search(names_.begin(), names_.end(), name); }
  // The channels "<prefix><rest>", as their rests, in the file's (sorted) order. A lookup, not a scan:
  // `diag` asks this per layer, and a 10,000-node file has 80,000 channels.
  std::vector<std::string> channels_after(const std::string& prefix) const {
    std::vector<std::string> rests;
    for (auto it = std::lower_bound(names_.begin(), names_.end(), prefix);
         it != names_.end() && it->compare(0, prefix.size(), prefix) == 0; ++it)
      rests.push_back(it->substr(prefix.size()));
    return rests;
  }

  // Whole channels (every row) as float32; the caller checked that they exist. One pass over the
  // chunks decodes all of them: a ZIP block holds every channel of its rows.
  std::vector<std::vector<float>> read(const std::vector<std::string>& names) {
    const std::size_t w = static_cast<std::size_t>(width()), h = static_cast<std::size_t>(height());
    std::vector<std::vector<float>> out(names.size(), std::vector<float>(w * h));
    std::map<std::string, std::size_t> wanted;
    for (std::size_t i = 0; i < names.size(); ++i) wanted[names[i]] = i;
    int32_t chunk_rows = 1;
    check(stream_, core().exr_get_scanlines_per_chunk(exr_.ctx, 0, &chunk_rows));
    exr_compression_t compression = EXR_COMPRESSION_LAST_TYPE;
    check(stream_, core().exr_get_compression(exr_.ctx, 0, &compression));
    bool plain = compression == EXR_COMPRESSION_NONE || compression == EXR_COMPRESSION_ZIP || compression == EXR_COMPRESSION_ZIPS;
    for (int c = 0; c < channels_->num_channels; ++c) {
      const exr_attr_chlist_entry_t& e = channels_->entries[c];
      const bool subsampled = e.x_sampling != 1 || e.y_sampling != 1, asked = wanted.count(e.name.str) > 0;
      if (asked && subsampled) throw CoreFailure(std::string("channel ") + e.name.str + " is subsampled");
      plain = plain && !subsampled && (e.pixel_type == EXR_PIXEL_FLOAT || !asked);
    }
    if (plain) {
      read_zip_chunks(chunk_rows, wanted, out);
      return out;
    }
    // Any other compression (a file re-saved by another tool) through OpenEXRCore's decoder, which counts
    // the channels in an int16_t.
    if (channels_->num_channels > INT16_MAX)
      throw CoreFailure(std::to_string(channels_->num_channels) + " channels in a file not compressed with ZIP, ZIPS or none: " +
                        "more than OpenEXRCore's decoder takes");
    Decoder decoder(exr_decode_pipeline_t{});  // all zero, as EXR_DECODE_PIPELINE_INITIALIZER
    constexpr std::size_t kSkip = static_cast<std::size_t>(-1);
    std::vector<std::size_t> out_of;  // the decoder's channel c -> its index in names, or kSkip
    for (long long y = window_.min.y; y <= window_.max.y; y += chunk_rows) {
      exr_chunk_info_t info;
      check(stream_, core().exr_read_scanline_chunk_info(exr_.ctx, 0, static_cast<int>(y), &info));
      const bool first_chunk = !decoder.ctx;
      check(stream_, first_chunk ? core().exr_decoding_initialize(exr_.ctx, 0, &info, &decoder.p)
                                 : core().exr_decoding_update(exr_.ctx, 0, &info, &decoder.p));
      decoder.ctx = exr_.ctx;
      if (first_chunk)
        for (int16_t c = 0; c < decoder.p.channel_count; ++c) {
          const auto it = wanted.find(decoder.p.channels[c].channel_name);
          out_of.push_back(it == wanted.end() ? kSkip : it->second);
        }
      const long long row = static_cast<long long>(info.start_y) - window_.min.y;
      for (int16_t c = 0; c < decoder.p.channel_count; ++c) {
        exr_coding_channel_info_t& ch = decoder.p.channels[c];
        const std::size_t i = out_of[static_cast<std::size_t>(c)];
        if (i == kSkip || row < 0 || row + info.height > static_cast<long long>(h)) {
          ch.decode_to_ptr = nullptr;  // not asked for: skipped
          continue;
        }
        ch.decode_to_ptr = reinterpret_cast<uint8_t*>(out[i].data() + static_cast<std::size_t>(row) * w);
        float_strides(ch, w);
      }
      // The routines depend on which channels are read and how: chosen again for every chunk.
      check(stream_, core().exr_decoding_choose_default_routines(exr_.ctx, 0, &decoder.p));
      check(stream_, core().exr_decoding_run(exr_.ctx, 0, &decoder.p));
    }
    check(stream_, decoder.end());
    return out;
  }

 private:
  // What pinnbake writes (ZIP, ZIPS, or none; no subsampling; the wanted channels FLOAT): each chunk's
  // stored bytes through zip_unpack, then the wanted channels' lines copied out. A line holds every
  // channel's pixels, channel after channel in the file's order.
  void read_zip_chunks(int chunk_rows, const std::map<std::string, std::size_t>& wanted, std::vector<std::vector<float>>& out) {
    const std::size_t w = static_cast<std::size_t>(width()), h = static_cast<std::size_t>(height());
    std::vector<std::size_t> at, index;  // per wanted channel: its bytes' start in a line, its index in out
    std::size_t line = 0;
    for (int c = 0; c < channels_->num_channels; ++c) {
      const exr_attr_chlist_entry_t& e = channels_->entries[c];
      const auto it = wanted.find(e.name.str);
      if (it != wanted.end()) {
        at.push_back(line);
        index.push_back(it->second);
      }
      line += w * (e.pixel_type == EXR_PIXEL_HALF ? 2 : 4);
    }
    std::vector<std::uint8_t> raw, scratch;
    for (long long y = window_.min.y; y <= window_.max.y; y += chunk_rows) {
      exr_chunk_info_t info;
      check(stream_, core().exr_read_scanline_chunk_info(exr_.ctx, 0, static_cast<int>(y), &info));
      const long long row = static_cast<long long>(info.start_y) - window_.min.y;
      const std::string where = "chunk at y=" + std::to_string(info.start_y);
      if (info.height <= 0 || row < 0 || row + info.height > static_cast<long long>(h) ||
          info.unpacked_size != static_cast<std::uint64_t>(info.height) * line)
        throw CoreFailure(where + ": not the data window's rows");
      // A chunk lies inside the file, and deflate shrinks at most ~1032:1: anything else is corrupt,
      // before it costs an allocation. The file's bytes are in memory: the chunk is read in place.
      const std::string& file = *stream_.bytes;
      if (info.data_offset > file.size() || info.packed_size > file.size() - info.data_offset ||
          info.unpacked_size > 1032 * info.packed_size + 1024)
        throw CoreFailure(where + ": implausible sizes");
      raw.resize(static_cast<std::size_t>(info.unpacked_size));
      const std::string_view packed(file.data() + info.data_offset, static_cast<std::size_t>(info.packed_size));
      if (!zip_unpack(packed, raw.size(), scratch, raw.data())) throw CoreFailure(where + ": corrupt ZIP data");
      for (int l = 0; l < info.height; ++l)
        for (std::size_t k = 0; k < at.size(); ++k)
          std::memcpy(out[index[k]].data() + (static_cast<std::size_t>(row) + static_cast<std::size_t>(l)) * w,
                      raw.data() + static_cast<std::size_t>(l) * line + at[k], w * sizeof(float));
    }
  }

  MemoryStream stream_;
  CoreContext exr_;
  exr_attr_box2i_t window_{};
  const exr_attr_chlist_t* channels_ = nullptr;
  std::vector<std::string> names_;  // the channels' names, sorted
};

std::vector<float> float_vector(const ExrFile& f, const std::string& path, const std::string& name) {
  const exr_attribute_t* a = f.attribute(name, EXR_ATTR_FLOAT_VECTOR);
  if (!a) bad(path, "missing float vector attribute " + name);
  return std::vector<float>(a->floatvector->arr, a->floatvector->arr + a->floatvector->length);
}

std::string string_attr(const ExrFile& f, const std::string& name) {
  const exr_attribute_t* a = f.attribute(name, EXR_ATTR_STRING);
  return a && a->string->str ? std::string(a->string->str, static_cast<std::size_t>(a->string->length)) : std::string();
}

// What `diag` reads of a layer: its waterfall total, then its history terms, then its chain terms.
std::vector<std::string> summary_channels(const NodeSummary& n) {
  std::vector<std::string> names{n.layer + ".total"};
  for (const std::string& t : n.final_loss.names) names.push_back(n.layer + kHistorySuffix + "." + t);
  for (const NodeSummary::ChainWorst& c : n.chain) names.push_back(n.layer + kChainSuffix + "." + c.term);
  return names;
}

// A layer's term names, in the EXR's (sorted) channel order: the channels "<layer><suffix>.<term>".
std::vector<std::string> layer_terms(const ExrFile& f, const std::string& layer, const std::string& suffix = kHistorySuffix) {
  return f.channels_after(layer + suffix + ".");
}

// Opens the bytes of path and runs f(ExrFile&, width, height), mapping every OpenEXR failure to bad_input.
template <class F>
auto with_exr(const std::string& path, F f) {
  const std::string bytes = read_file(path);
  static constexpr char kMagic[] = {0x76, 0x2f, 0x31, 0x01};  // every OpenEXR file starts with it
  if (bytes.size() < sizeof kMagic || bytes.compare(0, sizeof kMagic, kMagic, sizeof kMagic) != 0)
    bad(path, "not an OpenEXR file (no EXR magic number)");
  try {
    ExrFile file(path, bytes);
    const long long w = file.width(), h = file.height();
    if (w <= 0 || h <= 0 || w * h > kMaxPixels)
      bad(path, "implausible data window " + std::to_string(w) + "x" + std::to_string(h));
    return f(file, static_cast<int>(w), static_cast<int>(h));
  } catch (const CoreFailure& e) {
    bad(path, std::string("truncated or corrupt OpenEXR file: ") + (*e.what() ? e.what() : "unreadable"));
  }
}

}  // namespace

ExrSummary read_loss_exr(const std::string& path) {
  return with_exr(path, [&](ExrFile& h, int width, int height) {
    const exr_attribute_t* table = h.attribute(kAttrNodes, EXR_ATTR_STRING_VECTOR);
    if (!table) bad(path, "not a pinnbake loss diagnostics file");
    ExrSummary s;
    s.width = width;
    s.height = height;
    s.header.version = string_attr(h, "pinnbakeVersion");
    s.header.model = string_attr(h, "pinnbakeModel");
    s.header.mode = string_attr(h, "pinnbakeMode");
    s.header.input = string_attr(h, "pinnbakeInput");
    const std::string seed = string_attr(h, "pinnbakeSeed");
    if (!seed.empty()) {
      std::size_t used = 0;
      try {
        s.header.seed = std::stoull(seed, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used != seed.size() || seed[0] == '-') bad(path, "pinnbakeSeed \"" + seed + "\" is not a 64-bit number");
    }
    if (const exr_attribute_t* c = h.attribute("pinnbakeClamped", EXR_ATTR_INT)) s.clamped = c->i;

    for (int32_t e = 0; e < table->stringvector->n_strings; ++e) {
      const exr_attr_string_t& cell = table->stringvector->strings[e];
      const std::string entry = cell.str ? std::string(cell.str, static_cast<std::size_t>(cell.length)) : std::string();
      const std::size_t eq = entry.find('=');
      const std::size_t colon = eq == std::string::npos ? eq : entry.find(':', eq);
      if (colon == std::string::npos || eq == 0) bad(path, "pinnbakeNodes entry \"" + entry + "\" is not layer=index:name");
      NodeSummary n;
      n.layer = entry.substr(0, eq);
      n.name = entry.substr(colon + 1);
      const std::string index = entry.substr(eq + 1, colon - eq - 1);
      try {
        std::size_t used = 0;
        n.node = std::stoi(index, &used);
        if (used != index.size()) throw std::invalid_argument(index);
      } catch (const std::exception&) {
        bad(path, "pinnbakeNodes entry \"" + entry + "\" has no node index");
      }

      for (float it : float_vector(h, path, attr_name(n.layer, "iterations"))) n.iterations.push_back(static_cast<int>(it));
      for (float t : float_vector(h, path, attr_name(n.layer, "times"))) n.times.push_back(t);
      n.params = string_attr(h, attr_name(n.layer, "params"));
      n.counts = string_attr(h, attr_name(n.layer, "counts"));
      n.model = string_attr(h, attr_name(n.layer, "model"));
      n.status = string_attr(h, attr_name(n.layer, "status"));
      n.rows = static_cast<int>(n.iterations.size());
      n.columns = width;
      if (n.rows < 1 || n.rows > height)
        bad(path, "layer " + n.layer + ": " + std::to_string(n.rows) + " iterations for " + std::to_string(height) + " rows");
      if (static_cast<int>(n.times.size()) != width)
        bad(path, "layer " + n.layer + ": " + std::to_string(n.times.size()) + " times for " + std::to_string(width) + " columns");

      n.final_loss.names = layer_terms(h, n.layer);
      if (h.attribute(attr_name(n.layer, "u"), EXR_ATTR_FLOAT_VECTOR)) {
        for (float u : float_vector(h, path, attr_name(n.layer, "u"))) n.u.push_back(u);
        if (n.u.empty() || static_cast<int>(n.u.size()) > height)
          bad(path, "layer " + n.layer + ": " + std::to_string(n.u.size()) + " chain rows for " + std::to_string(height) + " rows");
        for (const std::string& t : layer_terms(h, n.layer, kChainSuffix)) n.chain.push_back({t, 0, 0, 0});
      }
      for (const std::string& c : summary_channels(n))
        if (!h.has_channel(c)) bad(path, "layer " + n.layer + ": missing channel " + c);
      s.nodes.push_back(std::move(n));
    }

    // One read of every layer's channels: a ZIP block decodes all its channels at once, so a read per
    // layer would decompress the whole file once per layer (measured: 41 s for 256 nodes).
    if (s.nodes.empty()) return s;  // OpenEXR refuses a read into an empty frame buffer
    std::vector<std::string> names;
    std::vector<std::size_t> first;  // per node, its first channel in names
    for (const NodeSummary& n : s.nodes) {
      first.push_back(names.size());
      for (const std::string& c : summary_channels(n)) names.push_back(c);
    }
    const auto data = h.read(names);
    for (std::size_t i = 0; i < s.nodes.size(); ++i) {
      NodeSummary& n = s.nodes[i];
      const std::vector<float>& total = data[first[i]];
      const std::size_t last = static_cast<std::size_t>(n.rows - 1) * static_cast<std::size_t>(width);
      for (std::size_t t = 0; t < n.final_loss.names.size(); ++t) n.final_loss.values.push_back(data[first[i] + 1 + t][last]);
      int worst = 0;
      for (int x = 1; x < width; ++x)
        if (total[last + x] > total[last + worst]) worst = x;
      n.worst_time = n.times[static_cast<std::size_t>(worst)];
      n.worst_total = total[last + worst];
      for (std::size_t c = 0; c < n.chain.size(); ++c) {
        const std::vector<float>& plane = data[first[i] + 1 + n.final_loss.names.size() + c];
        std::size_t at = 0;
        for (std::size_t k = 0; k < n.u.size() * static_cast<std::size_t>(width); ++k)
          if (plane[k] > plane[at]) at = k;
        n.chain[c].value = plane[at];
        n.chain[c].time = n.times[at % static_cast<std::size_t>(width)];
        n.chain[c].u = n.u[at / static_cast<std::size_t>(width)];
      }
    }
    return s;
  });
}

std::vector<LayerLosses> read_loss_layers(const std::string& path) {
  const ExrSummary summary = read_loss_exr(path);
  return with_exr(path, [&](ExrFile& file, int width, int) {
    std::vector<LayerLosses> out;
    out.reserve(summary.nodes.size());  // targets point into it
    std::vector<std::string> names;
    std::vector<std::vector<float>*> targets;
    for (const NodeSummary& n : summary.nodes) {
      LayerLosses& l = out.emplace_back();
      l.layer = n.layer;
      l.name = n.name;
      l.node = n.node;
      l.rows = n.rows;
      l.columns = n.columns;
      l.iterations = n.iterations;
      l.times.assign(n.times.begin(), n.times.end());
      const std::string plane_prefix = n.layer + ".", history_prefix = n.layer + kHistorySuffix + ".";
      for (const std::string& term : layer_terms(file, n.layer, "")) l.terms.push_back({term, {}, {}});
      l.u = n.u;
      for (const NodeSummary::ChainWorst& c : n.chain) l.chain_terms.push_back({c.term, {}, {}});
      for (LayerLosses::Term& t : l.chain_terms) {
        names.push_back(n.layer + kChainSuffix + "." + t.name);
        targets.push_back(&t.waterfall);
      }
      for (LayerLosses::Term& t : l.terms) {
        names.push_back(plane_prefix + t.name);
        targets.push_back(&t.waterfall);
        if (file.has_channel(history_prefix + t.name)) {
          names.push_back(history_prefix + t.name);
          targets.push_back(&t.history);
        }
      }
    }
    if (names.empty()) return out;
    std::vector<std::vector<float>> data = file.read(names);
    for (std::size_t i = 0; i < names.size(); ++i) *targets[i] = std::move(data[i]);
    for (LayerLosses& l : out) {
      for (LayerLosses::Term& t : l.chain_terms) t.waterfall.resize(l.u.size() * static_cast<std::size_t>(width));
      for (LayerLosses::Term& t : l.terms) {
        t.waterfall.resize(static_cast<std::size_t>(l.rows) * static_cast<std::size_t>(width));
        if (t.history.empty()) continue;
        std::vector<float> rows(static_cast<std::size_t>(l.rows));
        for (int r = 0; r < l.rows; ++r) rows[static_cast<std::size_t>(r)] = t.history[static_cast<std::size_t>(r) * width];
        t.history = std::move(rows);
      }
    }
    return out;
  });
}

std::vector<float> read_exr_channel(const std::string& path, const std::string& channel, int* width, int* height) {
  return with_exr(path, [&](ExrFile& file, int w, int h) {
    if (!file.has_channel(channel)) bad(path, "no channel " + channel);
    if (width) *width = w;
    if (height) *height = h;
    return std::move(file.read({channel})[0]);
  });
}

}  // namespace pinnbake::diag
