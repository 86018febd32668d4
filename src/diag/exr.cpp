// OpenEXR loss diagnostics, written and read through OpenEXRCore (OpenEXR's C library). File layout (the
// reference is docs/exr.md): a multi-part scanline file, one part per fit unit, ZIP, FLOAT channels.
//
//   part name     L = sanitize_layer_name(unit label), made unique with _2, _3, ...; the report's "layer"
//   data window   (0,0)-(columns-1, rows-1): columns = the shared waterfall time grid, rows = the larger
//                 of the unit's waterfall rows and chain rows; below its own rows the waterfall repeats its
//                 last row, a chain map is 0.
//   channels      <term>            waterfall pixels (spring: energy keys momentum total)
//                 history.<term>    row r = history[r], along x
//                 tu.<term>         chains: time x u (rope: constitutive keys momentum)
//   attributes    pinnbakeNode         int          glTF node index
//   (every part)  pinnbakeNodeName     string       glTF node name
//                 pinnbakeModel        string       the unit's model as the report names it ("spring", ...)
//                 pinnbakeStatus       string       the unit's status as the report names it ("ok", ...)
//                 pinnbakeSolver       string       how the curve was made: "closed-form", "trained", "interpolant"
//                 pinnbakeCounts       string       "adam=.. lbfgs=.. evals=.." (no wall time: bytes reproducible)
//                 pinnbakeOptimizer    string       the optimiser that trained, as the report names it; "" untrained
//                 pinnbakeStop         string       why training ended, as the report's "stop"; "" untrained
//                 pinnbakeDeviation    string       the written curve against the original: "0.116 deg (0.0643 %
//                                                   of the extent)"; "" where not measured
//                 pinnbakeParams       string       "omega=.. k=.. m=.. c=.. anchor=x,y,z L0=.."
//                 pinnbakeIterations   floatvector  the waterfall rows' iterations (exact: checked <= 2^24)
//                 pinnbakeTimes        floatvector  column times, seconds
//                 pinnbakeU            floatvector  chains only: u of each tu row
//                 pinnbakeClamped      int          the part's values clamped to +-FLT_MAX (non-finite)
//   (first part)  pinnbakeVersion      string       pinnbake version that wrote the file
//                 pinnbakeModels       string       the units' models, comma-separated
//                 pinnbakeMode         string       "exact" | "soft"
//                 pinnbakeSeed         string       decimal uint64 (no 64-bit integer attribute in EXR)
//                 pinnbakeInput        string       input file name
//                 pinnbakeUnits        int          the number of unit parts: the marker of this layout
//   A bake without any waterfall gets one 1x1 part "empty" with the one channel "empty" and 0 units.
//
// Why parts: one part of every unit's channels (the layout before, still read: read_old_layout below)
// reached 80,000 channels for 10,000 nodes, past OpenEXRCore's int16_t channel count, and its attribute
// and channel lists are linear scans. A part per unit keeps every list a few entries long.
//
// OpenEXRCore, not the C++ classes (Imf): loading libOpenEXR with Iex, IlmThread and Imath is a large part
// of every pinnbake start (bench/peer.sh measures the start, bench/README.md); the tests read the files back with
// the C++ library and exrheader, independently.
//
// The file is streamed a chunk at a time into an AtomicFile (core/fs.h), so the temporary-then-rename and
// the cleanup of the temporary on failure are the same code every other writer uses, and a 10,000-node
// file is never whole in memory (bake spills the waterfalls: PlaneSpill, exr.h). Reading separates
// "cannot read the bytes" (io) from "the bytes are not a pinnbake diagnostics EXR" (bad_input).
#include "diag/exr.h"

#include <openexr.h>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cfloat>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <exception>
#include <filesystem>
#include <map>
#include <set>
#include <stdexcept>

#include "core/error.h"
#include "core/fs.h"

namespace pinnbake::diag {

namespace {

// Long enough for any sensible node name, far inside EXR's 255 characters per name.
constexpr std::size_t kMaxLayerChars = 48;
// Floats represent every integer up to 2^24 exactly; iteration counts are stored as floats.
constexpr int kMaxExactIteration = 1 << 24;
// ZIP at zlib's fastest level: the default level costs a sizeable part of a small bake for a file only a
// little smaller.
constexpr int kZipLevel = 1;
// Bytes gathered before each write of the file: OpenEXRCore writes a header attribute by attribute.
constexpr std::size_t kWriteBuffer = std::size_t{1} << 20;
// Reader guard against corrupt headers announcing absurd data windows (pixels per channel).
constexpr long long kMaxPixels = 1LL << 26;
// A ZIP chunk's rows, as OpenEXRCore sets them.
constexpr int kZipRows = 16;

constexpr const char* kEmpty = "empty";  // the one part and channel of a file without units
const std::string kHistory = "history.", kChain = "tu.";
// The layout before parts (read only).
constexpr const char* kOldNodes = "pinnbakeNodes";
const std::string kOldHistorySuffix = "_history", kOldChainSuffix = "_tu";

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
         (r.lm_iterations > 0 || r.trained_by(fit::Optimizer::lm) ? " lm=" + std::to_string(r.lm_iterations) : std::string()) +
         (r.varpro_iterations > 0 || r.trained_by(fit::Optimizer::varpro) ? " varpro=" + std::to_string(r.varpro_iterations) : std::string()) + " evals=" + std::to_string(r.evaluations);  // no seconds: the file must be byte-identical between runs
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

// What OpenEXRCore's callbacks share with the code that called into the library: the library's last
// error message, and an exception of pinnbake's own file (an Error(io) of the AtomicFile) that a callback
// cannot throw through C. While it lives, it is this thread's stream: the error callback cannot ask the
// context for its user data, whose lock the library holds while it reports (exr_get_user_data deadlocks).
struct CoreStream {
  CoreStream() : outer_(current) { current = this; }
  CoreStream(const CoreStream&) = delete;
  CoreStream& operator=(const CoreStream&) = delete;
  ~CoreStream() { current = outer_; }
  std::string message;
  std::exception_ptr io;  // rethrown in place of the library's failure
  static thread_local CoreStream* current;

 private:
  CoreStream* outer_;
};
thread_local CoreStream* CoreStream::current = nullptr;

void on_core_error(exr_const_context_t, exr_result_t code, const char* msg) {
  if (CoreStream::current) CoreStream::current->message = msg ? msg : exr_get_error_code_as_string(code);
}

// A failed OpenEXRCore call: the reader reports it as bad_input, the writer as an io error.
struct CoreFailure : std::runtime_error {
  using std::runtime_error::runtime_error;
};

void check(const CoreStream& stream, exr_result_t rv) {
  if (rv == EXR_ERR_SUCCESS) return;
  if (stream.io) std::rethrow_exception(stream.io);
  throw CoreFailure(one_line(stream.message.empty() ? exr_get_error_code_as_string(rv) : stream.message));
}

// An OpenEXRCore context, finished on every path (a write finished early is the library's failed write;
// the AtomicFile drops its temporary).
struct CoreContext {
  CoreContext() = default;
  CoreContext(const CoreContext&) = delete;
  CoreContext& operator=(const CoreContext&) = delete;
  ~CoreContext() {
    if (ctx) exr_finish(&ctx);
  }
  exr_context_t ctx = nullptr;
};

exr_context_initializer_t initializer(CoreStream& stream) {
  exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
  init.user_data = &stream;
  init.error_handler_fn = &on_core_error;
  return init;
}

// The caller's side of one channel of an OpenEXRCore codec: float32 pixels, rows `line` floats apart.
void float_strides(exr_coding_channel_info_t& c, std::size_t line) {
  c.user_pixel_stride = sizeof(float);
  c.user_line_stride = static_cast<int32_t>(line * sizeof(float));
  c.user_data_type = EXR_PIXEL_FLOAT;
  c.user_bytes_per_element = sizeof(float);
}

// OpenEXRCore's output: the AtomicFile, through a buffer of contiguous bytes (the library writes a header
// a field at a time, and each part's chunk table back at its place when the part is done).
struct WriteStream : CoreStream {
  AtomicFile* file = nullptr;
  std::string pending;
  std::uint64_t pending_at = 0;
  void flush() {
    if (!pending.empty()) file->write_at(pending_at, pending.data(), pending.size());
    pending_at += pending.size();
    pending.clear();
  }
  static int64_t write(exr_const_context_t, void* user, const void* data, uint64_t n, uint64_t offset,
                       exr_stream_error_func_ptr_t) {
    WriteStream& s = *static_cast<WriteStream*>(user);
    try {
      if (offset != s.pending_at + s.pending.size()) {
        s.flush();
        s.pending_at = offset;
      }
      s.pending.append(static_cast<const char*>(data), static_cast<std::size_t>(n));
      if (s.pending.size() >= kWriteBuffer) s.flush();
      return static_cast<int64_t>(n);
    } catch (...) {
      s.io = std::current_exception();
      return -1;
    }
  }
};

// OpenEXRCore's input: the file, read where the library asks (pread). A failed read is the file's io
// error, not a corrupt file.
struct ReadStream : CoreStream {
  ReadStream() = default;
  ReadStream(const ReadStream&) = delete;
  ReadStream& operator=(const ReadStream&) = delete;
  ~ReadStream() {
    if (fd >= 0) ::close(fd);
  }
  int fd = -1;
  std::string path;
  static int64_t read(exr_const_context_t, void* user, void* out, uint64_t n, uint64_t offset, exr_stream_error_func_ptr_t) {
    ReadStream& s = *static_cast<ReadStream*>(user);
    uint64_t got = 0;
    while (got < n) {
      const ssize_t r = ::pread(s.fd, static_cast<char*>(out) + got, static_cast<std::size_t>(n - got), static_cast<off_t>(offset + got));
      if (r == 0) break;
      if (r < 0) {
        if (errno == EINTR) continue;
        if (!s.io) s.io = std::make_exception_ptr(Error(Exit::io, s.path + ": cannot read: " + std::strerror(errno)));
        return -1;
      }
      got += static_cast<uint64_t>(r);
    }
    return static_cast<int64_t>(got);
  }
  static int64_t size(exr_const_context_t, void* user) {
    struct stat st {};
    return ::fstat(static_cast<ReadStream*>(user)->fd, &st) == 0 ? static_cast<int64_t>(st.st_size) : -1;
  }
};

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
    for (int k = 2; used.count(layer); ++k) layer = base + "_" + std::to_string(k);
    used.insert(layer);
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

// Checks that the node's report is what the writer takes; false for a node without a waterfall.
bool check_unit(const std::string& path, const NodeDiagnostics& nd, int* columns) {
  if (!nd.report) return false;
  const fit::Waterfall& w = nd.report->waterfall;
  if (w.rows() == 0 || w.columns() == 0) return false;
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
  for (const std::string& t : w.terms)
    if (t.empty() || t.find('.') != std::string::npos) fail(Exit::internal, who + "term \"" + t + "\" is not a channel name");
  if (w.history.size() != static_cast<std::size_t>(w.rows()))
    fail(Exit::internal, who + "history has " + std::to_string(w.history.size()) + " rows, expected " +
                             std::to_string(w.rows()));
  for (const std::vector<double>& h : w.history)
    if (h.size() != w.terms.size()) fail(Exit::internal, who + "a history row does not have one value per term");
  for (int it : w.iterations)
    if (it < 0 || it > kMaxExactIteration)
      fail(Exit::internal, who + "iteration " + std::to_string(it) + " is not storable exactly as float");
  if (*columns >= 0 && w.columns() != *columns)
    fail(Exit::internal, who + "has " + std::to_string(w.columns()) + " columns, other nodes " +
                             std::to_string(*columns) + ": the diagnostic grid must be shared");
  *columns = w.columns();
  const fit::ChainMap& cm = nd.report->chain;
  if (cm.rows() > 0) {
    if (cm.columns() != w.columns() ||
        (sp ? sp->chain_rows != cm.rows() || sp->chain_terms != static_cast<int>(cm.terms.size()) || !cm.planes.empty()
            : cm.planes.size() != cm.terms.size()))
      fail(Exit::internal, who + "its chain map does not match the waterfall's columns");
    for (const std::vector<double>& p : cm.planes)
      if (p.size() != static_cast<std::size_t>(cm.rows()) * static_cast<std::size_t>(cm.columns()))
        fail(Exit::internal, who + "a chain map plane is not rows x columns");
  }
  return true;
}

// One unit's part: its name, rows, what it stores as written (times, u: float32 clamped) and how many of
// its values are clamped, known before its header is written.
struct Unit {
  const NodeDiagnostics* node = nullptr;
  std::string name;
  int rows = 0;  // the part's: max(waterfall rows, chain rows)
  std::vector<float> times, u;
  int clamped = 0;
};

Unit make_unit(const NodeDiagnostics& nd, std::string name) {
  const fit::Waterfall& w = nd.report->waterfall;
  const fit::ChainMap& cm = nd.report->chain;
  Unit u;
  u.node = &nd;
  u.name = std::move(name);
  u.rows = std::max(w.rows(), cm.rows());
  Clamper clamp;
  for (double t : w.times) u.times.push_back(clamp(t));
  for (double v : cm.u) u.u.push_back(clamp(v));
  // Per own waterfall row its clamps (planes and history); the part repeats the last row below them.
  std::vector<int> row_clamps(static_cast<std::size_t>(w.rows()), 0);
  if (nd.spilled) {
    row_clamps = nd.spilled->row_clamps;
    clamp.count += nd.spilled->chain_clamps;
  } else {
    const std::size_t cols = static_cast<std::size_t>(w.columns());
    std::vector<float> scratch(std::max(w.planes.size(), cm.planes.size()) * cols);
    for (int y = 0; y < w.rows(); ++y) row_clamps[static_cast<std::size_t>(y)] = clamped_row(w.planes, y, cols, scratch.data());
    for (int y = 0; y < cm.rows(); ++y) clamp.count += clamped_row(cm.planes, y, cols, scratch.data());
  }
  for (int y = 0; y < w.rows(); ++y) {
    Clamper history;
    for (double v : w.history[static_cast<std::size_t>(y)]) history(v);
    row_clamps[static_cast<std::size_t>(y)] += history.count;
  }
  for (int y = 0; y < u.rows; ++y) clamp.count += row_clamps[static_cast<std::size_t>(std::min(y, w.rows() - 1))];
  u.clamped = clamp.count;
  return u;
}

// A unit's channels in the order write_part fills a row: its waterfall terms, their history, its chain terms.
std::vector<std::string> unit_channels(const fit::FitReport& r) {
  std::vector<std::string> names = r.waterfall.terms;
  for (const std::string& t : r.waterfall.terms) names.push_back(kHistory + t);
  for (const std::string& t : r.chain.terms) names.push_back(kChain + t);
  return names;
}

void set_string(const CoreStream& s, exr_context_t ctx, int part, const char* name, const std::string& value) {
  check(s, exr_attr_set_string(ctx, part, name, value.c_str()));
}
void set_floats(const CoreStream& s, exr_context_t ctx, int part, const char* name, const std::vector<float>& v) {
  check(s, exr_attr_set_float_vector(ctx, part, name, static_cast<int32_t>(v.size()), v.data()));
}

// Declares the unit's part: its windows, compression, channels and attributes. OpenEXR requires every
// part of a file to share its display window: all have the file's, columns x the tallest part's rows.
void add_part(const WriteStream& s, exr_context_t ctx, const Unit& u, int columns, int height) {
  const fit::FitReport& r = *u.node->report;
  int part = -1;
  check(s, exr_add_part(ctx, u.name.c_str(), EXR_STORAGE_SCANLINE, &part));
  check(s, exr_initialize_required_attr_simple(ctx, part, columns, u.rows, EXR_COMPRESSION_ZIP));
  const exr_attr_box2i_t display{{0, 0}, {columns - 1, height - 1}};
  check(s, exr_set_display_window(ctx, part, &display));
  check(s, exr_set_zip_compression_level(ctx, part, kZipLevel));
  for (const std::string& c : unit_channels(r))
    check(s, exr_add_channel(ctx, part, c.c_str(), EXR_PIXEL_FLOAT, EXR_PERCEPTUALLY_LOGARITHMIC, 1, 1));
  check(s, exr_attr_set_int(ctx, part, "pinnbakeNode", u.node->node));
  set_string(s, ctx, part, "pinnbakeNodeName", u.node->name);
  set_string(s, ctx, part, "pinnbakeModel", u.node->model);
  set_string(s, ctx, part, "pinnbakeStatus", u.node->status);
  set_string(s, ctx, part, "pinnbakeSolver", r.solver);
  set_string(s, ctx, part, "pinnbakeCounts", counts_string(r));
  set_string(s, ctx, part, "pinnbakeOptimizer", r.optimizer);
  set_string(s, ctx, part, "pinnbakeStop", r.stop);
  set_string(s, ctx, part, "pinnbakeDeviation", u.node->deviation);
  set_string(s, ctx, part, "pinnbakeParams", params_string(r));
  set_floats(s, ctx, part, "pinnbakeIterations", std::vector<float>(r.waterfall.iterations.begin(), r.waterfall.iterations.end()));
  set_floats(s, ctx, part, "pinnbakeTimes", u.times);
  if (r.chain.rows() > 0) set_floats(s, ctx, part, "pinnbakeU", u.u);
  check(s, exr_attr_set_int(ctx, part, "pinnbakeClamped", u.clamped));
}

// An OpenEXRCore encode pipeline for one part, destroyed on every path.
class Encoder {
 public:
  Encoder(const CoreStream& s, exr_context_t ctx, int part) : s_(s), ctx_(ctx), part_(part) {}
  Encoder(const Encoder&) = delete;
  Encoder& operator=(const Encoder&) = delete;
  ~Encoder() {
    if (started_) exr_encoding_destroy(ctx_, &p_);
  }
  // Encodes and writes the chunk starting at row y0: each channel's float32 pixels from from(name), rows
  // `line` floats apart.
  template <class F>
  void run(int y0, std::size_t line, F from) {
    exr_chunk_info_t info{};
    check(s_, exr_write_scanline_chunk_info(ctx_, part_, y0, &info));
    check(s_, started_ ? exr_encoding_update(ctx_, part_, &info, &p_) : exr_encoding_initialize(ctx_, part_, &info, &p_));
    started_ = true;
    for (int16_t c = 0; c < p_.channel_count; ++c) {
      p_.channels[c].encode_from_ptr = reinterpret_cast<const uint8_t*>(from(p_.channels[c].channel_name));
      float_strides(p_.channels[c], line);
    }
    // The routines depend on the channels' layout: chosen again for every chunk.
    check(s_, exr_encoding_choose_default_routines(ctx_, part_, &p_));
    check(s_, exr_encoding_run(ctx_, part_, &p_));
  }
  void end() {
    started_ = false;
    check(s_, exr_encoding_destroy(ctx_, &p_));
  }

 private:
  const CoreStream& s_;
  exr_context_t ctx_;
  int part_;
  exr_encode_pipeline_t p_{};  // all zero, as EXR_ENCODE_PIPELINE_INITIALIZER
  bool started_ = false;
};

// The part's pixels, a ZIP chunk (16 rows) at a time, each row as the header's comment says; what
// read_loss_layers reads back of it into `back` when given.
void write_part(const WriteStream& s, exr_context_t ctx, int part, const Unit& u, int columns, LayerLosses* back) {
  const NodeDiagnostics& nd = *u.node;
  const fit::Waterfall& w = nd.report->waterfall;
  const fit::ChainMap& cm = nd.report->chain;
  const std::size_t terms = w.terms.size(), chain_terms = cm.terms.size(), cols = static_cast<std::size_t>(columns);
  const std::vector<std::string> names = unit_channels(*nd.report);
  const std::size_t block = static_cast<std::size_t>(kZipRows) * cols;  // one channel's floats in a chunk
  std::vector<float> chunk(names.size() * block), row((terms + chain_terms) * cols);
  std::vector<std::size_t> term_at, chain_at;  // term -> its index in back's terms, in channel order
  if (back) {
    back->terms.clear();
    back->chain_terms.clear();
    term_at.resize(terms);
    for (std::size_t t : channel_order(w.terms)) {
      term_at[t] = back->terms.size();
      back->terms.push_back({w.terms[t], {}, {}});
    }
    chain_at.resize(chain_terms);
    for (std::size_t t : channel_order(cm.terms)) {
      chain_at[t] = back->chain_terms.size();
      back->chain_terms.push_back({cm.terms[t], {}, {}});
    }
  }
  Clamper quiet;  // counted by make_unit
  Encoder encoder(s, ctx, part);
  for (int y0 = 0; y0 < u.rows; y0 += kZipRows) {
    const int lines = std::min(kZipRows, u.rows - y0);
    for (int l = 0; l < lines; ++l) {
      const int y = y0 + l, src = std::min(y, w.rows() - 1);
      const auto at = [&](std::size_t channel) { return chunk.data() + channel * block + static_cast<std::size_t>(l) * cols; };
      if (nd.spilled) nd.spilled->read_row(src, row.data());
      else clamped_row(w.planes, src, cols, row.data());
      float* chain = row.data() + terms * cols;
      if (y >= cm.rows()) std::fill_n(chain, chain_terms * cols, 0.0f);
      else if (nd.spilled) nd.spilled->read_chain_row(y, chain);
      else clamped_row(cm.planes, y, cols, chain);
      for (std::size_t t = 0; t < terms; ++t) {
        std::copy_n(row.data() + t * cols, cols, at(t));
        std::fill_n(at(terms + t), cols, quiet(w.history[static_cast<std::size_t>(src)][t]));
      }
      for (std::size_t t = 0; t < chain_terms; ++t) std::copy_n(chain + t * cols, cols, at(2 * terms + t));
      if (!back) continue;
      if (y < w.rows())
        for (std::size_t t = 0; t < terms; ++t) {
          LayerLosses::Term& term = back->terms[term_at[t]];
          term.waterfall.insert(term.waterfall.end(), at(t), at(t) + cols);
          term.history.push_back(*at(terms + t));
        }
      if (y < cm.rows())
        for (std::size_t t = 0; t < chain_terms; ++t) {
          LayerLosses::Term& term = back->chain_terms[chain_at[t]];
          term.waterfall.insert(term.waterfall.end(), at(2 * terms + t), at(2 * terms + t) + cols);
        }
    }
    encoder.run(y0, cols, [&](const char* name) {
      return chunk.data() + static_cast<std::size_t>(std::find(names.begin(), names.end(), name) - names.begin()) * block;
    });
  }
  encoder.end();
}

}  // namespace

std::vector<std::string> write_loss_exr(const std::string& path, const ExrHeader& header,
                                        const std::vector<NodeDiagnostics>& nodes, std::vector<LayerLosses>* read_back) {
  std::vector<Unit> units;
  int columns = -1;
  {
    std::vector<const NodeDiagnostics*> kept;
    std::vector<std::string> labels;
    for (const NodeDiagnostics& nd : nodes)
      if (check_unit(path, nd, &columns)) {
        kept.push_back(&nd);
        labels.push_back(nd.name);
      }
    const std::vector<std::string> names = layer_names(labels);
    for (std::size_t i = 0; i < kept.size(); ++i) units.push_back(make_unit(*kept[i], names[i]));
  }
  if (read_back) {
    read_back->clear();
    for (const Unit& u : units) {
      LayerLosses& l = read_back->emplace_back();
      const fit::Waterfall& w = u.node->report->waterfall;
      l.layer = u.name;
      l.name = u.node->name;
      l.node = u.node->node;
      l.solver = u.node->report->solver;
      l.rows = w.rows();
      l.columns = columns;
      l.iterations = w.iterations;  // checked: exact as float
      l.times.assign(u.times.begin(), u.times.end());
      if (u.node->report->chain.rows() > 0) l.u.assign(u.u.begin(), u.u.end());
    }
  }

  try {
    AtomicFile out(path);
    WriteStream stream;
    stream.file = &out;
    exr_context_initializer_t init = initializer(stream);
    init.write_fn = &WriteStream::write;
    CoreContext exr;
    check(stream, exr_start_write(&exr.ctx, path.c_str(), EXR_WRITE_FILE_DIRECTLY, &init));
    int height = 0;
    for (const Unit& u : units) height = std::max(height, u.rows);
    for (const Unit& u : units) add_part(stream, exr.ctx, u, columns, height);
    // A bake where every node fell back still gets a file, so `pinnbake diag` can say so instead of
    // failing on a missing file; EXR needs a part and a channel.
    if (units.empty()) {
      int part = -1;
      check(stream, exr_add_part(exr.ctx, kEmpty, EXR_STORAGE_SCANLINE, &part));
      check(stream, exr_initialize_required_attr_simple(exr.ctx, part, 1, 1, EXR_COMPRESSION_ZIP));
      check(stream, exr_add_channel(exr.ctx, part, kEmpty, EXR_PIXEL_FLOAT, EXR_PERCEPTUALLY_LOGARITHMIC, 1, 1));
    }
    set_string(stream, exr.ctx, 0, "pinnbakeVersion", header.version);
    set_string(stream, exr.ctx, 0, "pinnbakeModels", header.model);
    set_string(stream, exr.ctx, 0, "pinnbakeMode", header.mode);
    set_string(stream, exr.ctx, 0, "pinnbakeSeed", std::to_string(header.seed));
    set_string(stream, exr.ctx, 0, "pinnbakeInput", header.input);
    check(stream, exr_attr_set_int(exr.ctx, 0, "pinnbakeUnits", static_cast<int32_t>(units.size())));
    check(stream, exr_write_header(exr.ctx));
    for (std::size_t i = 0; i < units.size(); ++i)
      write_part(stream, exr.ctx, static_cast<int>(i), units[i], columns, read_back ? &(*read_back)[i] : nullptr);
    if (units.empty()) {
      const float zero = 0;
      Encoder encoder(stream, exr.ctx, 0);
      encoder.run(0, 1, [&](const char*) { return &zero; });
      encoder.end();
    }
    const exr_result_t finished = exr_finish(&exr.ctx);
    check(stream, finished);
    stream.flush();
    out.commit();
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    fail(Exit::io, path + ": cannot encode OpenEXR: " + one_line(e.what()));
  }
  std::vector<std::string> names(nodes.size());
  for (const Unit& u : units) names[static_cast<std::size_t>(u.node - nodes.data())] = u.name;
  return names;
}

namespace {

[[noreturn]] void bad(const std::string& path, const std::string& why) { fail(Exit::bad_input, path + ": " + why); }

// An OpenEXRCore decode pipeline for one part, destroyed on every path; end() is the checked destroy.
class Decoder {
 public:
  Decoder(const CoreStream& s, exr_const_context_t ctx, int part) : s_(s), ctx_(ctx), part_(part) {}
  Decoder(const Decoder&) = delete;
  Decoder& operator=(const Decoder&) = delete;
  ~Decoder() {
    if (started_) exr_decoding_destroy(ctx_, &p_);
  }
  // Decodes the chunk holding row y (of the data window, from its top) into to(name, chunk's first row),
  // rows `line` floats apart, for the channels to gives a place (nullptr: skipped).
  template <class F>
  void run(int y, std::size_t line, F to) {
    exr_chunk_info_t info{};
    check(s_, exr_read_scanline_chunk_info(ctx_, part_, y, &info));
    check(s_, started_ ? exr_decoding_update(ctx_, part_, &info, &p_) : exr_decoding_initialize(ctx_, part_, &info, &p_));
    started_ = true;
    for (int16_t c = 0; c < p_.channel_count; ++c) {
      exr_coding_channel_info_t& ch = p_.channels[c];
      ch.decode_to_ptr = reinterpret_cast<uint8_t*>(to(ch.channel_name, info.start_y, info.height));
      if (ch.decode_to_ptr) float_strides(ch, line);
    }
    // The routines depend on which channels are read and how: chosen again for every chunk.
    check(s_, exr_decoding_choose_default_routines(ctx_, part_, &p_));
    check(s_, exr_decoding_run(ctx_, part_, &p_));
  }
  void end() {
    started_ = false;
    check(s_, exr_decoding_destroy(ctx_, &p_));
  }

 private:
  const CoreStream& s_;
  exr_const_context_t ctx_;
  int part_;
  exr_decode_pipeline_t p_{};  // all zero, as EXR_DECODE_PIPELINE_INITIALIZER
  bool started_ = false;
};

// A scanline EXR opened through OpenEXRCore: its parts, their attributes and channels, whole channels on
// request. Every failure of the library is a CoreFailure, of the file's reads an Error(io).
class ExrFile {
 public:
  explicit ExrFile(const std::string& path) {
    stream_.path = path;
    stream_.fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (stream_.fd < 0) fail(Exit::io, path + ": cannot open: " + std::strerror(errno));
    exr_context_initializer_t init = initializer(stream_);
    init.read_fn = &ReadStream::read;
    init.size_fn = &ReadStream::size;
    const exr_result_t rv = exr_start_read(&exr_.ctx, path.c_str(), &init);
    // The library's word for a file without the magic number (a shorter one is a truncated file).
    if (rv != EXR_ERR_SUCCESS && !stream_.io && stream_.message.rfind("File is not an OpenEXR file", 0) == 0)
      bad(path, "not an OpenEXR file (no EXR magic number)");
    check(stream_, rv);
    check(stream_, exr_get_count(exr_.ctx, &parts_));
  }
  ExrFile(const ExrFile&) = delete;
  ExrFile& operator=(const ExrFile&) = delete;

  int parts() const { return parts_; }
  std::string name(int part) const {
    const char* n = nullptr;
    return exr_get_name(exr_.ctx, part, &n) == EXR_ERR_SUCCESS && n ? n : "";
  }
  exr_attr_box2i_t window(int part) const {
    exr_attr_box2i_t w{};
    check(stream_, exr_get_data_window(exr_.ctx, part, &w));
    return w;
  }
  // The attribute, or nullptr when the part has none of that name and type.
  const exr_attribute_t* attribute(int part, const std::string& name, exr_attribute_type_t type) const {
    const exr_attribute_t* a = nullptr;
    if (exr_get_attribute_by_name(exr_.ctx, part, name.c_str(), &a) != EXR_ERR_SUCCESS || !a || a->type != type) return nullptr;
    return a;
  }
  // The part's channels' names, in the file's (sorted) order.
  std::vector<std::string> channels(int part) const {
    const exr_attr_chlist_t* list = nullptr;
    check(stream_, exr_get_channels(exr_.ctx, part, &list));
    std::vector<std::string> names;
    for (int c = 0; c < list->num_channels; ++c)
      names.emplace_back(list->entries[c].name.str, static_cast<std::size_t>(list->entries[c].name.length));
    return names;
  }

  // Whole channels of the part (every row of its window) as float32; the caller checked that they exist.
  std::vector<std::vector<float>> read(int part, const std::vector<std::string>& names) {
    const exr_attr_box2i_t win = window(part);
    const std::size_t w = static_cast<std::size_t>(win.max.x - win.min.x + 1), h = static_cast<std::size_t>(win.max.y - win.min.y + 1);
    std::vector<std::vector<float>> out(names.size(), std::vector<float>(w * h));
    std::map<std::string, std::size_t, std::less<>> wanted;
    for (std::size_t i = 0; i < names.size(); ++i) wanted[names[i]] = i;
    const exr_attr_chlist_t* list = nullptr;
    check(stream_, exr_get_channels(exr_.ctx, part, &list));
    for (int c = 0; c < list->num_channels; ++c) {
      const exr_attr_chlist_entry_t& e = list->entries[c];
      if (wanted.count(e.name.str) && (e.x_sampling != 1 || e.y_sampling != 1))
        throw CoreFailure(std::string("channel ") + e.name.str + " is subsampled");
    }
    int32_t chunk_rows = 1;
    check(stream_, exr_get_scanlines_per_chunk(exr_.ctx, part, &chunk_rows));
    Decoder decoder(stream_, exr_.ctx, part);
    for (long long y = win.min.y; y <= win.max.y; y += chunk_rows)
      decoder.run(static_cast<int>(y), w, [&](const char* name, int start_y, int rows) -> float* {
        const auto it = wanted.find(std::string_view(name));
        const long long row = static_cast<long long>(start_y) - win.min.y;
        if (it == wanted.end() || row < 0 || row + rows > static_cast<long long>(h)) return nullptr;
        return out[it->second].data() + static_cast<std::size_t>(row) * w;
      });
    decoder.end();
    return out;
  }

 private:
  ReadStream stream_;
  CoreContext exr_;
  int parts_ = 0;
};

std::vector<float> float_vector(const ExrFile& f, int part, const std::string& path, const std::string& name) {
  const exr_attribute_t* a = f.attribute(part, name, EXR_ATTR_FLOAT_VECTOR);
  if (!a) bad(path, "missing float vector attribute " + name + (part ? " in part " + f.name(part) : ""));
  return std::vector<float>(a->floatvector->arr, a->floatvector->arr + a->floatvector->length);
}

std::string string_attr(const ExrFile& f, int part, const std::string& name) {
  const exr_attribute_t* a = f.attribute(part, name, EXR_ATTR_STRING);
  return a && a->string->str ? std::string(a->string->str, static_cast<std::size_t>(a->string->length)) : std::string();
}

long long width_of(const exr_attr_box2i_t& w) { return static_cast<long long>(w.max.x) - w.min.x + 1; }
long long height_of(const exr_attr_box2i_t& w) { return static_cast<long long>(w.max.y) - w.min.y + 1; }

// The part's window, checked to be one a reader can hold.
exr_attr_box2i_t checked_window(const ExrFile& f, int part, const std::string& path) {
  const exr_attr_box2i_t win = f.window(part);
  const long long w = width_of(win), h = height_of(win);
  if (w <= 0 || h <= 0 || w * h > kMaxPixels) bad(path, "implausible data window " + std::to_string(w) + "x" + std::to_string(h));
  return win;
}

// The file-level attributes both layouts share (seed as decimal text).
void read_file_header(const ExrFile& f, const std::string& path, const char* models, ExrSummary& s) {
  s.header.version = string_attr(f, 0, "pinnbakeVersion");
  s.header.model = string_attr(f, 0, models);
  s.header.mode = string_attr(f, 0, "pinnbakeMode");
  s.header.input = string_attr(f, 0, "pinnbakeInput");
  const std::string seed = string_attr(f, 0, "pinnbakeSeed");
  if (seed.empty()) return;
  std::size_t used = 0;
  try {
    s.header.seed = std::stoull(seed, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != seed.size() || seed[0] == '-') bad(path, "pinnbakeSeed \"" + seed + "\" is not a 64-bit number");
}

// Checks a unit's rows, columns and chain rows against its window.
void check_unit_rows(const std::string& path, const NodeSummary& n, long long width, long long height) {
  if (n.rows < 1 || n.rows > height)
    bad(path, "layer " + n.layer + ": " + std::to_string(n.rows) + " iterations for " + std::to_string(height) + " rows");
  if (static_cast<long long>(n.times.size()) != width)
    bad(path, "layer " + n.layer + ": " + std::to_string(n.times.size()) + " times for " + std::to_string(width) + " columns");
  if (!n.u.empty() && static_cast<long long>(n.u.size()) > height)
    bad(path, "layer " + n.layer + ": " + std::to_string(n.u.size()) + " chain rows for " + std::to_string(height) + " rows");
}

// What a unit's channels hold, as read_loss_layers hands them on: each plane cropped to its own rows, each
// history channel's rows (its first column). Channels: planes[i] for names[i], names as channel_plan gives.
struct ChannelPlan {
  std::vector<std::string> names;  // the channels to read
  std::vector<std::string> terms, chain;  // the unit's waterfall and chain terms, in channel order
  std::vector<bool> history;  // per term: its history channel is read (after the terms)
};

// The losses of one unit from its read planes: terms then histories then chain terms, as plan lists them.
LayerLosses unit_losses(const NodeSummary& n, const ChannelPlan& plan, std::vector<std::vector<float>>& planes, std::size_t first) {
  LayerLosses l;
  l.layer = n.layer;
  l.name = n.name;
  l.node = n.node;
  l.solver = n.solver;
  l.rows = n.rows;
  l.columns = n.columns;
  l.iterations = n.iterations;
  l.times = n.times;
  l.u = n.u;
  const std::size_t w = static_cast<std::size_t>(n.columns);
  std::size_t at = first;
  for (const std::string& t : plan.terms) {
    std::vector<float>& p = planes[at++];
    p.resize(static_cast<std::size_t>(n.rows) * w);
    l.terms.push_back({t, std::move(p), {}});
  }
  for (std::size_t t = 0; t < plan.terms.size(); ++t) {
    if (!plan.history[t]) continue;
    const std::vector<float>& p = planes[at++];
    std::vector<float>& rows = l.terms[t].history;
    for (int r = 0; r < n.rows; ++r) rows.push_back(p[static_cast<std::size_t>(r) * w]);
  }
  for (const std::string& t : plan.chain) {
    std::vector<float>& p = planes[at++];
    p.resize(n.u.size() * w);
    l.chain_terms.push_back({t, std::move(p), {}});
  }
  return l;
}

// The plan of a unit whose channels are prefix + term, prefix + history + term, prefix + chain + term
// among `channels` (sorted), a waterfall term being a rest without a '.' (the old layout's layers are
// [A-Za-z0-9_], so there too).
ChannelPlan channel_plan(const std::vector<std::string>& channels, const std::string& waterfall, const std::string& history,
                         const std::string& chain, bool has_chain) {
  ChannelPlan plan;
  const auto rests = [&](const std::string& prefix) {
    std::vector<std::string> out;
    for (auto it = std::lower_bound(channels.begin(), channels.end(), prefix);
         it != channels.end() && it->compare(0, prefix.size(), prefix) == 0; ++it)
      if (it->find('.', prefix.size()) == std::string::npos) out.push_back(it->substr(prefix.size()));
    return out;
  };
  plan.terms = rests(waterfall);
  const std::vector<std::string> histories = rests(history);
  for (const std::string& t : plan.terms) plan.names.push_back(waterfall + t);
  for (const std::string& t : plan.terms) {
    plan.history.push_back(std::binary_search(histories.begin(), histories.end(), t));
    if (plan.history.back()) plan.names.push_back(history + t);
  }
  if (has_chain) plan.chain = rests(chain);
  for (const std::string& t : plan.chain) plan.names.push_back(chain + t);
  return plan;
}

void require_total(const std::string& path, const NodeSummary& n, const ChannelPlan& plan) {
  if (std::find(plan.terms.begin(), plan.terms.end(), "total") == plan.terms.end()) bad(path, "layer " + n.layer + ": missing channel total");
}

// The layout of one part per unit: each part's attributes, then its channels.
template <class F>
void read_parts(ExrFile& f, const std::string& path, ExrSummary& s, F& on_unit) {
  read_file_header(f, path, "pinnbakeModels", s);
  const exr_attribute_t* count = f.attribute(0, "pinnbakeUnits", EXR_ATTR_INT);
  if (count->i < 0 || (count->i == 0 ? f.parts() != 1 : count->i != f.parts()))
    bad(path, std::to_string(count->i) + " units in pinnbakeUnits for " + std::to_string(f.parts()) + " parts");
  const exr_attr_box2i_t first = checked_window(f, 0, path);
  s.width = static_cast<int>(width_of(first));
  s.height = static_cast<int>(height_of(first));
  for (int p = 0; p < count->i; ++p) {
    const exr_attr_box2i_t win = checked_window(f, p, path);
    NodeSummary n;
    n.layer = f.name(p);
    const exr_attribute_t* node = f.attribute(p, "pinnbakeNode", EXR_ATTR_INT);
    if (!node) bad(path, "part " + n.layer + ": no pinnbakeNode");
    n.node = node->i;
    n.name = string_attr(f, p, "pinnbakeNodeName");
    for (float it : float_vector(f, p, path, "pinnbakeIterations")) n.iterations.push_back(static_cast<int>(it));
    for (float t : float_vector(f, p, path, "pinnbakeTimes")) n.times.push_back(t);
    n.params = string_attr(f, p, "pinnbakeParams");
    n.counts = string_attr(f, p, "pinnbakeCounts");
    n.optimizer = string_attr(f, p, "pinnbakeOptimizer");
    n.stop = string_attr(f, p, "pinnbakeStop");
    n.solver = string_attr(f, p, "pinnbakeSolver");
    n.deviation = string_attr(f, p, "pinnbakeDeviation");
    n.model = string_attr(f, p, "pinnbakeModel");
    n.status = string_attr(f, p, "pinnbakeStatus");
    const bool chain = f.attribute(p, "pinnbakeU", EXR_ATTR_FLOAT_VECTOR) != nullptr;
    if (chain) {
      for (float u : float_vector(f, p, path, "pinnbakeU")) n.u.push_back(u);
      if (n.u.empty()) bad(path, "layer " + n.layer + ": no chain rows");
    }
    n.rows = static_cast<int>(n.iterations.size());
    n.columns = static_cast<int>(width_of(win));
    check_unit_rows(path, n, width_of(win), height_of(win));
    if (const exr_attribute_t* c = f.attribute(p, "pinnbakeClamped", EXR_ATTR_INT)) s.clamped += c->i;
    s.height = std::max(s.height, static_cast<int>(height_of(win)));
    const ChannelPlan plan = channel_plan(f.channels(p), "", kHistory, kChain, chain);
    require_total(path, n, plan);
    std::vector<std::vector<float>> planes = f.read(p, plan.names);
    LayerLosses l = unit_losses(n, plan, planes, 0);
    on_unit(std::move(n), std::move(l));
  }
}

// The layout before parts (older bakes): one part of every unit's channels "<L>.<term>",
// "<L>_history.<term>", "<L>_tu.<term>", the units in the table pinnbakeNodes ("L=index:name"), their
// attributes "pinnbake.<L>.<what>". One read of every unit's channels: a chunk holds all of them.
template <class F>
void read_old_layout(ExrFile& f, const std::string& path, const exr_attribute_t* table, ExrSummary& s, F& on_unit) {
  read_file_header(f, path, "pinnbakeModel", s);
  if (const exr_attribute_t* c = f.attribute(0, "pinnbakeClamped", EXR_ATTR_INT)) s.clamped = c->i;
  const exr_attr_box2i_t win = checked_window(f, 0, path);
  s.width = static_cast<int>(width_of(win));
  s.height = static_cast<int>(height_of(win));
  const std::vector<std::string> channels = f.channels(0);
  if (channels.size() > static_cast<std::size_t>(INT16_MAX))
    bad(path, "an older single-part diagnostics file of " + std::to_string(channels.size()) +
                  " channels, more than OpenEXRCore reads in one part (32,767): bake it again for one part per unit");
  std::vector<NodeSummary> nodes;
  std::vector<ChannelPlan> plans;
  std::vector<std::string> names;
  std::vector<std::size_t> first;
  for (int32_t e = 0; e < table->stringvector->n_strings; ++e) {
    const exr_attr_string_t& cell = table->stringvector->strings[e];
    const std::string entry = cell.str ? std::string(cell.str, static_cast<std::size_t>(cell.length)) : std::string();
    const std::size_t eq = entry.find('=');
    const std::size_t colon = eq == std::string::npos ? eq : entry.find(':', eq);
    if (colon == std::string::npos || eq == 0) bad(path, "pinnbakeNodes entry \"" + entry + "\" is not layer=index:name");
    NodeSummary& n = nodes.emplace_back();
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
    for (float it : float_vector(f, 0, path, attr_name(n.layer, "iterations"))) n.iterations.push_back(static_cast<int>(it));
    for (float t : float_vector(f, 0, path, attr_name(n.layer, "times"))) n.times.push_back(t);
    n.params = string_attr(f, 0, attr_name(n.layer, "params"));
    n.counts = string_attr(f, 0, attr_name(n.layer, "counts"));
    n.model = string_attr(f, 0, attr_name(n.layer, "model"));
    n.status = string_attr(f, 0, attr_name(n.layer, "status"));
    const bool chain = f.attribute(0, attr_name(n.layer, "u"), EXR_ATTR_FLOAT_VECTOR) != nullptr;
    if (chain) {
      for (float u : float_vector(f, 0, path, attr_name(n.layer, "u"))) n.u.push_back(u);
      if (n.u.empty()) bad(path, "layer " + n.layer + ": no chain rows");
    }
    n.rows = static_cast<int>(n.iterations.size());
    n.columns = s.width;
    check_unit_rows(path, n, s.width, s.height);
    plans.push_back(channel_plan(channels, n.layer + ".", n.layer + kOldHistorySuffix + ".", n.layer + kOldChainSuffix + ".", chain));
    require_total(path, n, plans.back());
    first.push_back(names.size());
    names.insert(names.end(), plans.back().names.begin(), plans.back().names.end());
  }
  std::vector<std::vector<float>> planes = names.empty() ? std::vector<std::vector<float>>{} : f.read(0, names);
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    LayerLosses l = unit_losses(nodes[i], plans[i], planes, first[i]);
    on_unit(std::move(nodes[i]), std::move(l));
  }
}

// Opens path and hands each unit, in file order, to on_unit(NodeSummary&&, LayerLosses&&), the summary
// with the unit's metadata only; maps every OpenEXR failure to bad_input.
template <class F>
ExrSummary read_units(const std::string& path, F on_unit) {
  try {
    ExrFile f(path);
    ExrSummary s;
    if (const exr_attribute_t* table = f.attribute(0, kOldNodes, EXR_ATTR_STRING_VECTOR)) {
      read_old_layout(f, path, table, s, on_unit);
    } else if (f.attribute(0, "pinnbakeUnits", EXR_ATTR_INT)) {
      read_parts(f, path, s, on_unit);
    } else {
      bad(path, "not a pinnbake loss diagnostics file");
    }
    return s;
  } catch (const CoreFailure& e) {
    bad(path, std::string("truncated or corrupt OpenEXR file: ") + (*e.what() ? e.what() : "unreadable"));
  }
}

}  // namespace

ExrSummary read_loss_exr(const std::string& path) {
  std::vector<NodeSummary> nodes;
  ExrSummary s = read_units(path, [&](NodeSummary&& n, LayerLosses&& l) {
    const std::size_t w = static_cast<std::size_t>(n.columns), last = static_cast<std::size_t>(n.rows - 1) * w;
    for (const LayerLosses::Term& t : l.terms) {
      if (t.history.empty()) continue;
      n.final_loss.names.push_back(t.name);
      n.final_loss.values.push_back(t.history.back());
    }
    const std::vector<float>& total =
        std::find_if(l.terms.begin(), l.terms.end(), [](const LayerLosses::Term& t) { return t.name == "total"; })->waterfall;
    const std::size_t worst = static_cast<std::size_t>(std::max_element(total.begin() + static_cast<std::ptrdiff_t>(last), total.end()) - total.begin());
    n.worst_time = n.times[worst - last];
    n.worst_total = total[worst];
    for (const LayerLosses::Term& t : l.chain_terms) {
      const std::size_t at = static_cast<std::size_t>(std::max_element(t.waterfall.begin(), t.waterfall.end()) - t.waterfall.begin());
      n.chain.push_back({t.name, t.waterfall[at], n.times[at % w], n.u[at / w]});
    }
    nodes.push_back(std::move(n));
  });
  s.nodes = std::move(nodes);
  return s;
}

bool closed_form(const LayerLosses& l) {
  if (!l.solver.empty()) return l.solver == "closed-form";
  return l.chain_terms.empty() && std::all_of(l.iterations.begin(), l.iterations.end(), [](int i) { return i == 0; });
}

std::vector<LayerLosses> read_loss_layers(const std::string& path) {
  std::vector<LayerLosses> layers;
  read_units(path, [&](NodeSummary&&, LayerLosses&& l) { layers.push_back(std::move(l)); });
  return layers;
}

}  // namespace pinnbake::diag
