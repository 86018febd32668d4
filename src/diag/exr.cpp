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
//   Layer names are capped at kMaxLayerChars so every attribute name stays far below the 255-character
//   limit of Imf::Name (which truncates silently).
//
// The file is streamed a row at a time into an AtomicFile (core/fs.h), so the temporary-then-rename and
// the cleanup of the temporary on failure are the same code every other writer uses, and a 10,000-node
// file is never whole in memory (bake spills the waterfalls: PlaneSpill, exr.h); reading goes
// through read_file too, which separates "cannot read the bytes" (io) from "the bytes are not a
// pinnbake diagnostics EXR" (bad_input).
#include "diag/exr.h"

#include <ImfChannelList.h>
#include <ImfFloatVectorAttribute.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfIntAttribute.h>
#include <ImfOutputFile.h>
#include <ImfStdIO.h>
#include <ImfStringAttribute.h>
#include <ImfStringVectorAttribute.h>

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cfloat>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <set>

#include "core/error.h"
#include "core/fs.h"

namespace pinnbake::diag {

namespace {

// Long enough for any sensible node name, short enough that "pinnbake.<L>_history..." and the
// attribute names stay well inside Imf::Name's 255 characters.
constexpr std::size_t kMaxLayerChars = 48;
// Floats represent every integer up to 2^24 exactly; iteration counts are stored as floats.
constexpr int kMaxExactIteration = 1 << 24;
// Bytes of one 16-row ZIP block (16 rows of every channel of every node) above which the file is ZIPS
// (1-row blocks). OpenEXR holds a block and two compressor buffers of its size while writing, about
// 140 KB per node with ZIP: 2 GB for a 10,000-node bake. 16-row blocks compress a small file twice as
// well (a 1-node waterfall: 21 KB against 41 KB); from ~100 nodes the two are the same size (1,000 nodes:
// 37.8 MB ZIP, 37.7 MB ZIPS). So small files keep ZIP and the write's memory stays under ~3 x this.
constexpr std::size_t kMaxZipBlockBytes = std::size_t{4} << 20;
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

// OpenEXR's output stream onto an AtomicFile: buffered (the header alone is thousands of small writes),
// positioned (OpenEXR seeks back to fill in the line offset table). Errors are Error(io) from the file;
// one raised inside OutputFile's destructor (which swallows exceptions) is raised again by flush().
class FileStream : public Imf::OStream {
 public:
  explicit FileStream(AtomicFile& file) : Imf::OStream(file.path().c_str()), file_(file) {}
  void write(const char c[], int n) override {
    if (buffer_.size() + static_cast<std::size_t>(n) > kBuffer) flush_buffer();
    buffer_.append(c, static_cast<std::size_t>(n));
    pos_ += static_cast<std::uint64_t>(n);
  }
  std::uint64_t tellp() override { return pos_; }
  void seekp(std::uint64_t pos) override {
    flush_buffer();
    pos_ = start_ = pos;
  }
  void flush() {
    if (!error_.empty()) fail(Exit::io, error_);
    flush_buffer();
  }

 private:
  static constexpr std::size_t kBuffer = 1 << 20;
  void flush_buffer() {
    try {
      file_.write_at(start_, buffer_.data(), buffer_.size());
    } catch (const Error& e) {
      error_ = e.what();
      throw;
    }
    start_ += buffer_.size();
    buffer_.clear();
  }
  AtomicFile& file_;
  std::string buffer_;
  std::uint64_t start_ = 0, pos_ = 0;  // file offset of buffer_[0]; the stream's position
  std::string error_;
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

PlaneSpill::PlaneSpill(const std::string& folder) : folder_(folder.empty() ? "." : folder) {
  std::string tmpl = (std::filesystem::path(folder_) / ".pinnbake-spill-XXXXXX").string();
  fd_ = ::mkstemp(tmpl.data());
  if (fd_ < 0) fail(Exit::io, folder_ + ": cannot create the diagnostics spill file: " + std::strerror(errno));
  ::unlink(tmpl.c_str());  // the open descriptor keeps it; no name is left to clean up
}

PlaneSpill::~PlaneSpill() {
  if (fd_ >= 0) ::close(fd_);
}

std::uint64_t PlaneSpill::size() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return end_;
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
  {
    std::lock_guard<std::mutex> lock(mutex_);
    sp.offset = end_;
    end_ += bytes.size() * sizeof(float);
  }
  if (!write_all_at(fd_, reinterpret_cast<const char*>(bytes.data()), bytes.size() * sizeof(float), sp.offset))
    fail(Exit::io, folder_ + ": cannot write the diagnostics spill file: " + std::strerror(errno));
  std::vector<std::vector<float>>().swap(w.planes);
  std::vector<std::vector<double>>().swap(cm.planes);
  return sp;
}

void PlaneSpill::read(std::uint64_t offset, char* out, std::size_t n) const {
  if (!read_all_at(fd_, out, n, offset))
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
  std::vector<Imf::FloatVector> times(layers.size());  // per layer: its column times as written
  std::vector<Imf::FloatVector> us(layers.size());     // per layer: u of its chain rows, if any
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
    // then its chain map's row. A y stride of 0 makes each writePixels(1) read the row from the same place.
    std::vector<std::size_t> first(layers.size());  // per layer: its first channel in `line`
    std::size_t channels = 0;
    for (std::size_t li = 0; li < layers.size(); ++li) {
      first[li] = channels;
      channels += 2 * layers[li].node->report->waterfall.terms.size() + layers[li].node->report->chain.terms.size();
    }
    const std::size_t zip_block = 16 * channels * static_cast<std::size_t>(width) * sizeof(float);
    Imf::Header hdr(width, height, 1.0f, Imath::V2f(0, 0), 1.0f, Imf::INCREASING_Y,
                    zip_block > kMaxZipBlockBytes ? Imf::ZIPS_COMPRESSION : Imf::ZIP_COMPRESSION);
    // zlib's fastest level: the default (6) spent ~3 ms of a 40 ms single-node bake deflating one
    // 128 x 64 waterfall, for a file only ~10 % smaller.
    hdr.zipCompressionLevel() = 1;
    hdr.insert("pinnbakeVersion", Imf::StringAttribute(header.version));
    hdr.insert("pinnbakeModel", Imf::StringAttribute(header.model));
    hdr.insert("pinnbakeMode", Imf::StringAttribute(header.mode));
    hdr.insert("pinnbakeSeed", Imf::StringAttribute(std::to_string(header.seed)));
    hdr.insert("pinnbakeInput", Imf::StringAttribute(header.input));
    Imf::StringVector table;
    for (const Layer& l : layers) table.push_back(l.name + "=" + std::to_string(l.node->node) + ":" + l.node->name);
    hdr.insert(kAttrNodes, Imf::StringVectorAttribute(table));

    std::vector<float> line(std::max<std::size_t>(channels, 1) * static_cast<std::size_t>(width), 0.0f);
    Imf::FrameBuffer fb;
    for (std::size_t li = 0; li < layers.size(); ++li) {
      const Layer& l = layers[li];
      const fit::FitReport& r = *l.node->report;
      Imf::FloatVector its(r.waterfall.iterations.begin(), r.waterfall.iterations.end());
      hdr.insert(attr_name(l.name, "iterations"), Imf::FloatVectorAttribute(its));
      hdr.insert(attr_name(l.name, "times"), Imf::FloatVectorAttribute(times[li]));
      hdr.insert(attr_name(l.name, "params"), Imf::StringAttribute(params_string(r)));
      hdr.insert(attr_name(l.name, "counts"), Imf::StringAttribute(counts_string(r)));
      hdr.insert(attr_name(l.name, "model"), Imf::StringAttribute(l.node->model));
      hdr.insert(attr_name(l.name, "status"), Imf::StringAttribute(l.node->status));
      const std::vector<std::string>& terms = r.waterfall.terms;
      const fit::ChainMap& cm = r.chain;
      if (cm.rows() > 0) hdr.insert(attr_name(l.name, "u"), Imf::FloatVectorAttribute(us[li]));
      for (std::size_t t = 0; t < 2 * terms.size() + cm.terms.size(); ++t) {
        const std::string ch = t < 2 * terms.size()
                                   ? (t < terms.size() ? l.name : l.name + kHistorySuffix) + "." + terms[t % terms.size()]
                                   : l.name + kChainSuffix + "." + cm.terms[t - 2 * terms.size()];
        hdr.channels().insert(ch, Imf::Channel(Imf::FLOAT));
        fb.insert(ch, Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(line.data() + (first[li] + t) * width), sizeof(float), 0));
      }
    }
    hdr.insert("pinnbakeClamped", Imf::IntAttribute(clamp.count));
    if (layers.empty()) {
      hdr.channels().insert(kEmptyChannel, Imf::Channel(Imf::FLOAT));
      fb.insert(kEmptyChannel, Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(line.data()), sizeof(float), 0));
    }

    AtomicFile out(path);
    FileStream os(out);
    {
      Imf::OutputFile file(os, hdr);
      file.setFrameBuffer(fb);
      std::vector<float> row;
      Clamper quiet;  // counted above
      for (int y = 0; y < height; ++y) {
        for (std::size_t li = 0; li < layers.size(); ++li) {
          const NodeDiagnostics& nd = *layers[li].node;
          const fit::Waterfall& w = nd.report->waterfall;
          const fit::ChainMap& cm = nd.report->chain;
          const std::size_t terms = w.terms.size(), cols = static_cast<std::size_t>(width);
          const int src = std::min(y, w.rows() - 1);
          float* dst = line.data() + first[li] * cols;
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
        file.writePixels(1);
      }
    }  // the destructor writes the line offset table: the bytes are complete only after it
    os.flush();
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

const Imf::FloatVector& float_vector(const Imf::Header& h, const std::string& path, const std::string& name) {
  const auto* a = h.findTypedAttribute<Imf::FloatVectorAttribute>(name);
  if (!a) bad(path, "missing float vector attribute " + name);
  return a->value();
}

std::string string_attr(const Imf::Header& h, const std::string& name) {
  const auto* a = h.findTypedAttribute<Imf::StringAttribute>(name);
  return a ? a->value() : std::string();
}

// What `diag` reads of a layer: its waterfall total, then its history terms, then its chain terms.
std::vector<std::string> summary_channels(const NodeSummary& n) {
  std::vector<std::string> names{n.layer + ".total"};
  for (const std::string& t : n.final_loss.names) names.push_back(n.layer + kHistorySuffix + "." + t);
  for (const NodeSummary::ChainWorst& c : n.chain) names.push_back(n.layer + kChainSuffix + "." + c.term);
  return names;
}

// A layer's term names, in the EXR's (sorted) channel order: the channels "<layer><suffix>.<term>".
std::vector<std::string> layer_terms(const Imf::Header& h, const std::string& layer, const std::string& suffix = kHistorySuffix) {
  std::vector<std::string> terms;
  const std::string prefix = layer + suffix + ".";
  for (auto it = h.channels().begin(); it != h.channels().end(); ++it) {
    const std::string name = it.name();
    if (name.compare(0, prefix.size(), prefix) == 0) terms.push_back(name.substr(prefix.size()));
  }
  return terms;
}

// Reads whole channels (all rows); the caller checked that they exist.

std::vector<std::vector<float>> read_channels(Imf::InputFile& file, const std::vector<std::string>& names) {
  const Imath::Box2i dw = file.header().dataWindow();
  const std::size_t w = static_cast<std::size_t>(dw.max.x - dw.min.x + 1);
  const std::size_t h = static_cast<std::size_t>(dw.max.y - dw.min.y + 1);
  std::vector<std::vector<float>> out(names.size(), std::vector<float>(w * h));
  Imf::FrameBuffer fb;
  for (std::size_t i = 0; i < names.size(); ++i)
    fb.insert(names[i], Imf::Slice::Make(Imf::FLOAT, out[i].data(), dw, sizeof(float), sizeof(float) * w));
  file.setFrameBuffer(fb);
  file.readPixels(dw.min.y, dw.max.y);
  return out;
}

// OpenEXR's message without the sentence naming the in-memory stream ("... file "(string)". "): the
// caller names the file.
std::string openexr_reason(const std::string& what) {
  std::string reason = one_line(what);
  const std::string stream = "\"(string)\".";
  for (auto at = reason.find(stream); at != std::string::npos; at = reason.find(stream)) {
    const auto sentence = reason.rfind(". ", at);
    const auto begin = sentence == std::string::npos ? 0 : sentence + 2;
    auto end = at + stream.size();
    while (end < reason.size() && reason[end] == ' ') ++end;
    reason.erase(begin, end - begin);
  }
  return reason.empty() ? "unreadable" : reason;
}

// Opens the bytes of path and runs f(InputFile&), mapping every OpenEXR failure to bad_input.
template <class F>
auto with_exr(const std::string& path, F f) {
  const std::string bytes = read_file(path);
  static constexpr char kMagic[] = {0x76, 0x2f, 0x31, 0x01};  // every OpenEXR file starts with it
  if (bytes.size() < sizeof kMagic || bytes.compare(0, sizeof kMagic, kMagic, sizeof kMagic) != 0)
    bad(path, "not an OpenEXR file (no EXR magic number)");
  try {
    Imf::StdISStream is;
    is.str(bytes);
    Imf::InputFile file(is);
    const Imath::Box2i dw = file.header().dataWindow();
    const long long w = static_cast<long long>(dw.max.x) - dw.min.x + 1;
    const long long h = static_cast<long long>(dw.max.y) - dw.min.y + 1;
    if (w <= 0 || h <= 0 || w * h > kMaxPixels)
      bad(path, "implausible data window " + std::to_string(w) + "x" + std::to_string(h));
    return f(file, static_cast<int>(w), static_cast<int>(h));
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    bad(path, "truncated or corrupt OpenEXR file: " + openexr_reason(e.what()));
  }
}

}  // namespace

ExrSummary read_loss_exr(const std::string& path) {
  return with_exr(path, [&](Imf::InputFile& file, int width, int height) {
    const Imf::Header& h = file.header();
    const auto* table = h.findTypedAttribute<Imf::StringVectorAttribute>(kAttrNodes);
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
    if (const auto* c = h.findTypedAttribute<Imf::IntAttribute>("pinnbakeClamped")) s.clamped = c->value();

    for (const std::string& entry : table->value()) {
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
      if (h.findTypedAttribute<Imf::FloatVectorAttribute>(attr_name(n.layer, "u"))) {
        for (float u : float_vector(h, path, attr_name(n.layer, "u"))) n.u.push_back(u);
        if (n.u.empty() || static_cast<int>(n.u.size()) > height)
          bad(path, "layer " + n.layer + ": " + std::to_string(n.u.size()) + " chain rows for " + std::to_string(height) + " rows");
        for (const std::string& t : layer_terms(h, n.layer, kChainSuffix)) n.chain.push_back({t, 0, 0, 0});
      }
      for (const std::string& c : summary_channels(n))
        if (!h.channels().findChannel(c)) bad(path, "layer " + n.layer + ": missing channel " + c);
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
    const auto data = read_channels(file, names);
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
  return with_exr(path, [&](Imf::InputFile& file, int width, int) {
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
      for (auto c = file.header().channels().begin(); c != file.header().channels().end(); ++c) {
        const std::string channel = c.name();
        if (channel.rfind(plane_prefix, 0) == 0) l.terms.push_back({channel.substr(plane_prefix.size()), {}, {}});
      }
      l.u = n.u;
      for (const NodeSummary::ChainWorst& c : n.chain) l.chain_terms.push_back({c.term, {}, {}});
      for (LayerLosses::Term& t : l.chain_terms) {
        names.push_back(n.layer + kChainSuffix + "." + t.name);
        targets.push_back(&t.waterfall);
      }
      for (LayerLosses::Term& t : l.terms) {
        names.push_back(plane_prefix + t.name);
        targets.push_back(&t.waterfall);
        if (file.header().channels().findChannel(history_prefix + t.name)) {
          names.push_back(history_prefix + t.name);
          targets.push_back(&t.history);
        }
      }
    }
    if (names.empty()) return out;
    std::vector<std::vector<float>> data = read_channels(file, names);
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
  return with_exr(path, [&](Imf::InputFile& file, int w, int h) {
    if (!file.header().channels().findChannel(channel)) bad(path, "no channel " + channel);
    if (width) *width = w;
    if (height) *height = h;
    return std::move(read_channels(file, {channel})[0]);
  });
}

}  // namespace pinnbake::diag
