// Baked files played by Blender (Debian 12's Blender 3.4 and its bundled glTF importer, headless, run by
// tests/blender/playback.py), every clip: every node must be where the glTF spec evaluation
// (gltf::evaluate) of the same file puts it, within float32 precision, the still ones (a camera among them)
// at their own transform. Covers the spring's LINEAR output (.glb), the torsion spring's rotations, a
// rope's and a VRM spring's chains of rotations, resampled rotation / scale / morph weights, baked Khronos
// samples (skinned joints among them), an animator's keys and a rigged tail exported by Blender's own
// exporter, and what Blender does with CUBICSPLINE output (it ignores the tangents: docs/cli.md says so,
// this file measures it).
#include <gtest/gtest.h>

#include "cli_util.h"

namespace pinnbake::test::cli {
namespace {

// Blender keeps keyframes (times in frames) and F-curve results in float32 and composes the world
// matrices the script reads back: 1e-5 relative to the value (at least 1 scene unit) leaves room for a few
// roundings of 6e-8 each.
constexpr double kBlenderRel = 1e-5;
// Blender interpolates a quaternion's components linearly between keys (the matrix normalises it) where
// glTF slerps: between two keys theta rad apart the two part by up to about theta^3 / 250 rad (1e-5 rad at
// theta = 0.14). The bakes here write 60 fps samples; the fastest, AnimatedTriangle's full turn in 1 s,
// has them about 0.1 rad apart.
constexpr double kBlenderAngle = 1e-5;  // rad

bool have_blender() { return std::system("command -v blender >/dev/null 2>&1") == 0; }

// Headless Blender running tests/blender/SCRIPT with ARGS after its "--".
RunResult run_blender(const char* script, const std::string& args) {
  return run("blender -b --factory-startup --python-exit-code 2 --python " +
             quote((fs::path(PINNBAKE_BLENDER_SCRIPTS) / script).string()) + " -- " + args);
}

struct BlenderPlayback {
  double fps = 0;
  nlohmann::json nodes;  // "<node index>" -> {translation, rotation, scale, weights}: one entry per time
};

// Blender's playback of `file`'s animation `animation` at `times`.
BlenderPlayback blender_play(const fs::path& file, const std::vector<double>& times, int animation) {
  const RunResult r =
      run_blender("playback.py", quote(fs::absolute(file).string()) + " " + time_list(times) + " " + std::to_string(animation));
  EXPECT_EQ(r.exit_code, 0) << r.out << r.err;
  BlenderPlayback p;
  const std::string tag = "PINNBAKE_JSON ";
  const std::size_t at = r.out.find(tag);
  if (at == std::string::npos) {
    ADD_FAILURE() << "playback.py printed no JSON: " << r.out << r.err;
    return p;
  }
  const std::size_t end = r.out.find('\n', at);
  const nlohmann::json j = nlohmann::json::parse(r.out.substr(at + tag.size(), end - at - tag.size()), nullptr, false);
  if (j.is_discarded()) {
    ADD_FAILURE() << "playback.py printed bad JSON: " << r.out;
    return p;
  }
  p.fps = j["fps"].get<double>();
  p.nodes = j["nodes"];
  return p;
}

struct Worst {
  double vector = 0, angle = 0;
  int compared = 0;
  int still = 0;  // of them, samples of a path the clip leaves at the node's own transform
  std::set<int> nodes;  // the nodes compared
};

void add_sample(gltf::Path path, const std::vector<double>& got, const std::vector<double>& want, Worst* w) {
  EXPECT_EQ(got.size(), want.size());
  double& worst = path == gltf::Path::rotation ? w->angle : w->vector;
  worst = std::max(worst, playback_distance(path, got, want));
  ++w->compared;
}

// The worst distance, over `times`, between Blender's playback of `file`'s animation `animation` (the file
// loaded as `l`) and the spec evaluation of every track of that clip, and the node's own transform on every
// path the clip leaves alone: relative to the value's size for vectors, the angle (rad) for rotations.
// Adds to `*out`.
void blender_against_spec(const fs::path& file, const Loaded& l, const std::vector<double>& times, int animation, Worst* out) {
  EXPECT_FALSE(l.tracks.empty());
  const BlenderPlayback p = blender_play(file, times, animation);
  Worst& w = *out;
  for (const gltf::Track& t : l.tracks) {
    if (t.animation != animation) continue;
    const std::string key = std::to_string(t.node);
    SCOPED_TRACE(file.filename().string() + " animation " + std::to_string(animation) + " " + t.where() + " node " + key +
                 " " + gltf::to_string(t.path));
    if (!p.nodes.contains(key)) {
      ADD_FAILURE() << "Blender made no object for node " << key;
      continue;
    }
    const nlohmann::json& got = p.nodes[key][gltf::to_string(t.path)];
    if (got.size() != times.size()) {
      ADD_FAILURE() << got.size() << " samples for " << times.size() << " times";
      continue;
    }
    for (size_t i = 0; i < times.size(); ++i) {
      SCOPED_TRACE("t = " + std::to_string(times[i]));
      add_sample(t.path, got[i].get<std::vector<double>>(), gltf::evaluate(t, times[i]), &w);
    }
    w.nodes.insert(t.node);
  }
  // Every other node and path Blender made (a camera and joints among them, each given its own axis
  // correction by the importer) stays at the node's own transform. In the first clip only: a clip made
  // active later leaves what it does not animate where the clip before it put it (Blender keeps the last
  // evaluated value of a property no action drives), where glTF players reset it.
  if (animation != 0) return;
  std::set<std::pair<int, gltf::Path>> animated;
  for (const gltf::Track& t : l.tracks)
    if (t.animation == animation) animated.emplace(t.node, t.path);
  SCOPED_TRACE(file.filename().string());
  for_each_still_sample(l, p.nodes, animated, [&](int node, gltf::Path path, const std::vector<double>& got,
                                                  const std::vector<double>& want) {
    add_sample(path, got, want, &w);
    ++w.still;
    w.nodes.insert(node);
  });
}
Worst blender_against_spec(const fs::path& file, const Loaded& l, const std::vector<double>& times) {
  Worst w;
  blender_against_spec(file, l, times, 0, &w);
  return w;
}

// Every clip of `file`, one Blender run each, at its own tracks' probe times.
Worst expect_blender_plays_spec(const fs::path& file) {
  const Loaded l = load(file);
  Worst w;
  const int clips = static_cast<int>(l.asset.model.animations.size());
  for (int a = 0; a < clips; ++a) {
    std::vector<gltf::Track> clip;
    for (const gltf::Track& t : l.tracks)
      if (t.animation == a) clip.push_back(t);
    if (!clip.empty()) blender_against_spec(file, l, playback_times(clip), a, &w);
  }
  EXPECT_GT(w.compared, w.still);
  EXPECT_LE(w.vector, kBlenderRel) << file;
  EXPECT_LE(w.angle, kBlenderAngle) << file;
  std::printf("  observed %s: Blender vs spec, worst %.2e relative, %.2e rad over %d samples in %d clips (%d of still paths)\n",
              file.filename().string().c_str(), w.vector, w.angle, w.compared, clips, w.still);
  return w;
}

class Blender : public ::testing::Test {
 protected:
  void SetUp() override {
    PINNBAKE_SKIP_UNLESS(have_blender(), "blender not found (cmake/setup.sh installs it): no Blender playback check");
  }
  TempDir tmp_;
};

TEST_F(Blender, PlaysTheSpringsLinearOutputGlbAndGltfWithBin) {
  for (const char* name : {"demo.glb", "demo.gltf"}) {
    const fs::path out = tmp_ / name;
    const RunResult r = bake(quote(testdata("demo.gltf").string()) + " -o " + quote(out.string()));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    expect_blender_plays_spec(out);
  }
  EXPECT_TRUE(fs::exists(tmp_ / "demo.bin"));
}

TEST_F(Blender, PlaysTheTorsionSpringsRotations) {
  const fs::path out = tmp_ / "torsion.glb";
  const RunResult r = bake(quote(testdata("torsion.gltf").string()) + " -o " + quote(out.string()) + " --paths rotation");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  ASSERT_EQ(load(out).tracks.at(0).path, gltf::Path::rotation);
  expect_blender_plays_spec(out);
}

TEST_F(Blender, PlaysResampledRotationScaleAndWeights) {
  const fs::path out = tmp_ / "passthrough.glb";
  const RunResult r = bake(quote(testdata("passthrough.gltf").string()) + " -o " + quote(out.string()) +
                           " --method resample --paths all");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::set<gltf::Path> paths;
  for (const gltf::Track& t : load(out).tracks) paths.insert(t.path);
  ASSERT_EQ(paths.size(), 4u);
  // The still camera too: the importer turns camera objects by their own correction, which the script undoes.
  EXPECT_EQ(expect_blender_plays_spec(out).nodes.count(node_index(load(out), "Camera")), 1u);
}

// A rope's bake turns every chain node in its parent's space: Blender must compose the hierarchy as the
// spec does (the local transforms are read back from its world matrices).
TEST_F(Blender, PlaysARopesRotationsDownItsChain) {
  const fs::path out = tmp_ / "rope.glb";
  const RunResult r = bake(quote(testdata("rope_chain.gltf").string()) + " -o " + quote(out.string()) +
                           " --nodes RopeTop --method rope");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  int rotations = 0;
  for (const gltf::Track& t : load(out).tracks) rotations += t.path == gltf::Path::rotation;
  ASSERT_GE(rotations, 3);
  expect_blender_plays_spec(out);
}

// A VRM avatar's hair spring baked into each of its clips (the head turning, nodding; the hips swaying):
// four links in a chain under the head, each turned in its parent's space, played as the spec composes them.
TEST_F(Blender, PlaysABakedVrmSpringInEveryClip) {
  const fs::path out = tmp_ / "avatar.glb";
  const RunResult r = bake(quote(testdata("vrm_avatar.gltf").string()) + " -o " + quote(out.string()));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Loaded l = load(out);
  ASSERT_EQ(l.asset.model.animations.size(), 3u);
  std::vector<int> hair(3, 0);
  for (const gltf::Track& t : l.tracks)
    hair.at(static_cast<size_t>(t.animation)) += t.path == gltf::Path::rotation &&
                                                 l.asset.model.nodes.at(static_cast<size_t>(t.node)).name.rfind("Hair", 0) == 0;
  for (int h : hair) ASSERT_GE(h, 3);
  expect_blender_plays_spec(out);
}

// Two clips baked, and the original kept beside the bake as a clip of its own (--keep-original): Blender
// stashes every clip but the first, and each plays as the spec does once made active.
TEST_F(Blender, PlaysEveryClipOfAMultiClipBakeAndTheKeptOriginal) {
  for (const char* extra : {"", " --keep-original"}) {
    SCOPED_TRACE(extra);
    const fs::path out = tmp_ / "multi.glb";
    const RunResult r = bake(quote(testdata("multi_anim.glb").string()) + " -o " + quote(out.string()) + extra);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const Loaded l = load(out);
    ASSERT_EQ(l.asset.model.animations.size(), *extra ? 4u : 2u);
    const Worst w = expect_blender_plays_spec(out);
    EXPECT_GE(w.nodes.size(), 2u);
  }
}

// Khronos samples by others, baked with every path: Blender plays each as the spec does, skinned joints
// (SimpleSkin, RiggedSimple: the importer makes them bones along their own axes) included.
TEST_F(Blender, PlaysBakedKhronosSamples) {
  PINNBAKE_SKIP_UNLESS(have_assets(), "no Khronos sample assets at " << assets_dir() << ": none played in Blender");
  for (const char* sample : {"BoxAnimated/BoxAnimated.gltf", "AnimatedCube/AnimatedCube.gltf",
                             "AnimatedTriangle/AnimatedTriangle.gltf", "AnimatedMorphCube/AnimatedMorphCube.gltf",
                             "SimpleSkin/SimpleSkin.gltf", "RiggedSimple/RiggedSimple.gltf"}) {
    SCOPED_TRACE(sample);
    const fs::path in = assets_dir() / sample;
    PINNBAKE_SKIP_UNLESS(fs::exists(in), in << " missing");
    const fs::path out = tmp_ / (in.stem().string() + ".glb");
    const RunResult r = bake(quote(in.string()) + " -o " + quote(out.string()) + " --paths all");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    expect_blender_plays_spec(out);
  }
}

// An animator's five keys exported by Blender's own exporter (tests/blender/export_keys.py) and baked.
// With the exporter's defaults it writes a key at every frame: the bake says they are sampled. With
// sampling off the keyframes go out as CUBICSPLINE keys with their handles as tangents: the bake trains a
// spring through them, meets the heights (and, keyed as rotations, the angles) the animator set in Blender
// at their frames, and plays back in Blender as the spec evaluates it.
TEST_F(Blender, AnAnimatorsKeysExportedByBlenderBakeAndPlayBack) {
  const auto blender_export = [&](const fs::path& out, const std::string& mode) {
    const RunResult r = run_blender("export_keys.py", quote(out.string()) + " " + mode);
    ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  };
  // export_keys.py's keys: frames at 24 fps, Blender Z heights (glTF Y).
  const std::vector<std::pair<int, double>> keys = {{1, 0.0}, {13, 1.0}, {25, -0.6}, {37, 0.3}, {49, 0.0}};
  const auto warnings = [](const fs::path& report) {
    const nlohmann::json rep = read_json(report);
    std::string all;
    for (const auto& w : rep["files"][0]["warnings"]) all += w.get<std::string>() + "\n";
    return all;
  };

  const fs::path sampled = tmp_ / "sampled.glb";
  blender_export(sampled, "sampled");
  ASSERT_EQ(load(sampled).tracks.at(0).key_count(), 49);
  ASSERT_EQ(bake(quote(sampled.string()) + " -o " + quote((tmp_ / "sampled_out.glb").string())).exit_code, 0);
  EXPECT_NE(warnings(tmp_ / "sampled_out.report.json").find("49 keys at 24 per second, evenly spaced: sampled, not keyed"),
            std::string::npos);

  const fs::path keyed = tmp_ / "keyed.glb";
  blender_export(keyed, "keys");
  const gltf::Track in = load(keyed).tracks.at(0);
  ASSERT_EQ(in.interpolation, gltf::Interpolation::cubic);
  ASSERT_EQ(in.key_count(), 5);
  const fs::path out = tmp_ / "keyed_out.glb";
  ASSERT_EQ(bake(quote(keyed.string()) + " -o " + quote(out.string())).exit_code, 0);
  EXPECT_EQ(warnings(tmp_ / "keyed_out.report.json"), "");
  const nlohmann::json node = read_json(tmp_ / "keyed_out.report.json")["files"][0]["nodes"][0];
  EXPECT_EQ(node["solver"], "trained");
  EXPECT_EQ(node["status"], "ok");
  const Loaded baked = load(out);
  const gltf::Track& t = baked.tracks.at(0);
  double worst = 0;
  for (const auto& [frame, height] : keys) {
    const std::vector<double> got = gltf::evaluate(t, frame / 24.0);
    worst = std::max(worst, distance(got, {0.0, height, 0.0}));
  }
  // float32 key times and values, Blender's and the output's.
  EXPECT_LE(worst, 1e-6);
  expect_blender_plays_spec(out);
  std::printf("  observed Blender's 5 keys baked: heights at their frames within %.2e, moved %.3g of the extent\n", worst,
              node["max_deviation"]["fraction"].get<double>());

  // The same keys as rotations about X, baked by the torsion spring through the exporter's quaternion
  // keys and tangents.
  const fs::path turned = tmp_ / "turned.glb";
  blender_export(turned, "keys rotation");
  ASSERT_EQ(load(turned).tracks.at(0).path, gltf::Path::rotation);
  const fs::path turned_out = tmp_ / "turned_out.glb";
  ASSERT_EQ(bake(quote(turned.string()) + " -o " + quote(turned_out.string()) + " --paths rotation").exit_code, 0);
  EXPECT_EQ(warnings(tmp_ / "turned_out.report.json"), "");
  EXPECT_EQ(read_json(tmp_ / "turned_out.report.json")["files"][0]["nodes"][0]["solver"], "trained");
  const Loaded turned_baked = load(turned_out);
  const gltf::Track& r = turned_baked.tracks.at(0);
  double angle = 0;
  for (const auto& [frame, degrees] : std::vector<std::pair<int, double>>{{1, 0}, {13, 60}, {25, -30}, {37, 10}, {49, 0}}) {
    const double a = degrees * M_PI / 180;
    angle = std::max(angle, rotation_angle(gltf::evaluate(r, frame / 24.0), {std::sin(a / 2), 0, 0, std::cos(a / 2)}));
  }
  EXPECT_LE(angle, 1e-6);  // rad: float32 quaternions, Blender's and the output's
  expect_blender_plays_spec(turned_out);
  std::printf("  observed Blender's 5 turns baked: angles at their frames within %.2e rad\n", angle);
}

// A tail rigged in Blender (tests/blender/export_chain.py: four bones, the root's location keyed), exported
// by Blender's exporter and baked as a rope from its root: the bones swing, and Blender plays the bake back
// (joints as bones along their own axes) as the spec composes it. The keys are gentle: moved 0.5 m the tail
// whips up over its root, and between 60 fps samples of turns that fast Blender's lerp of quaternion
// components parts from glTF's slerp by more than kBlenderAngle (its comment gives the estimate).
TEST_F(Blender, ABoneChainRiggedInBlenderBakesAsARopeAndPlaysBack) {
  const fs::path rig = tmp_ / "tail.glb";
  const RunResult e = run_blender("export_chain.py", quote(rig.string()));
  ASSERT_EQ(e.exit_code, 0) << e.out << e.err;
  const fs::path out = tmp_ / "tail_out.glb";
  const RunResult r = bake(quote(rig.string()) + " -o " + quote(out.string()) + " --nodes Tail0 --method rope");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json node = read_json(tmp_ / "tail_out.report.json")["files"][0]["nodes"][0];
  EXPECT_EQ(node["model"], "rope");
  EXPECT_EQ(node["status"], "ok");
  const Loaded l = load(out);
  int swinging = 0;
  double least = 1e9;
  // Each bone turns towards its child; the leaf Tail3 has none to turn to.
  for (const std::string name : {"Tail0", "Tail1", "Tail2"}) {
    const gltf::Track* t = find_track(l, name, gltf::Path::rotation);
    ASSERT_NE(t, nullptr) << name;
    double swing = 0;
    for (double time : playback_times({*t}))
      swing = std::max(swing, rotation_angle(gltf::evaluate(*t, time), gltf::evaluate(*t, t->times.front())));
    swinging += swing > 0.1;  // rad: the root moves 0.1 m sideways under 0.9 m of tail
    least = std::min(least, swing);
  }
  EXPECT_EQ(swinging, 3);
  expect_blender_plays_spec(out);
  std::printf("  observed Blender's rigged tail baked as a rope: every bone swings at least %.3f rad\n", least);
}

// Blender 3.4's importer keeps a CUBICSPLINE sampler's values and drops its tangents (AUTO Bezier handles
// instead): the knots play exactly, the curve between them is Blender's own. Measured here so the docs'
// advice (LINEAR output, the default, for Blender) is checked, and so a Blender that honours the tangents
// shows up as this test failing.
TEST_F(Blender, PlaysCubicOutputsKnotsButNotItsTangents) {
  const fs::path out = tmp_ / "keys5.glb";
  const RunResult r = bake(quote(testdata("spring_keys5.gltf").string()) + " -o " + quote(out.string()) + " --output cubic");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Loaded l = load(out);
  ASSERT_EQ(l.tracks.size(), 1u);
  const gltf::Track& t = l.tracks[0];
  ASSERT_EQ(t.interpolation, gltf::Interpolation::cubic);
  const Worst knots = blender_against_spec(out, l, t.times);
  EXPECT_LE(knots.vector, kBlenderRel);
  std::vector<double> mids;
  for (int k = 1; k < t.key_count(); ++k) mids.push_back((t.times[k - 1] + t.times[k]) / 2);
  const Worst between = blender_against_spec(out, l, mids);
  EXPECT_GT(between.vector, 100 * kBlenderRel) << "Blender now plays the tangents: docs/cli.md's advice is stale";
  std::printf("  observed %s: Blender at %d knots %.2e, at the %zu mid-knots %.2e relative (tangents ignored)\n",
              out.filename().string().c_str(), t.key_count(), knots.vector, mids.size(), between.vector);
}

}  // namespace
}  // namespace pinnbake::test::cli
