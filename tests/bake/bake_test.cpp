#include "bake/bake.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <set>

#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "diag/exr.h"
#include "gltf/extract.h"
#include "gltf/synthetic.h"
#include "test_util.h"

namespace pinnbake::bake {
namespace {

namespace fs = std::filesystem;

BakeOptions quick(const std::string& in, const std::string& out) {
  BakeOptions o;
  o.inputs = {in};
  o.output = out;
  o.jobs = 2;
  return o;
}

// Regression: the README's demo command writes into out/, which does not exist on a fresh clone.
TEST(Bake, CreatesTheOutputFolder) {
  test::TempDir dir;
  BakeOptions o = quick(test::testdata("spring_cubic.glb").string(), (dir / "out" / "sub" / "x.glb").string());
  o.cli_settings = {{"method", "resample"}};
  EXPECT_EQ(bake_all(o).exit, Exit::ok);
  EXPECT_TRUE(fs::exists(dir / "out" / "sub" / "x.glb"));
  EXPECT_TRUE(fs::exists(dir / "out" / "sub" / "x.report.json"));
}

TEST(Bake, ShardsCoverEveryInputExactlyOnce) {
  const std::vector<std::string> inputs = {"e.glb", "a.gltf", "d.gltf", "b.glb", "c.gltf"};
  for (int n = 1; n <= 6; ++n) {
    std::multiset<std::string> seen;
    for (int i = 0; i < n; ++i)
      for (const std::string& s : shard_inputs(inputs, {i, n})) seen.insert(s);
    EXPECT_EQ(seen, std::multiset<std::string>(inputs.begin(), inputs.end())) << n;
  }
  // Deterministic whatever order the inputs come in.
  EXPECT_EQ(shard_inputs(inputs, {1, 2}), shard_inputs({"c.gltf", "b.glb", "a.gltf", "e.glb", "d.gltf"}, {1, 2}));
}

TEST(Bake, FallBackKeepsTheOriginalCurveBitForBit) {
  test::TempDir dir;
  const std::string in = test::testdata("spring_keys5.gltf").string();
  BakeOptions o = quick(in, (dir / "out.glb").string());
  o.cli_settings = {{"stiffness", 1e12}, {"learn-stiffness", false}, {"lbfgs-iterations", 5}};
  o.strict = true;
  const RunSummary s = bake_all(o);
  EXPECT_EQ(s.exit, Exit::strict);
  ASSERT_EQ(s.files.size(), 1u);
  ASSERT_EQ(s.files[0].nodes.size(), 1u);
  EXPECT_EQ(s.files[0].nodes[0].status, NodeStatus::fell_back);
  const auto before = gltf::extract_tracks(gltf::load(in));
  const auto after = gltf::extract_tracks(gltf::load((dir / "out.glb").string()));
  ASSERT_EQ(after.size(), before.size());
  EXPECT_EQ(after[0].times, before[0].times);
  EXPECT_EQ(after[0].values, before[0].values);
  EXPECT_EQ(after[0].interpolation, before[0].interpolation);
  EXPECT_TRUE(fs::exists(dir / "out.report.json"));
}

// Regression: fits stopped at the L-BFGS cap reported "ok".
TEST(Bake, AFitStoppedAtItsIterationCapIsCappedWrittenAndPassesStrict) {
  test::TempDir dir;
  BakeOptions o = quick(test::testdata("spring_keys5.gltf").string(), (dir / "out.glb").string());
  o.cli_settings = {{"optimizer", "lbfgs"}, {"lbfgs-iterations", 3}, {"convergence", 0}};
  o.strict = true;
  const RunSummary s = bake_all(o);
  EXPECT_EQ(s.exit, Exit::ok);
  ASSERT_EQ(s.files.size(), 1u);
  ASSERT_EQ(s.files[0].nodes.size(), 1u);
  const NodeResult& n = s.files[0].nodes[0];
  EXPECT_EQ(n.status, NodeStatus::capped);
  EXPECT_EQ(n.fit.report.lbfgs_iterations, 3);
  EXPECT_TRUE(n.fit.report.capped);
  EXPECT_GT(n.samples, n.keys);  // written as baked, not kept
}

TEST(Bake, RefusesToOverwriteItsInputAndLeavesOutputsAlone) {
  test::TempDir dir;
  fs::copy(test::testdata("spring_cubic.glb"), dir / "x.glb");
  const std::string before = read_file((dir / "x.glb").string());
  const std::string x = (dir / "x.glb").string();
  EXPECT_NE(test::error_message([&] { bake_all(quick(x, x)); }, Exit::usage).find("would overwrite the input"),
            std::string::npos);
  EXPECT_EQ(read_file(x), before);
  EXPECT_NE(test::error_message([&] { bake_all(quick(x, (dir / "y.fbx").string())); }, Exit::usage).find(".glb or .gltf"),
            std::string::npos);
}

TEST(Bake, ABadInputInABatchIsRecordedAndTheOthersAreBaked) {
  test::TempDir dir;
  test::write_bytes(dir / "broken.gltf", "{ not json");
  BakeOptions o;
  o.inputs = {(dir / "broken.gltf").string(), test::testdata("spring_cubic.glb").string()};
  o.output = (dir / "out").string();
  o.no_diagnostics = true;
  const RunSummary s = bake_all(o);
  EXPECT_EQ(s.exit, Exit::bad_input);
  ASSERT_EQ(s.files.size(), 2u);
  // Inputs are baked in sorted order (for sharding), which depends on where the temp dir and the
  // checkout are: find each by name.
  const bool broken_first = s.files[0].input == o.inputs[0];
  const FileResult& broken = s.files[broken_first ? 0 : 1];
  const FileResult& good = s.files[broken_first ? 1 : 0];
  EXPECT_EQ(broken.error, Exit::bad_input);
  EXPECT_NE(broken.error_message.find("broken.gltf"), std::string::npos);
  EXPECT_FALSE(fs::exists(dir / "out" / "broken.gltf"));
  EXPECT_EQ(good.error, Exit::ok);
  EXPECT_TRUE(fs::exists(dir / "out" / "spring_cubic.glb"));
  EXPECT_TRUE(fs::exists(dir / "out" / "spring_cubic.report.json"));
}

// One node "N" with a LINEAR translation track over `times` / `values` (3 per key), as a .gltf with an
// embedded buffer.
fs::path one_track(const fs::path& file, const std::vector<float>& times, const std::vector<float>& values,
                   const nlohmann::json& extras = nullptr) {
  test::Gltf g;
  nlohmann::json node = {{"name", "N"}};
  if (!extras.is_null()) node["extras"] = {{"pinnbake", extras}};
  const int n = g.node(node);
  const int in = g.times(times);
  const int out = g.accessor(g.view_of(values), test::FLOAT, "VEC3", values.size() / 3);
  g.animate(n, "translation", in, out);
  g.write_embedded(file);
  return file;
}

// Regression: a clip whose last key is at 10,000 s took 1.77 GB; a pipeline must be able to bound
// each file's samples. Linear output is counted before any fit.
TEST(Bake, SampleBudgetsAreCheckedBeforeFitting) {
  test::TempDir dir;
  const std::string in = one_track(dir / "long.gltf", {0, 5000, 10000}, {0, 0, 0, 1, 0, 0, 0, 0, 0}).string();
  BakeOptions o = quick(in, (dir / "out.glb").string());
  o.limits.max_samples = 100000;  // 60 fps over 10,000 s is 600,001 samples
  EXPECT_EQ(test::error_message([&] { bake_file(in, o.output, o, Config{}); }, Exit::bad_input),
            in + ": animations[0].channels[0]: nodes[0] 'N': 600004 samples at --fps 60 exceed --max-samples 100000");
  o.limits.max_samples = 1000000;
  o.limits.max_file_samples = 500000;
  EXPECT_EQ(test::error_message([&] { bake_file(in, o.output, o, Config{}); }, Exit::bad_input),
            in + ": 600004 output samples exceed --max-file-samples 500000");
  EXPECT_FALSE(fs::exists(dir / "out.glb"));
  // Within the budgets it bakes (resampled: the point here is the sampling, not the fit).
  o.limits.max_file_samples = 1000000;
  o.cli_settings = {{"method", "resample"}};
  const FileResult r = bake_file(in, o.output, o, Config{});
  ASSERT_EQ(r.nodes.size(), 1u);
  EXPECT_EQ(r.nodes[0].samples, 600001);
}

// The chains' limits reach the rope fit from the run's CostLimits (bake/rope.cpp checks them).
TEST(Bake, ChainLimitsComeFromTheRun) {
  test::TempDir dir;
  const std::string in = test::testdata("rope_chain.gltf").string();
  BakeOptions o = quick(in, (dir / "out.glb").string());
  o.cli_settings = {{"method", "rope"}};
  o.limits.max_chain_seconds = 1.5;
  EXPECT_EQ(test::error_message([&] { bake_file(in, o.output, o, Config{}); }, Exit::bad_input),
            in + ": nodes[1] 'RopeTop': a chain over 2 s exceeds --max-chain-seconds 1.5");
  o.limits = CostLimits{};
  o.limits.max_rope_windows = 3;
  EXPECT_EQ(test::error_message([&] { bake_file(in, o.output, o, Config{}); }, Exit::bad_input),
            in + ": nodes[1] 'RopeTop': 8 windows of --rope-window 0.25 s exceed --max-rope-windows 3");
  EXPECT_FALSE(fs::exists(dir / "out.glb"));
}

// Regression: 1e-12 from node extras wrote 49,153 keys for a 4-key track and said ok.
TEST(Bake, UnreachableCubicToleranceIsToleranceNotMetWithItsDeviation) {
  test::TempDir dir;
  const std::string in = one_track(dir / "t.gltf", {0, 1, 2, 3}, {0, 0, 0, 1, 2, 0, 0, 1, 0, 2, 0, 1},
                                   {{"output", "cubic"}, {"tolerance", 1e-12}, {"method", "resample"}})
                             .string();
  BakeOptions o = quick(in, (dir / "out.glb").string());
  o.limits.max_samples = 64;
  const FileResult r = bake_file(in, o.output, o, Config{});
  ASSERT_EQ(r.nodes.size(), 1u);
  EXPECT_EQ(r.nodes[0].status, NodeStatus::tolerance_not_met);
  EXPECT_STREQ(to_string(r.nodes[0].status), "tolerance-not-met");
  EXPECT_LE(r.nodes[0].samples, 64);
  EXPECT_GT(r.nodes[0].max_cubic_deviation, 1e-12);
  o.strict = true;
  EXPECT_EQ(bake_all(o).exit, Exit::strict);
}

// Regression: finite keys near FLT_MAX exited 2 "not a finite float32 number" because
// the fitted curve overshot float32; the file is fine, the track falls back.
TEST(Bake, ACurveBeyondFloat32FallsBackAndTheFileIsWritten) {
  test::TempDir dir;
  const float big = 3.0e38f;
  const std::string in =
      one_track(dir / "big.gltf", {0, 1, 2, 3}, {0, 0, 0, big, big, big, -big, -big, -big, big, 0, 0}).string();
  BakeOptions o = quick(in, (dir / "out.glb").string());
  const RunSummary s = bake_all(o);
  ASSERT_EQ(s.files.size(), 1u);
  EXPECT_EQ(s.exit, Exit::ok) << s.files[0].error_message;
  ASSERT_EQ(s.files[0].nodes.size(), 1u);
  EXPECT_EQ(s.files[0].nodes[0].status, NodeStatus::fell_back);
  const auto before = gltf::extract_tracks(gltf::load(in));
  const auto after = gltf::extract_tracks(gltf::load((dir / "out.glb").string()));
  EXPECT_EQ(after[0].values, before[0].values);
}

// Regression: `-o X.GLB` was refused; the extension's case does not matter.
TEST(Bake, UpperCaseOutputExtensionIsAGlb) {
  test::TempDir dir;
  BakeOptions o = quick(test::testdata("spring_cubic.glb").string(), (dir / "X.GLB").string());
  o.cli_settings = {{"method", "resample"}};
  EXPECT_EQ(bake_all(o).exit, Exit::ok);
  EXPECT_EQ(read_file((dir / "X.GLB").string()).substr(0, 4), "glTF");
  EXPECT_TRUE(fs::exists(dir / "X.report.json"));
}

// Regression: two inputs in one folder that both reference checker.png (different images)
// ended up sharing the second input's image. The second is refused (exit 3) naming both.
TEST(Bake, BatchInputsNeverOverwriteEachOthersResources) {
  test::TempDir dir;
  std::vector<std::string> inputs;
  for (const char* sub : {"a", "b"}) {
    fs::create_directories(dir / sub);
    fs::copy_file(test::testdata("passthrough.gltf"), dir / sub / (std::string(sub) + ".gltf"));
    fs::copy_file(test::testdata("passthrough.bin"), dir / sub / "passthrough.bin");
    test::write_bytes(dir / sub / "checker.png", std::string("image of ") + sub);
    inputs.push_back((dir / sub / (std::string(sub) + ".gltf")).string());
  }
  BakeOptions o = quick(inputs[0], (dir / "out").string() + "/");
  o.inputs = inputs;
  o.cli_settings = {{"method", "resample"}};
  const RunSummary s = bake_all(o);
  EXPECT_EQ(s.exit, Exit::io);
  ASSERT_EQ(s.files.size(), 2u);
  EXPECT_EQ(s.files[0].error, Exit::ok);
  EXPECT_EQ(s.files[1].error, Exit::io);
  EXPECT_NE(s.files[1].error_message.find(inputs[0]), std::string::npos) << s.files[1].error_message;
  EXPECT_NE(s.files[1].error_message.find(inputs[1]), std::string::npos) << s.files[1].error_message;
  EXPECT_EQ(read_file((dir / "out" / "checker.png").string()), "image of a");
}

// Hidden files (a leaked temporary or spill) anywhere below dir.
std::vector<std::string> hidden_entries(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.path().filename().string().front() == '.') names.push_back(e.path().string());
  return names;
}

// Scale: a bake holds no waterfall planes once a fit is done (they wait in the spill file,
// which has no name in any folder, so nothing can outlive the bake), and the reports keep the rest.
TEST(Bake, FitsHandTheirWaterfallsToASpillThatNeverShowsInAFolder) {
  test::TempDir dir;
  fs::create_directories(dir / "out");
  BakeOptions o = quick(test::testdata("chain.gltf").string(), (dir / "out" / "x.glb").string());
  o.cli_settings = {{"lbfgs-iterations", 20}};
  std::vector<std::string> seen;  // hidden files in the output folder while fits finish
  const RunSummary s = bake_all(o, [&](int, int, const std::string&) {
    for (const std::string& h : hidden_entries(dir.path)) seen.push_back(h);
  });
  ASSERT_EQ(s.exit, Exit::ok);
  EXPECT_EQ(seen, std::vector<std::string>{});
  EXPECT_EQ(hidden_entries(dir.path), std::vector<std::string>{});
  const FileResult& f = s.files.at(0);
  int fitted = 0;
  for (const NodeResult& n : f.nodes) {
    if (!n.fit.fitted()) continue;
    ++fitted;
    EXPECT_GT(n.fit.report.waterfall.rows(), 0);
    EXPECT_TRUE(n.fit.report.waterfall.planes.empty()) << n.name;  // spilled, not held per node
    EXPECT_EQ(n.spilled.spill, nullptr);  // the spill is gone with its file
    EXPECT_FALSE(n.layer.empty());
  }
  EXPECT_GT(fitted, 1);
  // The EXR has every fitted node's layer with its own rows (read through OpenEXR).
  const std::vector<diag::LayerLosses> layers = diag::read_loss_layers(f.diagnostics);
  ASSERT_EQ(layers.size(), static_cast<size_t>(fitted));
  for (const diag::LayerLosses& l : layers) {
    ASSERT_FALSE(l.terms.empty());
    EXPECT_EQ(l.terms[0].waterfall.size(), static_cast<size_t>(l.rows) * static_cast<size_t>(l.columns));
  }
}

// Without an EXR nothing reads the training waterfall: the fits record none, and what they bake is the
// same, byte for byte, with the same iterations and stops.
TEST(Bake, WithoutDiagnosticsTheFitsRecordNoWaterfallAndBakeTheSameBytes) {
  test::TempDir dir;
  const std::string in = test::testdata("demo.gltf").string();
  const BakeOptions with = quick(in, (dir / "with.glb").string());
  BakeOptions without = quick(in, (dir / "without.glb").string());
  without.no_diagnostics = true;
  const RunSummary a = bake_all(with), b = bake_all(without);
  ASSERT_EQ(a.exit, Exit::ok);
  ASSERT_EQ(b.exit, Exit::ok);
  EXPECT_EQ(read_file(with.output), read_file(without.output));
  const std::vector<NodeResult>& na = a.files.at(0).nodes;
  const std::vector<NodeResult>& nb = b.files.at(0).nodes;
  ASSERT_EQ(na.size(), nb.size());
  int trained = 0;
  for (std::size_t i = 0; i < na.size(); ++i) {
    const fit::FitReport& ra = na[i].fit.report;
    const fit::FitReport& rb = nb[i].fit.report;
    EXPECT_EQ(rb.waterfall.rows(), 0) << na[i].name;
    EXPECT_EQ(ra.varpro_iterations + ra.lbfgs_iterations + ra.lm_iterations, rb.varpro_iterations + rb.lbfgs_iterations + rb.lm_iterations)
        << na[i].name;
    EXPECT_EQ(ra.stop, rb.stop) << na[i].name;
    if (ra.waterfall.rows() > 0) ++trained;
  }
  EXPECT_GT(trained, 0);  // the demo trains: the comparison covers the recording
}

// The EXR cannot be renamed into place (its path is a folder): an I/O error, and neither the spill nor
// the EXR's temporary is left behind.
TEST(Bake, AFailedDiagnosticsWriteLeavesNoSpillOrTemporary) {
  test::TempDir dir;
  fs::create_directories(dir / "out" / "taken.exr");
  BakeOptions o = quick(test::testdata("chain.gltf").string(), (dir / "out" / "x.glb").string());
  o.cli_settings = {{"lbfgs-iterations", 20}};
  o.diagnostics = (dir / "out" / "taken.exr").string();
  const RunSummary s = bake_all(o);
  EXPECT_EQ(s.exit, Exit::io);
  EXPECT_NE(s.files.at(0).error_message.find("taken.exr"), std::string::npos) << s.files.at(0).error_message;
  EXPECT_EQ(hidden_entries(dir.path), std::vector<std::string>{});
}

// The fuzzer's entry bakes exactly what a file bake writes.
TEST(Bake, InMemoryBakeIsTheFileBake) {
  test::TempDir dir;
  const std::string in = test::testdata("spring_cubic.glb").string();
  BakeOptions o = quick(in, (dir / "out.glb").string());
  o.cli_settings = {{"method", "resample"}};
  o.no_diagnostics = true;
  ASSERT_EQ(bake_all(o).exit, Exit::ok);
  EXPECT_EQ(bake_memory(read_file(in), "mem.glb", o), read_file((dir / "out.glb").string()));
}

}  // namespace
}  // namespace pinnbake::bake
