#include "bake/bake.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <set>

#include "core/fs.h"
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
  o.cli_settings = {{"lbfgs-iterations", 3}, {"convergence", 0}};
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

}  // namespace
}  // namespace pinnbake::bake
