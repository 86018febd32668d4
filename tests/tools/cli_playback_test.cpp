// Baked files played by an independent player: three.js (GLTFLoader + AnimationMixer, run in Node by
// tests/js/playback.mjs) must put every node where the glTF spec evaluation (gltf::evaluate) of the same
// file says (the still ones at their own transform), within float32 precision. Covers LINEAR and
// CUBICSPLINE output, .glb and .gltf with a sibling .bin, clips that start after 0, rotation / scale /
// weights channels, and STEP probed exactly at and just before its key times.
#include <gtest/gtest.h>

#include "cli_util.h"

namespace pinnbake::test::cli {
namespace {

// three keeps keys and results in Float32Arrays: 1e-5 relative to the value (at least 1 scene unit)
// leaves room for a few float32 roundings (6e-8 each) of the interpolation.
constexpr double kPlaybackRel = 1e-5;

// Plays `file` with three and compares every track of it with the spec evaluation at the same times, and
// every node's other paths with its own transform.
void expect_three_matches_spec(const fs::path& file) {
  const Loaded l = load(file);
  ASSERT_FALSE(l.tracks.empty());
  const std::vector<double> times = playback_times(l.tracks);
  const Playback p = play(file, times);
  ASSERT_EQ(p.times.size(), times.size());
  int compared = 0;
  double worst = 0;
  for (const gltf::Track& t : l.tracks) {
    SCOPED_TRACE(file.filename().string() + " " + t.where() + " " + gltf::to_string(t.path));
    const std::string key = std::to_string(t.node);
    ASSERT_TRUE(p.nodes.contains(key)) << "three has no object for node " << t.node;
    const nlohmann::json& got = p.nodes[key][gltf::to_string(t.path)];
    ASSERT_EQ(got.size(), times.size());
    for (size_t i = 0; i < times.size(); ++i) {
      const std::vector<double> want = gltf::evaluate(t, times[i]);
      std::vector<double> g = got[i].get<std::vector<double>>();
      ASSERT_EQ(g.size(), want.size()) << "t = " << times[i];
      double dot = 0, scale = 1;
      for (size_t k = 0; k < want.size(); ++k) dot += g[k] * want[k], scale = std::max(scale, std::abs(want[k]));
      if (t.path == gltf::Path::rotation && dot < 0)  // q and -q are the same rotation
        for (double& x : g) x = -x;
      const double d = distance(g, want);
      worst = std::max(worst, d / scale);
      EXPECT_LE(d, kPlaybackRel * scale) << "t = " << times[i];
      ++compared;
    }
  }
  // Every node and path no clip animates stays at the node's own transform.
  std::set<std::pair<int, gltf::Path>> animated;
  for (const gltf::Track& t : l.tracks) animated.emplace(t.node, t.path);
  int still = 0;
  SCOPED_TRACE(file.filename().string());
  for_each_still_sample(l, p.nodes, animated, [&](int, gltf::Path path, const std::vector<double>& got,
                                                  const std::vector<double>& want) {
    ASSERT_EQ(got.size(), want.size());
    const double d = playback_distance(path, got, want);
    worst = std::max(worst, d);
    EXPECT_LE(d, kPlaybackRel);
    ++still;
  });
  EXPECT_GT(compared, 0);
  std::printf("  observed %s: three.js vs spec, worst %.2e relative over %d samples, and %d of still paths\n",
              file.filename().string().c_str(), worst, compared, still);
}

class ThreePlayback : public ::testing::Test {
 protected:
  void SetUp() override {
    PINNBAKE_SKIP_UNLESS(have_node_tools(), "node or three.js missing in " << PINNBAKE_JS_DIR << ": no playback check");
  }
  TempDir tmp_;
};

// Observed: three and the spec evaluation agree to 2e-16 relative on translation (LINEAR and CUBICSPLINE)
// and to 4.6e-8 on the resampled rotations / scale / weights (three slerps in float32).
TEST_F(ThreePlayback, SpringLinearGlb) {
  const fs::path out = tmp_ / "demo.glb";
  const RunResult r = bake(quote(testdata("demo.gltf").string()) + " -o " + quote(out.string()));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  expect_three_matches_spec(out);
}

TEST_F(ThreePlayback, SpringCubicGltfWithBin) {
  const fs::path out = tmp_ / "keys5.gltf";
  const RunResult r = bake(quote(testdata("spring_keys5.gltf").string()) + " -o " + quote(out.string()) + " --output cubic");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  ASSERT_EQ(load(out).tracks.at(0).interpolation, gltf::Interpolation::cubic);
  expect_three_matches_spec(out);
}

TEST_F(ThreePlayback, TwoClipsStartingAtDifferentTimes) {
  const fs::path out = tmp_ / "multi.glb";
  const RunResult r = bake(quote(testdata("multi_anim.glb").string()) + " -o " + quote(out.string()) + " --method resample");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  expect_three_matches_spec(out);
}

TEST_F(ThreePlayback, EveryPathResampledWithTexturesPresent) {
  const fs::path out = tmp_ / "passthrough.glb";
  const RunResult r = bake(quote(testdata("passthrough.gltf").string()) + " -o " + quote(out.string()) +
                           " --method resample --paths all");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  expect_three_matches_spec(out);
}

TEST_F(ThreePlayback, UntouchedCubicRotationAndStepInputs) {
  // The inputs themselves: CUBICSPLINE rotation (passthrough Spinner2) and STEP translation.
  expect_three_matches_spec(testdata("passthrough.gltf"));
  expect_three_matches_spec(testdata("spring_step.gltf"));
}

// Probes this long before a key time must still see the previous key's STEP value (a 60 fps frame is 17 ms).
constexpr double kJustBefore = 1e-4;  // s

// The glTF spec's STEP interpolation (3.11, appendix C), independent of gltf::evaluate: from t_k up to, not
// including, t_{k+1} the value is key k's; before the first key the first, from the last key on the last.
std::vector<double> step_value(const gltf::Track& t, double time) {
  std::size_t k = 0;
  while (k + 1 < t.times.size() && t.times[k + 1] <= time) ++k;
  const auto c = static_cast<std::ptrdiff_t>(t.components);
  return {t.values.begin() + static_cast<std::ptrdiff_t>(k) * c, t.values.begin() + static_cast<std::ptrdiff_t>(k + 1) * c};
}

// Regression: playback was probed at T i / 37, which never lands on a key, so a STEP jump a frame
// early or late went unseen. three.js must jump exactly at every key time (float32 key times, passed
// exactly) and hold the previous value until then.
TEST_F(ThreePlayback, StepJumpsExactlyAtTheKeyTimes) {
  const fs::path in = testdata("spring_step.gltf"), kept = tmp_ / "kept.glb", baked = tmp_ / "baked.gltf";
  ASSERT_EQ(bake(quote(in.string()) + " -o " + quote(kept.string())).exit_code, 0);
  ASSERT_EQ(bake(quote(in.string()) + " -o " + quote(baked.string()) + " --step bake --method resample --fps 7").exit_code, 0);
  for (const fs::path& file : {in, kept, baked}) {
    SCOPED_TRACE(file.filename().string());
    const Loaded l = load(file);
    ASSERT_EQ(l.tracks.size(), 1u);
    const gltf::Track& t = l.tracks[0];
    ASSERT_EQ(t.interpolation, gltf::Interpolation::step);
    std::vector<double> times;
    for (double k : t.times) {
      if (k - kJustBefore >= 0) times.push_back(k - kJustBefore);
      times.push_back(k);
    }
    const Playback p = play(file, times);
    const nlohmann::json& got = p.nodes[std::to_string(t.node)]["translation"];
    ASSERT_EQ(got.size(), times.size());
    int jumps = 0;
    for (size_t i = 0; i < times.size(); ++i) {
      const std::vector<double> want = step_value(t, times[i]);
      double scale = 1;
      for (double x : want) scale = std::max(scale, std::abs(x));
      EXPECT_LE(distance(got[i].get<std::vector<double>>(), want), kPlaybackRel * scale) << "t = " << times[i];
      if (i > 0 && distance(want, step_value(t, times[i - 1])) > 0) ++jumps;
    }
    // Each key that changes the value (the resampled clip repeats values between the input's keys) was
    // probed on both sides of its jump.
    int changes = 0;
    for (int k = 1; k < t.key_count(); ++k) changes += step_value(t, t.times[k]) != step_value(t, t.times[k - 1]);
    EXPECT_GE(changes, 10);
    EXPECT_EQ(jumps, changes);
    std::printf("  observed %s: three.js STEP on both sides of %d key times\n", file.filename().string().c_str(), jumps);
  }
}

// three.js plays node `node`'s translation at `value` within 1e-6 of `extent` over [from, to].
void expect_three_holds(const fs::path& file, int node, double from, double to, const std::vector<double>& value,
                        double extent) {
  std::vector<double> times;
  for (int i = 0; i <= kPlaybackSamples; ++i) times.push_back(from + (to - from) * i / kPlaybackSamples);
  const Playback p = play(file, times);
  const std::string key = std::to_string(node);
  ASSERT_TRUE(p.nodes.contains(key)) << "three has no object for node " << node;
  const nlohmann::json& got = p.nodes[key]["translation"];
  ASSERT_EQ(got.size(), times.size());
  double worst = 0;
  for (size_t i = 0; i < times.size(); ++i) worst = std::max(worst, distance(got[i].get<std::vector<double>>(), value));
  EXPECT_LE(worst, 1e-6 * extent) << file << " node " << node << " over [" << from << ", " << to << "]";
  std::printf("  observed %s node %d: three.js hold off by %.2e\n", file.filename().string().c_str(), node, worst);
}

// Regression: holds must play as holds in a viewer, LINEAR and CUBICSPLINE output alike.
TEST_F(ThreePlayback, HoldsPlayAsHolds) {
  for (const char* output : {"linear", "cubic"}) {
    SCOPED_TRACE(output);
    const fs::path out = tmp_ / (std::string("holds_") + output + ".glb");
    const RunResult r = bake(quote(testdata("holds.gltf").string()) + " -o " + quote(out.string()) + " --output " + output);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const Loaded l = load(out);
    expect_three_holds(out, node_index(l, "Hold"), testdata::hold_first, testdata::hold_last,
                       {0, testdata::hold_y[testdata::hold_first], 0}, 1.0);
    expect_three_matches_spec(out);
  }
  PINNBAKE_SKIP_UNLESS(have_assets(), "no Khronos sample assets at " << assets_dir() << ": BoxAnimated not played");
  const fs::path in = assets_dir() / "BoxAnimated" / "BoxAnimated.gltf";
  PINNBAKE_SKIP_UNLESS(fs::exists(in), in << " missing");
  const fs::path out = tmp_ / "box.glb";
  const RunResult r = bake(quote(in.string()) + " -o " + quote(out.string()));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Loaded src = load(in);
  const gltf::Track* orig = find_track(src, 0, gltf::Path::translation);
  ASSERT_NE(orig, nullptr);
  const std::vector<double> held(orig->values.begin() + 3, orig->values.begin() + 6);
  expect_three_holds(out, 0, orig->times[1], orig->times[2], held, held[1]);
}

// The rotational spring as three.js plays it: the single-axis oscillator (120 degrees) within
// 1e-3 rad of the analytic rotation at any time, keys within float32 rounding; sign-flipped keys (q, -q)
// play the same motion, without a spin.
TEST_F(ThreePlayback, TorsionPlaysTheAnalyticRotation) {
  namespace td = pinnbake::testdata;
  const fs::path out = tmp_ / "torsion.glb";
  const RunResult r = bake(quote(testdata("torsion.gltf").string()) + " -o " + quote(out.string()) + " --paths rotation");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  expect_three_matches_spec(out);
  const Loaded l = load(out);
  std::vector<double> times;
  for (int k = 0; k < td::torsion_keys.count; ++k) times.push_back(td::torsion_keys.time(k));
  const size_t keys = times.size();
  constexpr int kDense = 400;
  for (int i = 0; i <= kDense; ++i) times.push_back(td::torsion_keys.t1 * i / kDense);
  const Playback p = play(out, times);
  ASSERT_EQ(p.times.size(), times.size());
  for (const char* node : {"Single", "Flipped", "Cubic"}) {
    SCOPED_TRACE(node);
    const nlohmann::json& got = p.nodes[std::to_string(node_index(l, node))]["rotation"];
    ASSERT_EQ(got.size(), times.size());
    double worst_key = 0, worst = 0;
    for (size_t i = 0; i < times.size(); ++i) {
      const double a = rotation_angle(got[i].get<std::vector<double>>(), vec(td::torsion_rotation(times[i])));
      (i < keys ? worst_key : worst) = std::max(i < keys ? worst_key : worst, a);
    }
    EXPECT_LE(worst_key, 1e-6);
    EXPECT_LE(worst, 1e-3);
    std::printf("  observed three.js torsion %-8s: keys %.2e rad, everywhere %.2e rad\n", node, worst_key, worst);
  }
}

// Regression: holds on rotation tracks play as holds, as HoldsPlayAsHolds does for
// translations: testdata/torsion_holds.gltf (one held key stored as -q) baked LINEAR and CUBICSPLINE, three.js
// plays the held rotation within float32 rounding (kHeldRotation rad) and the swings within the acceptance
// 1e-3 rad of the analytic torsion. Observed (seed 1): hold 4.0e-9 rad LINEAR, 2.4e-14 cubic; swings 3.0e-4
// rad LINEAR (slerp between 60 fps samples), 7.3e-5 cubic.
constexpr double kHeldRotation = 1e-6;  // rad: a float32 quaternion's rounding is ~1e-7
TEST_F(ThreePlayback, RotationHoldsPlayAsHolds) {
  namespace td = pinnbake::testdata;
  const auto key_times = td::torsion_hold_times();
  const double from = key_times[td::torsion_hold_first], to = key_times[td::torsion_hold_last];
  std::vector<double> times;
  constexpr int kDense = 400;
  for (int i = 0; i <= kDense; ++i) times.push_back(key_times.back() * i / kDense);
  for (int i = 0; i <= kPlaybackSamples; ++i) times.push_back(from + (to - from) * i / kPlaybackSamples);
  const Loaded in = load(testdata("torsion_holds.gltf"));
  const gltf::Track* track = find_track(in, "HeldTurn", gltf::Path::rotation);
  ASSERT_NE(track, nullptr);
  const std::vector<double> held(track->values.begin() + 4 * td::torsion_hold_first,
                                 track->values.begin() + 4 * (td::torsion_hold_first + 1));
  for (const char* output : {"linear", "cubic"}) {
    SCOPED_TRACE(output);
    const fs::path out = tmp_ / (std::string("torsion_holds_") + output + ".glb");
    const RunResult r = bake(quote(testdata("torsion_holds.gltf").string()) + " -o " + quote(out.string()) +
                             " --paths rotation --strict --output " + output);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    expect_three_matches_spec(out);
    const Playback p = play(out, times);
    const nlohmann::json& got = p.nodes[std::to_string(node_index(load(out), "HeldTurn"))]["rotation"];
    ASSERT_EQ(got.size(), times.size());
    double worst_hold = 0, worst_swing = 0;
    for (size_t i = 0; i < times.size(); ++i) {
      const std::vector<double> q = got[i].get<std::vector<double>>();
      if (times[i] >= from && times[i] <= to) worst_hold = std::max(worst_hold, rotation_angle(q, held));
      else worst_swing = std::max(worst_swing, rotation_angle(q, vec(td::torsion_hold_rotation(times[i]))));
    }
    EXPECT_LE(worst_hold, kHeldRotation);
    EXPECT_LE(worst_swing, 1e-3);
    const nlohmann::json rep = read_json(fs::path(out).replace_extension(".report.json"));
    ASSERT_EQ(rep["files"][0]["nodes"].size(), 1u);
    EXPECT_EQ(rep["files"][0]["nodes"][0]["model"], "torsion");
    EXPECT_EQ(rep["files"][0]["nodes"][0]["holds"], 1);
    std::printf("  observed three.js held turn %-6s: hold %.2e rad, swings %.2e rad\n", output, worst_hold, worst_swing);
  }
}

}  // namespace
}  // namespace pinnbake::test::cli
