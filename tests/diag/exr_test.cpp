#include "diag/exr.h"

#include <ImfChannelList.h>
#include <ImfFloatVectorAttribute.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfInputPart.h>
#include <ImfIntAttribute.h>
#include <ImfMultiPartInputFile.h>
#include <ImfMultiPartOutputFile.h>
#include <ImfOutputFile.h>
#include <ImfOutputPart.h>
#include <ImfStringAttribute.h>
#include <ImfStringVectorAttribute.h>
#include <gtest/gtest.h>
#include <sys/resource.h>

#include <csignal>
#include <cstdlib>

#include <cfloat>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <set>

#include "core/error.h"
#include "core/fs.h"
#include "fit/rope_fit.h"
#include "test_util.h"

namespace pinnbake::diag {
namespace {

namespace fs = std::filesystem;
using test::TempDir;

// A waterfall with distinct, known values per (term, row, column); the final row's total peaks at
// column peak_col.
fit::FitReport make_report(int rows, int cols, double base, int peak_col) {
  fit::FitReport r;
  r.parameters = {{"omega", "omega", "rad/s", {2}, true}, {"stiffness", "k", "N/m", {4}, true},
                  {"mass", "m", "kg", {1}, false},        {"damping", "c", "N s/m", {0.5}, false},
                  {"anchor", "anchor", "m", {0, 1, 2}, false}, {"rest_length", "L0", "m", {0.25}, false}};
  r.adam_iterations = 300;
  r.lbfgs_iterations = 40;
  r.evaluations = 412;
  r.optimizer = "lbfgs";
  r.stop = base < 5 ? "plateau" : "iterations";  // per report, so a reader that mixes up parts shows
  r.seconds = 1.5;
  fit::Waterfall& w = r.waterfall;
  w.terms = {"momentum", "energy", "keys", "total"};
  w.planes.resize(4);
  for (int x = 0; x < cols; ++x) w.times.push_back(0.1 * x);
  for (int y = 0; y < rows; ++y) w.iterations.push_back(y == 0 ? 0 : 1 << (2 * y));
  for (int y = 0; y < rows; ++y) {
    for (int x = 0; x < cols; ++x) {
      const double v = base + 0.125 * y + 0.001 * x;
      w.planes[0].push_back(static_cast<float>(v));
      w.planes[1].push_back(static_cast<float>(v * 2));
      w.planes[2].push_back(static_cast<float>(v * 3));
      // Decreasing in x except a peak, so the argmax is unambiguous.
      w.planes[3].push_back(static_cast<float>((y == rows - 1 && x == peak_col) ? 100 + base : base - 0.01 * x));
    }
    w.history.push_back({base + y, base + y + 0.5, base / (y + 1), 1.0 / 3.0 + y});
  }
  return r;
}

ExrHeader make_header() {
  ExrHeader h;
  h.version = "0.1.0";
  h.model = "spring";
  h.mode = "exact";
  h.seed = 18446744073709551557ULL;  // above 2^53: a double or float would not hold it
  h.input = "scene.gltf";
  return h;
}

float expected_term(const fit::FitReport& r, int term, int y, int x) {
  const fit::Waterfall& w = r.waterfall;
  const std::size_t i = static_cast<std::size_t>(std::min(y, w.rows() - 1)) * w.columns() + x;
  return w.planes[static_cast<std::size_t>(term)][i];
}

float expected_history(const fit::FitReport& r, int term, int y) {
  const std::vector<double>& l = r.waterfall.history[std::min<std::size_t>(y, r.waterfall.history.size() - 1)];
  return static_cast<float>(l[static_cast<std::size_t>(term)]);
}

const char* kTerms[4] = {"momentum", "energy", "keys", "total"};

// The reader here is OpenEXR's C++ library, independent of the writer (OpenEXRCore).

// Every part's channels, by part name; every channel FLOAT.
std::map<std::string, std::set<std::string>> part_channels(const std::string& path) {
  Imf::MultiPartInputFile f(path.c_str());
  std::map<std::string, std::set<std::string>> out;
  for (int p = 0; p < f.parts(); ++p) {
    std::set<std::string>& names = out[f.header(p).name()];
    for (auto it = f.header(p).channels().begin(); it != f.header(p).channels().end(); ++it) {
      EXPECT_EQ(it.channel().type, Imf::FLOAT) << it.name();
      names.insert(it.name());
    }
  }
  return out;
}

int part_index(const Imf::MultiPartInputFile& f, const std::string& part) {
  for (int p = 0; p < f.parts(); ++p)
    if (f.header(p).name() == part) return p;
  ADD_FAILURE() << "no part " << part;
  return 0;
}

// One channel of one part: width x height floats, row-major.
std::vector<float> imf_channel(const std::string& path, const std::string& part, const std::string& channel, int* width = nullptr,
                               int* height = nullptr) {
  Imf::MultiPartInputFile f(path.c_str());
  Imf::InputPart in(f, part_index(f, part));
  const Imath::Box2i dw = in.header().dataWindow();
  const int w = dw.max.x - dw.min.x + 1, h = dw.max.y - dw.min.y + 1;
  EXPECT_NE(in.header().channels().findChannel(channel), nullptr) << part << " " << channel;
  std::vector<float> px(static_cast<std::size_t>(w) * h, -1.0f);
  Imf::FrameBuffer fb;
  fb.insert(channel, Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(px.data()), sizeof(float), w * sizeof(float)));
  in.setFrameBuffer(fb);
  in.readPixels(dw.min.y, dw.max.y);
  if (width) *width = w;
  if (height) *height = h;
  return px;
}

std::set<std::string> unit_channels() {
  std::set<std::string> s;
  for (const char* t : kTerms) {
    s.insert(t);
    s.insert(std::string("history.") + t);
  }
  return s;
}

TEST(SanitizeLayerName, Cases) {
  EXPECT_EQ(sanitize_layer_name(""), "node");
  EXPECT_EQ(sanitize_layer_name("Arm.L 01"), "Arm_L_01");
  EXPECT_EQ(sanitize_layer_name("a.b.c"), "a_b_c");
  EXPECT_EQ(sanitize_layer_name("Hip Bone"), "Hip_Bone");
  EXPECT_EQ(sanitize_layer_name("ok_Name9"), "ok_Name9");
  EXPECT_EQ(sanitize_layer_name("B\xC3\xA4ume"), "B_ume");                // one '_' per code point
  EXPECT_EQ(sanitize_layer_name("\xE6\x97\xA5\xE6\x9C\xAC"), "__");       // two CJK characters
  EXPECT_EQ(sanitize_layer_name("\xF0\x9F\x98\x80x"), "_x");              // 4-byte emoji
  EXPECT_EQ(sanitize_layer_name("3dNode"), "_3dNode");
  EXPECT_EQ(sanitize_layer_name("..."), "___");
  const std::string longname = sanitize_layer_name(std::string(300, 'a'));
  EXPECT_GE(longname.size(), 16u);
  EXPECT_LE(longname.size(), 64u);  // keeps "pinnbake.<L>_history.iterations" far below 255
  EXPECT_EQ(longname.find_first_not_of('a'), std::string::npos);
}

// pinnbakeCounts names the optimiser that trained the unit with its count, 0 included: a chain whose
// windows start at their optimum (Levenberg-Marquardt, no step) says lm=0, as the report's iterations.lm.
TEST(LossExr, CountsNameTheOptimiserThatTookNoStep) {
  TempDir dir;
  const std::string path = (dir / "loss.exr").string();
  fit::FitReport r = make_report(3, 5, 1.0, 2);
  r.adam_iterations = r.lbfgs_iterations = 0;
  r.optimizer = "levenberg-marquardt";
  r.evaluations = 10;
  write_loss_exr(path, make_header(), {{"Hair", 3, &r, "rope", "ok"}});
  Imf::MultiPartInputFile f(path.c_str());
  EXPECT_EQ(f.header(0).typedAttribute<Imf::StringAttribute>("pinnbakeCounts").value(), "adam=0 lbfgs=0 lm=0 evals=10");
}

TEST(LossExr, TwoNodesClashingNamesRoundTrip) {
  TempDir dir;
  const std::string path = (dir / "loss.exr").string();
  const fit::FitReport a = make_report(3, 5, 1.0, 2);
  const fit::FitReport b = make_report(5, 5, 7.0, 4);
  const fit::FitReport empty;  // no waterfall: skipped
  write_loss_exr(path, make_header(),
                 {{"Arm.L", 3, &a, "spring", "ok"}, {"NoDiag", 4, &empty, "spring", "ok"}, {"Arm L", 7, &b, "spring", "capped"}});

  // One part per unit, in order, each with the unit's channels, all FLOAT.
  EXPECT_EQ(part_channels(path), (std::map<std::string, std::set<std::string>>{{"Arm_L", unit_channels()}, {"Arm_L_2", unit_channels()}}));

  // Every pixel, each part its own rows.
  for (const auto& [layer, rep] : {std::pair{std::string("Arm_L"), &a}, std::pair{std::string("Arm_L_2"), &b}}) {
    for (int t = 0; t < 4; ++t) {
      int w = 0, h = 0;
      const std::vector<float> px = imf_channel(path, layer, kTerms[t], &w, &h);
      ASSERT_EQ(w, 5);
      ASSERT_EQ(h, rep->waterfall.rows());
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x)
          ASSERT_EQ(px[y * w + x], expected_term(*rep, t, y, x)) << layer << " " << kTerms[t] << " " << x << "," << y;
      const std::vector<float> hist = imf_channel(path, layer, std::string("history.") + kTerms[t], &w, &h);
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x)
          ASSERT_EQ(hist[y * w + x], expected_history(*rep, t, y)) << layer << " history " << kTerms[t] << " " << y;
    }
  }

  // Attributes: the file's in the first part, each unit's in its own.
  {
    Imf::MultiPartInputFile f(path.c_str());
    ASSERT_EQ(f.parts(), 2);
    EXPECT_EQ(f.header(0).name(), "Arm_L");
    EXPECT_EQ(f.header(1).name(), "Arm_L_2");
    const Imf::Header& h = f.header(0);
    EXPECT_EQ(h.typedAttribute<Imf::StringAttribute>("pinnbakeSeed").value(), "18446744073709551557");
    EXPECT_EQ(h.typedAttribute<Imf::StringAttribute>("pinnbakeModels").value(), "spring");
    EXPECT_EQ(h.typedAttribute<Imf::StringAttribute>("pinnbakeVersion").value(), "0.1.0");
    EXPECT_EQ(h.typedAttribute<Imf::StringAttribute>("pinnbakeInput").value(), "scene.gltf");
    EXPECT_EQ(h.typedAttribute<Imf::IntAttribute>("pinnbakeUnits").value(), 2);
    EXPECT_EQ(f.header(1).find("pinnbakeUnits"), f.header(1).end());
    for (int p = 0; p < 2; ++p) {
      const Imf::Header& u = f.header(p);
      EXPECT_EQ(u.compression(), Imf::ZIP_COMPRESSION);
      EXPECT_EQ(u.dataWindow().min, Imath::V2i(0, 0));
      EXPECT_EQ(u.dataWindow().max, Imath::V2i(4, p == 0 ? 2 : 4));
      EXPECT_EQ(u.typedAttribute<Imf::IntAttribute>("pinnbakeClamped").value(), 0);
      EXPECT_EQ(u.typedAttribute<Imf::FloatVectorAttribute>("pinnbakeTimes").value(), (std::vector<float>{0.0f, 0.1f, 0.2f, 0.3f, 0.4f}));
      EXPECT_EQ(u.typedAttribute<Imf::StringAttribute>("pinnbakeParams").value(), "omega=2 k=4 m=1 c=0.5 anchor=0,1,2 L0=0.25");
      EXPECT_EQ(u.typedAttribute<Imf::StringAttribute>("pinnbakeCounts").value(), "adam=300 lbfgs=40 evals=412");
      EXPECT_EQ(u.typedAttribute<Imf::StringAttribute>("pinnbakeModel").value(), "spring");
      EXPECT_EQ(u.typedAttribute<Imf::StringAttribute>("pinnbakeOptimizer").value(), "lbfgs");
      EXPECT_EQ(u.typedAttribute<Imf::StringAttribute>("pinnbakeStop").value(), p == 0 ? "plateau" : "iterations");
      EXPECT_EQ(u.find("pinnbakeU"), u.end());  // not a chain
    }
    EXPECT_EQ(f.header(0).typedAttribute<Imf::FloatVectorAttribute>("pinnbakeIterations").value(), (std::vector<float>{0, 4, 16}));
    EXPECT_EQ(f.header(1).typedAttribute<Imf::FloatVectorAttribute>("pinnbakeIterations").value(), (std::vector<float>{0, 4, 16, 64, 256}));
    EXPECT_EQ(f.header(0).typedAttribute<Imf::IntAttribute>("pinnbakeNode").value(), 3);
    EXPECT_EQ(f.header(1).typedAttribute<Imf::IntAttribute>("pinnbakeNode").value(), 7);
    EXPECT_EQ(f.header(0).typedAttribute<Imf::StringAttribute>("pinnbakeNodeName").value(), "Arm.L");
    EXPECT_EQ(f.header(1).typedAttribute<Imf::StringAttribute>("pinnbakeNodeName").value(), "Arm L");
    EXPECT_EQ(f.header(0).typedAttribute<Imf::StringAttribute>("pinnbakeStatus").value(), "ok");
    EXPECT_EQ(f.header(1).typedAttribute<Imf::StringAttribute>("pinnbakeStatus").value(), "capped");
  }

  // The summary reader.
  const ExrSummary s = read_loss_exr(path);
  EXPECT_EQ(s.width, 5);
  EXPECT_EQ(s.height, 5);
  EXPECT_EQ(s.header.version, "0.1.0");
  EXPECT_EQ(s.header.model, "spring");
  EXPECT_EQ(s.header.mode, "exact");
  EXPECT_EQ(s.header.seed, 18446744073709551557ULL);
  EXPECT_EQ(s.header.input, "scene.gltf");
  EXPECT_EQ(s.clamped, 0);
  ASSERT_EQ(s.nodes.size(), 2u);
  const NodeSummary& na = s.nodes[0];
  const NodeSummary& nb = s.nodes[1];
  EXPECT_EQ(na.layer, "Arm_L");
  EXPECT_EQ(na.name, "Arm.L");
  EXPECT_EQ(na.node, 3);
  EXPECT_EQ(na.rows, 3);
  EXPECT_EQ(na.columns, 5);
  EXPECT_EQ(na.iterations, (std::vector<int>{0, 4, 16}));
  EXPECT_EQ(nb.layer, "Arm_L_2");
  EXPECT_EQ(nb.name, "Arm L");
  EXPECT_EQ(nb.node, 7);
  EXPECT_EQ(nb.rows, 5);
  EXPECT_EQ(na.status, "ok");
  EXPECT_EQ(nb.status, "capped");
  EXPECT_EQ(nb.model, "spring");
  EXPECT_EQ(na.optimizer, "lbfgs");
  EXPECT_EQ(na.stop, "plateau");
  EXPECT_EQ(nb.stop, "iterations");
  // final_loss: the node's own last history row (row 2 for a, not the repeated row 4).
  EXPECT_EQ(na.final_loss.get("momentum"), static_cast<float>(1.0 + 2));
  EXPECT_EQ(na.final_loss.get("energy"), static_cast<float>(1.0 + 2 + 0.5));
  EXPECT_EQ(na.final_loss.get("keys"), static_cast<float>(1.0 / 3));
  EXPECT_EQ(na.final_loss.get("total"), static_cast<float>(1.0 / 3.0 + 2));
  EXPECT_EQ(nb.final_loss.get("momentum"), static_cast<float>(7.0 + 4));
  // worst: the constructed peak columns 2 and 4.
  EXPECT_NEAR(na.worst_time, 0.2, 1e-6);
  EXPECT_NEAR(na.worst_total, 101.0, 1e-5);
  EXPECT_NEAR(nb.worst_time, 0.4, 1e-6);
  EXPECT_NEAR(nb.worst_total, 107.0, 1e-5);
  EXPECT_EQ(na.params, "omega=2 k=4 m=1 c=0.5 anchor=0,1,2 L0=0.25");
}

// Part names are unique (OpenEXR requires it of a multi-part file): clashing node names get _2, _3, ...
TEST(LossExr, PartNamesAreUnique) {
  TempDir dir;
  const std::string path = (dir / "loss.exr").string();
  const fit::FitReport r = make_report(2, 3, 1.0, 0);
  write_loss_exr(path, make_header(),
                 {{"Arm", 0, &r, {}, {}}, {"Arm_2", 1, &r, {}, {}}, {"Arm", 2, &r, {}, {}}, {"", 3, &r, {}, {}}, {"Arm_history", 4, &r, {}, {}}});
  const std::map<std::string, std::set<std::string>> parts = part_channels(path);
  EXPECT_EQ(parts.size(), 5u);
  for (const auto& [part, channels] : parts) EXPECT_EQ(channels, unit_channels()) << part;
  const ExrSummary s = read_loss_exr(path);
  ASSERT_EQ(s.nodes.size(), 5u);
  std::vector<std::string> layers;
  for (const NodeSummary& n : s.nodes) layers.push_back(n.layer);
  EXPECT_EQ(layers, (std::vector<std::string>{"Arm", "Arm_2", "Arm_3", "node", "Arm_history"}));
  EXPECT_EQ(s.nodes[3].name, "");
  EXPECT_EQ(s.nodes[2].node, 2);
}

TEST(LossExr, NonFiniteValuesAreClampedAndCounted) {
  TempDir dir;
  const std::string path = (dir / "loss.exr").string();
  fit::FitReport r = make_report(1, 4, 1.0, 0);
  r.waterfall.planes[0][0] = std::numeric_limits<float>::quiet_NaN();
  r.waterfall.planes[0][1] = std::numeric_limits<float>::infinity();
  r.waterfall.planes[1][2] = -std::numeric_limits<float>::infinity();
  r.waterfall.history[0][3] = 1e300;  // finite double, not a float
  write_loss_exr(path, make_header(), {{"n", 0, &r, {}, {}}});
  const std::vector<float> m = imf_channel(path, "n", "momentum");
  EXPECT_EQ(m[0], FLT_MAX);
  EXPECT_EQ(m[1], FLT_MAX);
  EXPECT_EQ(m[2], r.waterfall.planes[0][2]);
  EXPECT_EQ(imf_channel(path, "n", "energy")[2], -FLT_MAX);
  for (float v : imf_channel(path, "n", "history.total")) EXPECT_EQ(v, FLT_MAX);
  const ExrSummary s = read_loss_exr(path);
  EXPECT_EQ(s.clamped, 4);  // three pixels and one history value (one row: each written once)
  EXPECT_EQ(s.nodes.at(0).final_loss.get("total"), FLT_MAX);
}

TEST(LossExr, MissingFolderIsIoErrorAndLeavesNothing) {
  TempDir dir;
  const std::string path = (dir / "missing" / "loss.exr").string();
  const fit::FitReport r = make_report(2, 3, 1.0, 0);
  EXPECT_NE(test::error_message([&] { write_loss_exr(path, make_header(), {{"n", 0, &r, {}, {}}}); }, Exit::io).find(path),
            std::string::npos);
  EXPECT_FALSE(fs::exists(path));
  EXPECT_TRUE(fs::is_empty(dir.path));
}

TEST(LossExr, ReplacesAnExistingFileOnlyWithACompleteOne) {
  TempDir dir;
  const std::string path = (dir / "loss.exr").string();
  { std::ofstream(path) << "old contents"; }
  const fit::FitReport a = make_report(2, 3, 1.0, 1);
  write_loss_exr(path, make_header(), {{"first", 0, &a, {}, {}}});
  ASSERT_EQ(read_loss_exr(path).nodes.at(0).name, "first");

  const fit::FitReport b = make_report(4, 6, 2.0, 5);
  write_loss_exr(path, make_header(), {{"second", 1, &b, {}, {}}});
  const ExrSummary s = read_loss_exr(path);
  ASSERT_EQ(s.nodes.size(), 1u);
  EXPECT_EQ(s.nodes[0].name, "second");
  EXPECT_EQ(s.width, 6);
  EXPECT_EQ(s.height, 4);
  EXPECT_NEAR(s.nodes[0].worst_time, 0.5, 1e-6);

  // A write that fails (grids differ) keeps the previous file intact and leaves no temporary.
  const std::string before = read_file(path);
  const fit::FitReport c = make_report(2, 7, 1.0, 0);
  EXPECT_THROW(write_loss_exr(path, make_header(), {{"x", 0, &a, {}, {}}, {"y", 1, &c, {}, {}}}), Error);
  EXPECT_EQ(read_file(path), before);
  int entries = 0;
  for (const auto& e : fs::directory_iterator(dir.path)) {
    (void)e;
    ++entries;
  }
  EXPECT_EQ(entries, 1);
}

TEST(LossExr, NoWaterfallsGivesAFileOfNoUnits) {
  TempDir dir;
  const std::string path = (dir / "loss.exr").string();
  const fit::FitReport empty;
  write_loss_exr(path, make_header(), {{"a", 0, &empty, {}, {}}, {"b", 1, nullptr, {}, {}}});
  const ExrSummary s = read_loss_exr(path);
  EXPECT_TRUE(s.nodes.empty());
  EXPECT_EQ(s.header.seed, 18446744073709551557ULL);
  EXPECT_EQ(part_channels(path), (std::map<std::string, std::set<std::string>>{{"empty", {"empty"}}}));
  EXPECT_EQ(Imf::MultiPartInputFile(path.c_str()).header(0).typedAttribute<Imf::IntAttribute>("pinnbakeUnits").value(), 0);
}

std::string expect_error(const std::string& path, Exit code) {
  const std::string message = test::error_message([&] { read_loss_exr(path); }, code);
  EXPECT_EQ(message.rfind(path + ": ", 0), 0u) << message;
  EXPECT_EQ(message.find('\n'), std::string::npos) << message;
  return message;
}

TEST(LossExr, RejectsFilesThatAreNotPinnbakeDiagnostics) {
  TempDir dir;
  const std::string text = (dir / "notes.exr").string();
  { std::ofstream(text) << "this is not an OpenEXR file\n"; }
  expect_error(text, Exit::bad_input);
  expect_error((dir / "absent.exr").string(), Exit::io);

  // A valid EXR written by someone else: no node table.
  const std::string plain = (dir / "plain.exr").string();
  {
    Imf::Header h(2, 2);
    h.channels().insert("R", Imf::Channel(Imf::FLOAT));
    std::vector<float> px(4, 0.5f);
    Imf::FrameBuffer fb;
    fb.insert("R", Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(px.data()), sizeof(float), 2 * sizeof(float)));
    Imf::OutputFile f(plain.c_str(), h);
    f.setFrameBuffer(fb);
    f.writePixels(2);
  }
  EXPECT_EQ(test::error_message([&] { read_loss_exr(plain); }, Exit::bad_input),
            plain + ": not a pinnbake loss diagnostics file");

  // Truncated diagnostics files: every prefix is an error, never a crash or garbage.
  const std::string good = (dir / "good.exr").string();
  const fit::FitReport r = make_report(6, 16, 1.0, 3);
  write_loss_exr(good, make_header(), {{"n", 0, &r, {}, {}}});
  const std::string bytes = read_file(good);
  const std::string cut = (dir / "cut.exr").string();
  for (std::size_t len : {std::size_t{0}, std::size_t{3}, std::size_t{40}, bytes.size() / 2, bytes.size() - 9}) {
    write_file_atomic(cut, std::string_view(bytes).substr(0, len));
    expect_error(cut, Exit::bad_input);
  }
}

// The writer's file refusing a write (here: past RLIMIT_FSIZE) is the file's own io error, naming it, not
// the C library's "write failed"; and no temporary is left.
TEST(LossExr, AWriteTheFileRefusesIsTheFilesIoError) {
  TempDir dir;
  const std::string path = (dir / "loss.exr").string();
  const fit::FitReport r = make_report(6, 16, 1.0, 3);
  rlimit old{};
  ASSERT_EQ(getrlimit(RLIMIT_FSIZE, &old), 0);
  rlimit small = old;
  small.rlim_cur = 256;  // less than the header
  const auto old_handler = std::signal(SIGXFSZ, SIG_IGN);  // a write past the limit fails with EFBIG instead
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &small), 0);
  const std::string message = test::error_message([&] { write_loss_exr(path, make_header(), {{"n", 0, &r, {}, {}}}); }, Exit::io);
  setrlimit(RLIMIT_FSIZE, &old);
  std::signal(SIGXFSZ, old_handler);
  EXPECT_NE(message.find(": cannot write: "), std::string::npos) << message;
  EXPECT_EQ(message.find("OpenEXR"), std::string::npos) << message;
  EXPECT_FALSE(std::filesystem::exists(path));
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir.path), std::filesystem::directory_iterator()), 0);
}

// `diag` on a non-EXR or truncated file printed OpenEXR's name for its in-memory stream.
TEST(LossExr, NonExrAndTruncatedFilesDoNotLeakTheStreamName) {
  TempDir dir;
  const std::string text = (dir / "notes.exr").string();
  { std::ofstream(text) << "this is not an OpenEXR file\n"; }
  EXPECT_EQ(expect_error(text, Exit::bad_input), text + ": not an OpenEXR file (no EXR magic number)");
  const std::string good = (dir / "good.exr").string(), cut = (dir / "cut.exr").string();
  const fit::FitReport r = make_report(6, 16, 1.0, 3);
  write_loss_exr(good, make_header(), {{"n", 0, &r, {}, {}}});
  const std::string bytes = read_file(good);
  for (std::size_t len : {std::size_t{6}, std::size_t{40}, bytes.size() / 2, bytes.size() - 9}) {
    write_file_atomic(cut, std::string_view(bytes).substr(0, len));
    const std::string message = expect_error(cut, Exit::bad_input);
    EXPECT_EQ(message.find("(string)"), std::string::npos) << message;
    EXPECT_NE(message.find("truncated or corrupt OpenEXR file: "), std::string::npos) << message;
  }
}

TEST(LossExr, ReadLossLayersFindsEveryTermOfEveryLayerCroppedToItsRows) {
  TempDir dir;
  const std::string path = (dir / "loss.exr").string();
  const fit::FitReport a = make_report(3, 5, 1.0, 2);
  const fit::FitReport b = make_report(5, 5, 7.0, 4);
  write_loss_exr(path, make_header(), {{"A", 1, &a, {}, {}}, {"B", 2, &b, {}, {}}});
  const std::vector<LayerLosses> layers = read_loss_layers(path);
  ASSERT_EQ(layers.size(), 2u);
  const fit::FitReport* reports[2] = {&a, &b};
  for (int li = 0; li < 2; ++li) {
    const LayerLosses& l = layers[static_cast<std::size_t>(li)];
    const fit::FitReport& r = *reports[li];
    SCOPED_TRACE(l.layer);
    EXPECT_EQ(l.node, li + 1);
    EXPECT_EQ(l.rows, r.waterfall.rows());
    EXPECT_EQ(l.columns, 5);
    EXPECT_EQ(l.iterations, r.waterfall.iterations);
    ASSERT_EQ(l.times.size(), 5u);
    EXPECT_FLOAT_EQ(static_cast<float>(l.times[4]), 0.4f);
    std::vector<std::string> names;
    for (const LayerLosses::Term& t : l.terms) names.push_back(t.name);
    EXPECT_EQ(names, (std::vector<std::string>{"energy", "keys", "momentum", "total"}));  // EXR's channel order
    const int term_of[4] = {1, 2, 0, 3};  // index into kTerms
    for (std::size_t t = 0; t < l.terms.size(); ++t) {
      ASSERT_EQ(l.terms[t].waterfall.size(), static_cast<std::size_t>(l.rows * 5));
      ASSERT_EQ(l.terms[t].history.size(), static_cast<std::size_t>(l.rows));
      for (int y = 0; y < l.rows; ++y) {
        EXPECT_EQ(l.terms[t].history[static_cast<std::size_t>(y)], expected_history(r, term_of[t], y));
        for (int x = 0; x < 5; ++x)
          EXPECT_EQ(l.terms[t].waterfall[static_cast<std::size_t>(y * 5 + x)], expected_term(r, term_of[t], y, x));
      }
    }
  }
}

// Regression, the 10,000-node bake: with every node's channels in one part, OpenEXRCore's coding pipelines
// counted the part's channels in an int16_t, so a file of more than 32,767 channels (4,096 nodes and up)
// failed to write, and to read, with "Mismatch in channel counts: stored 14464, incoming 80000". A part
// per unit: 4,097 one-row units (32,776 channels), read back by OpenEXR's C++ library and by
// read_loss_layers.
TEST(LossExr, MoreThan32767ChannelsAreWrittenAndReadBack) {
  TempDir dir;
  const int nodes = 4097, cols = 2;
  std::vector<fit::FitReport> reports;
  for (int i = 0; i < nodes; ++i) reports.push_back(make_report(1, cols, 1.0 + i, i % cols));
  std::vector<NodeDiagnostics> in;
  for (int i = 0; i < nodes; ++i) in.push_back({"N" + std::to_string(i), i, &reports[static_cast<std::size_t>(i)], {}, {}});
  const std::string path = (dir / "many.exr").string();
  write_loss_exr(path, make_header(), in);
  const std::vector<LayerLosses> layers = read_loss_layers(path);
  ASSERT_EQ(layers.size(), static_cast<std::size_t>(nodes));
  Imf::MultiPartInputFile f(path.c_str());
  ASSERT_EQ(f.parts(), nodes);
  const int term_of[4] = {1, 2, 0, 3};  // EXR's channel order into kTerms
  for (const int i : {0, 1, 2048, 4095, 4096}) {
    const fit::FitReport& r = reports[static_cast<std::size_t>(i)];
    const std::string layer = "N" + std::to_string(i);
    ASSERT_EQ(f.header(i).name(), layer);
    EXPECT_EQ(f.header(i).compression(), Imf::ZIP_COMPRESSION);
    Imf::InputPart part(f, i);
    std::vector<float> px(cols);
    Imf::FrameBuffer fb;
    fb.insert("total", Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(px.data()), sizeof(float), cols * sizeof(float)));
    part.setFrameBuffer(fb);
    part.readPixels(0, 0);
    for (int x = 0; x < cols; ++x) EXPECT_EQ(px[static_cast<std::size_t>(x)], expected_term(r, 3, 0, x)) << layer;
    const LayerLosses& l = layers[static_cast<std::size_t>(i)];
    ASSERT_EQ(l.layer, layer);
    for (std::size_t t = 0; t < l.terms.size(); ++t)
      for (int x = 0; x < cols; ++x)
        EXPECT_EQ(l.terms[t].waterfall[static_cast<std::size_t>(x)], expected_term(r, term_of[t], 0, x)) << layer << " " << t;
  }
}

// The rope's (t, u) layer, read back through OpenEXR, against the momentum and constitutive residuals
// recomputed here from the fitted chain's positions, velocities and tensions (accelerations by central
// differences) in physical units: momentum |a + gamma v - (T_i e_i - T_{i-1} e_{i-1}) / m_i - g|^2 / |g|^2
// (physics/rope.h's nondimensional form divided by its residual scale |g| T^2 / S), constitutive
// kc^2 (|d_s| / l_s - 1 - T_s / c^2)^2 of the segment above the node.
TEST(LossExr, RopeChainLayerIsTheFieldsResidualOverTimeAndU) {
  constexpr int N = 5;
  constexpr double kSegment = 0.25, kStep = 1e-5;  // m; s, the acceleration's difference step
  constexpr double kRelative = 2e-3, kAbsolute = 1e-9;  // float32 storage and the difference's error
  fit::RopeProblem p;
  p.rest.assign(N - 1, kSegment);
  for (int i = 0; i < N; ++i) {
    p.start.x.push_back(Eigen::Vector3d(0, 2 - kSegment * i, 0));
    p.start.v.push_back(Eigen::Vector3d::Zero());
  }
  p.top = [](double t, Eigen::Vector3d* x, Eigen::Vector3d* v) {
    *x = Eigen::Vector3d(0.25 * (1 - std::cos(M_PI * t)), 2, 0);
    *v = Eigen::Vector3d(0.25 * M_PI * std::sin(M_PI * t), 0, 0);
  };
  p.end_time = 0.5;
  fit::RopeSettings s;
  s.optimizer = fit::Optimizer::lbfgs;
  s.lbfgs_iterations = 60;  // a rough field has residuals worth comparing
  s.wave_speed = 20;
  const fit::RopeFit f = fit::fit_rope(p, s);
  ASSERT_TRUE(f.curve) << f.report.message;
  const fit::ChainMap& map = f.report.chain;
  ASSERT_EQ(map.rows(), N);
  EXPECT_EQ(map.u, (std::vector<double>{0, 0.25, 0.5, 0.75, 1}));
  EXPECT_EQ(map.terms, (std::vector<std::string>{"momentum", "constitutive", "keys"}));

  TempDir dir;
  const std::string path = (dir / "rope.loss.exr").string();
  std::vector<LayerLosses> written;
  write_loss_exr(path, {"test", "rope", "exact", 1, "in.gltf"}, {{"Rope", 0, &f.report, "rope", "ok"}}, &written);
  int w = 0, h = 0;
  const std::vector<float> mom = imf_channel(path, "Rope", "tu.momentum", &w, &h);
  const std::vector<float> con = imf_channel(path, "Rope", "tu.constitutive", &w, &h);
  ASSERT_EQ(w, map.columns());
  ASSERT_GE(h, N);
  const double g = 9.81, gamma = s.damping, kc = s.constitutive_scale;
  for (int c : {3, 7, 19, 27}) {  // inside windows (16 columns each), where the difference stays in one
    ASSERT_LT(c, w);
    const double t = map.times[static_cast<std::size_t>(c)];
    std::vector<std::vector<Eigen::Vector3d>> x, v, vp, vm;
    std::vector<std::vector<double>> T, unused;
    f.curve->evaluate({t}, &x, &v, &T);
    f.curve->evaluate({t + kStep}, nullptr, &vp);
    f.curve->evaluate({t - kStep}, nullptr, &vm);
    EXPECT_EQ(mom[static_cast<std::size_t>(c)], 0.0f);  // the top is prescribed
    for (int i = 1; i < N; ++i) {
      SCOPED_TRACE("t " + std::to_string(t) + " node " + std::to_string(i));
      auto e = [&](int seg) { return Eigen::Vector3d((x[0][static_cast<std::size_t>(seg + 1)] - x[0][static_cast<std::size_t>(seg)]).normalized()); };
      const Eigen::Vector3d a = (vp[0][static_cast<std::size_t>(i)] - vm[0][static_cast<std::size_t>(i)]) / (2 * kStep);
      const double lumped = i + 1 < N ? kSegment : kSegment / 2;  // per unit line density
      Eigen::Vector3d force = -T[0][static_cast<std::size_t>(i - 1)] * e(i - 1);
      if (i + 1 < N) force += T[0][static_cast<std::size_t>(i)] * e(i);
      const Eigen::Vector3d r = a + gamma * v[0][static_cast<std::size_t>(i)] - force / lumped - Eigen::Vector3d(0, -g, 0);
      const double want_m = r.squaredNorm() / (g * g);
      const double len = (x[0][static_cast<std::size_t>(i)] - x[0][static_cast<std::size_t>(i - 1)]).norm();
      const double q = kc * (len / kSegment - 1 - T[0][static_cast<std::size_t>(i - 1)] / (s.wave_speed * s.wave_speed));
      const std::size_t at = static_cast<std::size_t>(i * w + c);
      EXPECT_NEAR(mom[at], want_m, kRelative * want_m + kAbsolute);
      EXPECT_NEAR(con[at], q * q, kRelative * q * q + kAbsolute);
    }
  }
  // diag's summary names the chain layer's largest values where they are.
  const ExrSummary sum = read_loss_exr(path);
  ASSERT_EQ(sum.nodes.size(), 1u);
  ASSERT_EQ(sum.nodes[0].chain.size(), 3u);
  float worst = 0;
  for (int y = 0; y < N; ++y)
    for (int x = 0; x < w; ++x) worst = std::max(worst, mom[static_cast<std::size_t>(y * w + x)]);
  EXPECT_EQ(sum.nodes[0].chain[1].term, "keys");  // sorted channel order
  EXPECT_EQ(sum.nodes[0].chain[0].term, "constitutive");
  EXPECT_EQ(static_cast<float>(sum.nodes[0].chain[2].value), worst);
  const std::vector<LayerLosses> layers = read_loss_layers(path);
  ASSERT_EQ(layers[0].chain_terms.size(), 3u);
  EXPECT_EQ(layers[0].u.size(), static_cast<std::size_t>(N));
  // What the writer hands back (bake --html) is what the reader finds, chain planes included.
  ASSERT_EQ(written.size(), 1u);
  EXPECT_EQ(written[0].u, layers[0].u);
  ASSERT_EQ(written[0].chain_terms.size(), 3u);
  for (std::size_t t = 0; t < 3; ++t) {
    EXPECT_EQ(written[0].chain_terms[t].name, layers[0].chain_terms[t].name);
    EXPECT_EQ(written[0].chain_terms[t].waterfall, layers[0].chain_terms[t].waterfall);
  }
}

// What the writer hands back is what the reader finds (OpenEXR reads the file): names, rows cropped,
// terms in channel order, float32 values clamped as written, the column times as stored.
TEST(LossExr, WrittenLayersAreWhatReadLossLayersReadsBack) {
  TempDir dir;
  const std::string path = (dir / "loss.exr").string();
  const fit::FitReport a = make_report(3, 5, 1.0, 2);
  fit::FitReport b = make_report(5, 5, 7.0, 4);
  b.waterfall.planes[1][3] = std::numeric_limits<float>::infinity();
  b.waterfall.history[2][0] = 1e300;
  b.waterfall.times[1] = 0.1 + 1e-12;  // not a float
  std::vector<LayerLosses> written{LayerLosses{}};  // replaced, not appended to
  write_loss_exr(path, make_header(), {{"A b", 1, &a, {}, {}}, {"none", 3, nullptr, {}, {}}, {"A.b", 2, &b, {}, {}}}, &written);
  const std::vector<LayerLosses> read = read_loss_layers(path);
  ASSERT_EQ(written.size(), 2u);
  ASSERT_EQ(read.size(), 2u);
  for (std::size_t i = 0; i < 2; ++i) {
    SCOPED_TRACE(read[i].layer);
    EXPECT_EQ(written[i].layer, read[i].layer);
    EXPECT_EQ(written[i].name, read[i].name);
    EXPECT_EQ(written[i].node, read[i].node);
    EXPECT_EQ(written[i].rows, read[i].rows);
    EXPECT_EQ(written[i].columns, read[i].columns);
    EXPECT_EQ(written[i].iterations, read[i].iterations);
    EXPECT_EQ(written[i].times, read[i].times);
    ASSERT_EQ(written[i].terms.size(), read[i].terms.size());
    for (std::size_t t = 0; t < read[i].terms.size(); ++t) {
      EXPECT_EQ(written[i].terms[t].name, read[i].terms[t].name);
      EXPECT_EQ(written[i].terms[t].waterfall, read[i].terms[t].waterfall);
      EXPECT_EQ(written[i].terms[t].history, read[i].terms[t].history);
    }
  }
  EXPECT_EQ(read[1].terms[0].waterfall[3], FLT_MAX);  // energy, the clamped infinity
}

// A chain map by hand: values distinct per (term, row, column), one beyond float range.
fit::ChainMap make_chain(int rows, int cols) {
  fit::ChainMap m;
  m.terms = {"momentum", "constitutive", "keys"};
  for (int x = 0; x < cols; ++x) m.times.push_back(0.1 * x);
  for (int y = 0; y < rows; ++y) m.u.push_back(y / (rows - 1.0));
  m.planes.assign(3, {});
  for (int t = 0; t < 3; ++t)
    for (int y = 0; y < rows; ++y)
      for (int x = 0; x < cols; ++x) m.planes[static_cast<std::size_t>(t)].push_back(t + 0.5 * y + 0.001 * x);
  m.planes[1][3] = 1e300;
  return m;
}

std::vector<std::string> folder_entries(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  return names;
}

// The refactoring guard of the spill: the file written from spilled planes is the
// file written from the reports' own planes, byte for byte, clamps counted alike, the same read-back;
// the spill takes the planes out of the reports and leaves no file in its folder. All three ways it holds
// them: every report in its file, the first in memory and the rest in the file, every one in memory.
void spill_writes_the_in_memory_files_bytes(std::size_t memory_bytes) {
  SCOPED_TRACE("memory_bytes = " + std::to_string(memory_bytes));
  TempDir dir;
  std::vector<fit::FitReport> reports{make_report(3, 5, 1.0, 2), make_report(5, 5, 7.0, 4), make_report(2, 5, 3.0, 1)};
  reports[1].waterfall.planes[1][3] = std::numeric_limits<float>::infinity();
  reports[1].waterfall.planes[2][0] = std::numeric_limits<float>::quiet_NaN();
  reports[1].waterfall.history[2][0] = 1e300;
  reports[1].waterfall.planes[0][4 * 5 + 1] = -std::numeric_limits<float>::infinity();  // last row: repeated
  reports[2].chain = make_chain(7, 5);  // taller than every waterfall: it sets the file's height
  const std::vector<fit::FitReport> kept = reports;
  auto nodes = [](const std::vector<fit::FitReport>& r, const std::vector<SpilledPlanes>* sp) {
    std::vector<NodeDiagnostics> nd;
    const char* names[] = {"A", "B", "Rope"};
    for (std::size_t i = 0; i < r.size(); ++i)
      nd.push_back({names[i], static_cast<int>(i), &r[i], i == 2 ? "rope" : "spring", "ok", sp ? &(*sp)[i] : nullptr});
    return nd;
  };
  std::vector<LayerLosses> memory_layers, spill_layers;
  const std::string memory = (dir / "memory.exr").string(), spilled = (dir / "out" / "spilled.exr").string();
  write_loss_exr(memory, make_header(), nodes(kept, nullptr), &memory_layers);

  fs::create_directories(dir / "out");
  {
    PlaneSpill spill((dir / "out").string(), memory_bytes);
    std::vector<SpilledPlanes> sp;
    for (fit::FitReport& r : reports) sp.push_back(spill.add(r));
    for (const fit::FitReport& r : reports) {
      EXPECT_TRUE(r.waterfall.planes.empty());
      EXPECT_TRUE(r.chain.planes.empty());
      EXPECT_EQ(r.waterfall.history, kept[&r - reports.data()].waterfall.history);  // the rest stays
    }
    // float32 per waterfall value and chain value: (3 + 5 + 2) rows x 4 terms x 5 + 7 x 3 x 5.
    EXPECT_EQ(spill.size(), sizeof(float) * (10 * 4 * 5 + 7 * 3 * 5));
    EXPECT_EQ(sp[1].row_clamps, (std::vector<int>{2, 0, 0, 0, 1}));  // [1][3] and [2][0] are in row 0
    EXPECT_EQ(sp[2].chain_clamps, 1);
    EXPECT_EQ(spill.has_file(), memory_bytes < kSpillMemoryBytes);
    EXPECT_TRUE(folder_entries(dir / "out").empty());  // unlinked at once: nothing to leave behind
    write_loss_exr(spilled, make_header(), nodes(reports, &sp), &spill_layers);
  }
  EXPECT_EQ(folder_entries(dir / "out"), std::vector<std::string>{"spilled.exr"});
  EXPECT_EQ(read_file(spilled), read_file(memory));
  // B: row 0's two, row 2's history value, row 4's one (its part's last row); Rope's chain's one.
  EXPECT_EQ(read_loss_exr(spilled).clamped, 2 + 1 + 1 + 1);
  ASSERT_EQ(spill_layers.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) {
    ASSERT_EQ(spill_layers[i].terms.size(), memory_layers[i].terms.size());
    for (std::size_t t = 0; t < spill_layers[i].terms.size(); ++t) {
      EXPECT_EQ(spill_layers[i].terms[t].waterfall, memory_layers[i].terms[t].waterfall);
      EXPECT_EQ(spill_layers[i].terms[t].history, memory_layers[i].terms[t].history);
    }
    ASSERT_EQ(spill_layers[i].chain_terms.size(), memory_layers[i].chain_terms.size());
    for (std::size_t t = 0; t < spill_layers[i].chain_terms.size(); ++t)
      EXPECT_EQ(spill_layers[i].chain_terms[t].waterfall, memory_layers[i].chain_terms[t].waterfall);
  }
}

TEST(PlaneSpill, SpilledWaterfallsWriteTheInMemoryFilesBytes) {
  const std::size_t first_report = sizeof(float) * 3 * 4 * 5;  // 3 rows x 4 terms x 5 columns
  for (const std::size_t memory_bytes : {std::size_t{0}, first_report, kSpillMemoryBytes})
    spill_writes_the_in_memory_files_bytes(memory_bytes);
}

// Past its memory the spill needs its file: a folder it cannot create it in is the folder's I/O error.
TEST(PlaneSpill, UnwritableFolderIsAnIoErrorNamingIt) {
  fit::FitReport r = make_report(2, 3, 1.0, 1);
  PlaneSpill in_memory("/nonexistent-folder/x");
  EXPECT_EQ(in_memory.add(r).offset, 0u);  // 96 bytes: held in memory, no file needed
  EXPECT_FALSE(in_memory.has_file());
  r = make_report(2, 3, 1.0, 1);
  EXPECT_NE(test::error_message([&] { PlaneSpill("/nonexistent-folder/x", 0).add(r); }, Exit::io).find("/nonexistent-folder/x"),
            std::string::npos);
}

// A diagnostics file re-saved by OpenEXR's C++ library (another writer) with another compression reads
// back as the original does: the reader takes whatever OpenEXR decodes.
TEST(LossExr, ReSavedWithAnotherCompressionReadsTheSame) {
  TempDir dir;
  std::vector<fit::FitReport> reports{make_report(12, 7, 1.0, 2), make_report(3, 7, 5.0, 4)};
  reports[1].chain = make_chain(18, 7);  // 18 rows: a ZIP part's two chunks, the second of 2 rows
  const std::string path = (dir / "loss.exr").string();
  write_loss_exr(path, make_header(), {{"A", 0, &reports[0], "spring", "ok"}, {"Rope", 1, &reports[1], "rope", "ok"}});
  const std::vector<LayerLosses> original = read_loss_layers(path);
  for (const Imf::Compression c : {Imf::NO_COMPRESSION, Imf::ZIPS_COMPRESSION, Imf::PIZ_COMPRESSION, Imf::RLE_COMPRESSION}) {
    SCOPED_TRACE(static_cast<int>(c));
    const std::string copy = (dir / ("copy" + std::to_string(static_cast<int>(c)) + ".exr")).string();
    {
      Imf::MultiPartInputFile src(path.c_str());
      std::vector<Imf::Header> headers;
      for (int p = 0; p < src.parts(); ++p) {
        headers.push_back(src.header(p));
        headers.back().compression() = c;
      }
      Imf::MultiPartOutputFile dst(copy.c_str(), headers.data(), static_cast<int>(headers.size()));
      for (int p = 0; p < src.parts(); ++p) {
        const Imath::Box2i dw = headers[static_cast<std::size_t>(p)].dataWindow();
        const std::size_t w = static_cast<std::size_t>(dw.max.x - dw.min.x + 1), rows = static_cast<std::size_t>(dw.max.y - dw.min.y + 1);
        std::vector<std::vector<float>> pixels;
        Imf::FrameBuffer fb;
        for (auto it = headers[static_cast<std::size_t>(p)].channels().begin(); it != headers[static_cast<std::size_t>(p)].channels().end(); ++it) {
          pixels.emplace_back(w * rows);
          fb.insert(it.name(), Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(pixels.back().data()), sizeof(float), w * sizeof(float)));
        }
        Imf::InputPart in(src, p);
        in.setFrameBuffer(fb);
        in.readPixels(dw.min.y, dw.max.y);
        Imf::OutputPart out(dst, p);
        out.setFrameBuffer(fb);
        out.writePixels(static_cast<int>(rows));
      }
    }
    const std::vector<LayerLosses> again = read_loss_layers(copy);
    ASSERT_EQ(again.size(), original.size());
    for (std::size_t i = 0; i < again.size(); ++i) {
      ASSERT_EQ(again[i].terms.size(), original[i].terms.size());
      for (std::size_t t = 0; t < again[i].terms.size(); ++t) {
        EXPECT_EQ(again[i].terms[t].waterfall, original[i].terms[t].waterfall) << i << " " << t;
        EXPECT_EQ(again[i].terms[t].history, original[i].terms[t].history) << i << " " << t;
      }
      ASSERT_EQ(again[i].chain_terms.size(), original[i].chain_terms.size());
      for (std::size_t t = 0; t < again[i].chain_terms.size(); ++t)
        EXPECT_EQ(again[i].chain_terms[t].waterfall, original[i].chain_terms[t].waterfall) << i << " " << t;
    }
  }
}

// The layout of older bakes, one part of every unit's channels "<L>.<term>", "<L>_history.<term>",
// "<L>_tu.<term>" and header attributes "pinnbake.<L>.<what>", written here with OpenEXR's C++ library
// as pinnbake wrote it (16-row ZIP chunks; a spring layer of 3 rows and a rope layer of 2 waterfall rows
// and 4 chain rows in a 4-row window): diag, --png and the page still read it.
TEST(LossExr, OlderSinglePartLayoutIsStillRead) {
  TempDir dir;
  const std::string path = (dir / "old.loss.exr").string();
  const int w = 3, h = 4;
  const fit::FitReport a = make_report(3, w, 1.0, 1), b = make_report(2, w, 5.0, 2);
  const fit::ChainMap chain = make_chain(4, w);
  std::map<std::string, std::vector<float>> planes;  // channel -> h x w
  for (const auto& [layer, r] : {std::pair{std::string("Arm"), &a}, std::pair{std::string("Rope"), &b}})
    for (int t = 0; t < 4; ++t) {
      std::vector<float>& p = planes[layer + "." + kTerms[t]];
      std::vector<float>& q = planes[layer + "_history." + kTerms[t]];
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
          p.push_back(expected_term(*r, t, y, x));
          q.push_back(expected_history(*r, t, y));
        }
    }
  for (int t = 0; t < 3; ++t)
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        planes["Rope_tu." + chain.terms[static_cast<std::size_t>(t)]].push_back(
            std::min(static_cast<float>(chain.planes[static_cast<std::size_t>(t)][static_cast<std::size_t>(y * w + x)]), FLT_MAX));
  {
    Imf::Header hd(w, h);
    hd.compression() = Imf::ZIP_COMPRESSION;
    hd.insert("pinnbakeVersion", Imf::StringAttribute("0.0.9"));
    hd.insert("pinnbakeModel", Imf::StringAttribute("spring,rope"));
    hd.insert("pinnbakeMode", Imf::StringAttribute("soft"));
    hd.insert("pinnbakeSeed", Imf::StringAttribute("42"));
    hd.insert("pinnbakeInput", Imf::StringAttribute("old.gltf"));
    hd.insert("pinnbakeNodes", Imf::StringVectorAttribute({"Arm=2:Arm.L", "Rope=5:Rope top"}));
    hd.insert("pinnbakeClamped", Imf::IntAttribute(1));
    for (const auto& [layer, r] : {std::pair{std::string("Arm"), &a}, std::pair{std::string("Rope"), &b}}) {
      hd.insert("pinnbake." + layer + ".iterations",
                Imf::FloatVectorAttribute(std::vector<float>(r->waterfall.iterations.begin(), r->waterfall.iterations.end())));
      hd.insert("pinnbake." + layer + ".times", Imf::FloatVectorAttribute({0.0f, 0.1f, 0.2f}));
      hd.insert("pinnbake." + layer + ".params", Imf::StringAttribute("k=4"));
      hd.insert("pinnbake." + layer + ".counts", Imf::StringAttribute("adam=1 lbfgs=2 evals=3"));
      hd.insert("pinnbake." + layer + ".model", Imf::StringAttribute(layer == "Arm" ? "spring" : "rope"));
      hd.insert("pinnbake." + layer + ".status", Imf::StringAttribute("ok"));
    }
    hd.insert("pinnbake.Rope.u", Imf::FloatVectorAttribute({0.0f, 0.25f, 0.5f, 1.0f}));
    Imf::FrameBuffer fb;
    for (auto& [name, p] : planes) {
      hd.channels().insert(name, Imf::Channel(Imf::FLOAT));
      fb.insert(name, Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(p.data()), sizeof(float), w * sizeof(float)));
    }
    Imf::OutputFile f(path.c_str(), hd);
    f.setFrameBuffer(fb);
    f.writePixels(h);
  }
  const ExrSummary s = read_loss_exr(path);
  EXPECT_EQ(s.header.version, "0.0.9");
  EXPECT_EQ(s.header.model, "spring,rope");
  EXPECT_EQ(s.header.mode, "soft");
  EXPECT_EQ(s.header.seed, 42u);
  EXPECT_EQ(s.header.input, "old.gltf");
  EXPECT_EQ(s.clamped, 1);
  EXPECT_EQ(s.width, w);
  EXPECT_EQ(s.height, h);
  ASSERT_EQ(s.nodes.size(), 2u);
  EXPECT_EQ(s.nodes[0].layer, "Arm");
  EXPECT_EQ(s.nodes[0].name, "Arm.L");
  EXPECT_EQ(s.nodes[0].node, 2);
  EXPECT_EQ(s.nodes[0].rows, 3);
  EXPECT_EQ(s.nodes[0].counts, "adam=1 lbfgs=2 evals=3");
  EXPECT_EQ(s.nodes[1].model, "rope");
  EXPECT_EQ(s.nodes[0].final_loss.get("momentum"), static_cast<float>(1.0 + 2));  // its own last row, 2
  EXPECT_NEAR(s.nodes[0].worst_total, 101.0, 1e-5);
  EXPECT_NEAR(s.nodes[0].worst_time, 0.1, 1e-6);
  EXPECT_TRUE(s.nodes[0].chain.empty());
  ASSERT_EQ(s.nodes[1].chain.size(), 3u);
  EXPECT_EQ(s.nodes[1].chain[0].term, "constitutive");
  EXPECT_EQ(s.nodes[1].chain[0].value, FLT_MAX);  // the 1e300 of make_chain, clamped
  EXPECT_EQ(s.nodes[1].u, (std::vector<double>{0, 0.25, 0.5, 1}));
  const std::vector<LayerLosses> layers = read_loss_layers(path);
  ASSERT_EQ(layers.size(), 2u);
  const int term_of[4] = {1, 2, 0, 3};  // sorted order into kTerms
  for (std::size_t li = 0; li < 2; ++li) {
    const fit::FitReport& r = li == 0 ? a : b;
    const LayerLosses& l = layers[li];
    ASSERT_EQ(l.terms.size(), 4u);
    for (std::size_t t = 0; t < 4; ++t) {
      ASSERT_EQ(l.terms[t].waterfall.size(), static_cast<std::size_t>(r.waterfall.rows() * w));
      for (int y = 0; y < r.waterfall.rows(); ++y) {
        EXPECT_EQ(l.terms[t].history[static_cast<std::size_t>(y)], expected_history(r, term_of[t], y));
        for (int x = 0; x < w; ++x) EXPECT_EQ(l.terms[t].waterfall[static_cast<std::size_t>(y * w + x)], expected_term(r, term_of[t], y, x));
      }
    }
  }
  ASSERT_EQ(layers[1].chain_terms.size(), 3u);
  EXPECT_EQ(layers[1].chain_terms[2].name, "momentum");
  EXPECT_EQ(layers[1].chain_terms[2].waterfall, planes["Rope_tu.momentum"]);
}

// exrheader, Debian's openexr tool (OpenEXR's C++ library), lists every unit's part with its name and
// channels.
TEST(LossExr, ExrheaderListsEveryPartAndItsChannels) {
  PINNBAKE_SKIP_UNLESS(test::run("command -v exrheader").exit_code == 0, "exrheader missing: install Debian's openexr (cmake/setup.sh)");
  TempDir dir;
  const std::string path = (dir / "loss.exr").string();
  fit::FitReport a = make_report(3, 5, 1.0, 2), b = make_report(2, 5, 2.0, 1);
  b.chain = make_chain(4, 5);
  write_loss_exr(path, make_header(), {{"Arm.L", 3, &a, "spring", "ok"}, {"Rope", 7, &b, "rope", "ok"}});
  const test::RunResult r = test::run("exrheader " + test::quote(path));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("part 0:"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("part 1:"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("part 2:"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("name (type string): \"Arm_L\""), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("name (type string): \"Rope\""), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("tu.constitutive, 32-bit floating-point"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("history.total, 32-bit floating-point"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("pinnbakeUnits (type int): 2"), std::string::npos) << r.out;
}

}  // namespace
}  // namespace pinnbake::diag
