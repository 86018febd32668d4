// End-to-end bakes through the CLI, checked against the analytic motions of testdata/: spring bakes hit the keys and follow the true spring between them, resample reproduces
// the original curve, cubic output stays within --tolerance with fewer bytes, --keep-original keeps the
// original animation. Every written file also passes the Khronos validator.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <regex>
#include <sstream>

#include "bake/options.h"
#include "cli_util.h"

namespace pinnbake::test::cli {
namespace {

namespace td = pinnbake::testdata;

// A written key may differ from the analytic value by the float32 rounding of the stored key and of the
// written sample (each <= 0.5 ulp, ~3e-8 relative): 1e-6 of the motion's extent leaves room for both.
constexpr double kKeyHit = 1e-6;
// Between keys the baked spring must follow the true spring within 1 % of the amplitude.
constexpr double kBetweenKeys = 0.01;
// Resampled values are the original curve rounded to float32: |v| <= 6 scene units, half an ulp < 4e-7.
constexpr double kResample = 1e-6;
// The bake must be at least this many times closer to the truth than the key interpolant alone.
constexpr double kPhysicsGain = 10;
// Points per clip where the baked curve is compared with the analytic motion.
constexpr int kDenseSamples = 997;

struct Motion {
  std::string node;
  td::Spring spring;
  td::Keys keys;
};
struct SpringCase {
  std::string file;
  std::string out;   // output name: both formats are written and reloaded
  std::string args;  // extra bake options
  std::vector<Motion> motions;
};
// ctest shows the parameter: its name, not a byte dump.
void PrintTo(const SpringCase& c, std::ostream* os) { *os << c.file; }

std::vector<SpringCase> spring_cases() {
  std::vector<SpringCase> c = {
      {"spring_linear.gltf", "out.glb", "", {{"Mass", td::appendix_a, td::linear_keys}}},
      {"spring_step.gltf", "out.gltf", "--step bake", {{"Mass", td::appendix_a, td::linear_keys}}},
      {"spring_cubic.glb", "out.glb", "", {{"Mass", td::appendix_a, td::cubic_keys}}},
      {"spring_keys5.gltf", "out.gltf", "", {{"Mass", td::keys5_spring, td::keys5_keys}}},
      // Damping is learned by default: a keyed decay bakes as a decay.
      {"spring_damped.gltf", "out.glb", "", {{"Mass", td::damped_spring, td::damped_keys}}},
      {"spring_damped15.gltf", "out.glb", "", {{"Mass", td::damped15_spring, td::damped15_keys}}},
      {"spring_sparse.gltf", "out.gltf", "", {{"Mass", td::appendix_a, td::sparse_keys}}},
      {"spring_embedded.gltf", "out.glb", "", {{"Mass", td::appendix_a, td::embedded_keys}}},
      {"multi_anim.glb", "out.gltf", "", {{"MassA", td::bounce_spring, td::bounce_keys}, {"MassB", td::sway_spring, td::sway_keys}}},
      {"demo.gltf", "out.glb", "", {}},
      {"chain.gltf", "out.gltf", "", {}},
      {"spring_appendix_a.glb", "out.glb", "", {{"Mass", td::appendix_a, td::appendix_keys}}},
  };
  c[9].motions.push_back({td::demo_spring.name, td::demo_spring.spring, td::demo_spring.keys});  // the demo's spring
  for (int i = 0; i < td::chain_links; ++i) c[10].motions.push_back({"Link" + std::to_string(i), td::chain_spring(i), td::chain_keys});
  return c;
}

class SpringBake : public ::testing::TestWithParam<SpringCase> {};

// These files' keys lie on springs, so the bakes take the closed-form path (the report's solver says so);
// each case prints the errors it observed beside the key interpolant's, which the physics must beat.
TEST_P(SpringBake, HitsEveryKeyAndFollowsTheTrueSpringBetweenKeys) {
  const SpringCase& c = GetParam();
  TempDir tmp;
  const fs::path out = tmp / c.out;
  const RunResult r = bake(quote(testdata(c.file).string()) + " -o " + quote(out.string()) + " --method spring " + c.args);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Loaded in = load(testdata(c.file)), baked = load(out);
  EXPECT_EQ(baked.asset.model.nodes.size(), in.asset.model.nodes.size());
  EXPECT_EQ(baked.asset.model.meshes.size(), in.asset.model.meshes.size());
  EXPECT_EQ(baked.asset.model.animations.size(), in.asset.model.animations.size());

  for (const Motion& m : c.motions) {
    SCOPED_TRACE(c.file + ": " + m.node);
    const gltf::Track* t = find_track(baked, m.node, gltf::Path::translation);
    ASSERT_NE(t, nullptr);
    EXPECT_EQ(t->interpolation, gltf::Interpolation::linear);
    EXPECT_GT(t->key_count(), m.keys.count);  // dense samples, not the keys
    double amplitude = 0;
    for (int i = 0; i <= kDenseSamples; ++i)
      amplitude = std::max(amplitude, distance(vec(m.spring.position(m.keys.t0 + (m.keys.t1 - m.keys.t0) * i / kDenseSamples)),
                                               {0, 0, 0}));
    // The key interpolant alone (the input's own curve through the keys, no network): the bake must be
    // much closer to the truth than that, or this motion does not test the physics.
    const gltf::Track* keyed = find_track(in, m.node, gltf::Path::translation);
    ASSERT_NE(keyed, nullptr);
    double worst_key = 0, worst_between = 0, worst_interpolant = 0;
    for (int i = 0; i <= kDenseSamples; ++i) {
      const double ti = m.keys.t0 + (m.keys.t1 - m.keys.t0) * i / kDenseSamples;
      worst_interpolant = std::max(worst_interpolant, distance(gltf::evaluate(*keyed, ti), vec(m.spring.position(ti))));
    }
    for (int k = 0; k < m.keys.count; ++k) {
      const double tk = m.keys.time(k);
      worst_key = std::max(worst_key, distance(gltf::evaluate(*t, tk), vec(m.spring.position(tk))));
    }
    for (int i = 0; i <= kDenseSamples; ++i) {
      const double ti = m.keys.t0 + (m.keys.t1 - m.keys.t0) * i / kDenseSamples;
      worst_between = std::max(worst_between, distance(gltf::evaluate(*t, ti), vec(m.spring.position(ti))));
    }
    EXPECT_LE(worst_key, kKeyHit * amplitude);
    EXPECT_LE(worst_between, kBetweenKeys * amplitude);
    EXPECT_LE(kPhysicsGain * worst_between, worst_interpolant);
    std::printf("  observed %-20s %-6s key miss %.2e, between keys %.4f %% of amplitude %.3g m, key interpolant %.3f %%\n",
                c.file.c_str(), m.node.c_str(), worst_key / amplitude, 100 * worst_between / amplitude, amplitude,
                100 * worst_interpolant / amplitude);
  }
  expect_validator_clean(out, testdata(c.file));
}

INSTANTIATE_TEST_SUITE_P(Testdata, SpringBake, ::testing::ValuesIn(spring_cases()),
                         [](const ::testing::TestParamInfo<SpringCase>& i) {
                           std::string n = i.param.file;
                           for (char& ch : n)
                             if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
                           return n;
                         });

bool same_bits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0);
}

// A written curve that holds: every written sample in [from, to] and the spec evaluation at dense times
// there equal `value` within kKeyHit of `extent`.
void expect_held(const gltf::Track& t, double from, double to, const std::vector<double>& value, double extent) {
  double worst = 0;
  int samples = 0;
  for (int k = 0; k < t.key_count(); ++k)
    if (t.times[static_cast<size_t>(k)] >= from && t.times[static_cast<size_t>(k)] <= to) {
      worst = std::max(worst, distance(gltf::evaluate(t, t.times[static_cast<size_t>(k)]), value));
      ++samples;
    }
  EXPECT_GE(samples, 2);  // both hold edges are written samples
  for (int i = 0; i <= kDenseSamples; ++i) worst = std::max(worst, distance(gltf::evaluate(t, from + (to - from) * i / kDenseSamples), value));
  EXPECT_LE(worst, kKeyHit * extent) << "over [" << from << ", " << to << "]";
}

// The input's sampler of `t` and the baked file's are the same data: every bit, and the same storage
// (component type and normalisation of both accessors).
void expect_same_channel(const Loaded& in, const Loaded& baked, const gltf::Track& t) {
  const gltf::Track* b = find_track(baked, t.node, t.path, t.animation);
  ASSERT_NE(b, nullptr);
  EXPECT_EQ(b->interpolation, t.interpolation);
  EXPECT_TRUE(same_bits(b->times, t.times));
  EXPECT_TRUE(same_bits(b->values, t.values));
  EXPECT_TRUE(same_bits(b->in_tangents, t.in_tangents));
  EXPECT_TRUE(same_bits(b->out_tangents, t.out_tangents));
  const auto& sa = in.asset.model.animations[static_cast<size_t>(t.animation)].samplers[static_cast<size_t>(t.sampler)];
  const auto& sb = baked.asset.model.animations[static_cast<size_t>(b->animation)].samplers[static_cast<size_t>(b->sampler)];
  for (auto [ia, ib] : {std::pair{sa.input, sb.input}, std::pair{sa.output, sb.output}}) {
    const auto& aa = in.asset.model.accessors[static_cast<size_t>(ia)];
    const auto& ab = baked.asset.model.accessors[static_cast<size_t>(ib)];
    EXPECT_EQ(aa.componentType, ab.componentType);
    EXPECT_EQ(aa.type, ab.type);
    EXPECT_EQ(aa.normalized, ab.normalized);
    EXPECT_EQ(aa.count, ab.count);
  }
}

// Regression: holds became arcs, STEP became smooth motion, constant tracks drifted.
TEST(HoldBake, HoldsHoldStepAndConstantTracksPassThroughBitIdentical) {
  for (const char* output : {"linear", "cubic"}) {
    SCOPED_TRACE(output);
    TempDir tmp;
    const fs::path out = tmp / "holds.glb";
    const RunResult r = bake(quote(testdata("holds.gltf").string()) + " -o " + quote(out.string()) + " --strict --output " + output);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const Loaded in = load(testdata("holds.gltf")), baked = load(out);
    const gltf::Track* hold = find_track(baked, "Hold", gltf::Path::translation);
    ASSERT_NE(hold, nullptr);
    // Baked, not kept: LINEAR input written as dense LINEAR samples or as CUBICSPLINE (whose knots may be
    // the keys alone: the stretches into and out of the hold are cubics, the least-bending curves there).
    if (std::string(output) == "linear") EXPECT_GT(hold->key_count(), static_cast<int>(td::hold_y.size()));
    else EXPECT_EQ(hold->interpolation, gltf::Interpolation::cubic);
    expect_held(*hold, td::hold_first, td::hold_last, {0, td::hold_y[td::hold_first], 0}, 1.0);
    // The motion arrives at and leaves the hold at rest: the slope over the frame beside each edge is a
    // small fraction of the stretch's mean speed (1 m/s), where a curve through the keys alone has it all.
    constexpr double kFrame = 1.0 / 60;
    for (double edge : {static_cast<double>(td::hold_first), static_cast<double>(td::hold_last)}) {
      const double side = edge == td::hold_first ? -kFrame : kFrame;
      const double slope = distance(gltf::evaluate(*hold, edge + side), gltf::evaluate(*hold, edge)) / kFrame;
      EXPECT_LE(slope, 0.25) << "at the hold edge t = " << edge;
    }
    for (const char* name : {"Step", "Still"}) {
      SCOPED_TRACE(name);
      expect_same_channel(in, baked, *find_track(in, name, gltf::Path::translation));
    }
    const nlohmann::json rep = read_json(tmp / "holds.report.json");
    const nlohmann::json& nodes = rep["files"][0]["nodes"];
    ASSERT_EQ(nodes.size(), 3u);
    EXPECT_EQ(nodes[0]["name"], "Hold");
    EXPECT_EQ(nodes[0]["holds"], 1);
    EXPECT_EQ(nodes[0]["model"], "spring");
    EXPECT_EQ(nodes[1]["status"], "kept");
    EXPECT_EQ(nodes[2]["status"], "kept");
    EXPECT_EQ(rep["totals"]["kept"], 2);
    expect_validator_clean(out, testdata("holds.gltf"));
  }
}

// --step bake asks for the physics: the STEP track is then fitted like any other.
TEST(HoldBake, StepBakeBakesTheStepTrack) {
  TempDir tmp;
  const fs::path out = tmp / "holds.glb";
  const RunResult r = bake(quote(testdata("holds.gltf").string()) + " -o " + quote(out.string()) + " --nodes Step --step bake");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Loaded baked = load(out);
  const gltf::Track* t = find_track(baked, "Step", gltf::Path::translation);
  ASSERT_NE(t, nullptr);
  EXPECT_EQ(t->interpolation, gltf::Interpolation::linear);
  EXPECT_GT(t->key_count(), td::step_keys.count);
  EXPECT_EQ(read_json(tmp / "holds.report.json")["files"][0]["nodes"][0]["status"], "ok");
}

// Regression: BoxAnimated's box held at y = 2.52 between its two equal keys swung up to 2.92.
TEST(HoldBake, BoxAnimatedHoldsBetweenItsEqualKeys) {
  PINNBAKE_SKIP_UNLESS(have_assets(), "no Khronos sample assets at " << assets_dir() << ": BoxAnimated not checked");
  const fs::path in = assets_dir() / "BoxAnimated" / "BoxAnimated.gltf";
  PINNBAKE_SKIP_UNLESS(fs::exists(in), in << " missing");
  for (const char* output : {"linear", "cubic"}) {
    SCOPED_TRACE(output);
    TempDir tmp;
    const fs::path out = tmp / "box.glb";
    const RunResult r = bake(quote(in.string()) + " -o " + quote(out.string()) + " --output " + output);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const Loaded src = load(in);
    const gltf::Track* orig = find_track(src, 0, gltf::Path::translation);
    ASSERT_NE(orig, nullptr);
    ASSERT_EQ(orig->key_count(), 4);
    const std::vector<double> held(orig->values.begin() + 3, orig->values.begin() + 6);
    const Loaded baked = load(out);
    const gltf::Track* t = find_track(baked, 0, gltf::Path::translation);
    ASSERT_NE(t, nullptr);
    expect_held(*t, orig->times[1], orig->times[2], held, held[1]);
  }
}

// Everything a bake must keep: object counts.
void expect_same_objects(const tinygltf::Model& a, const tinygltf::Model& b) {
  EXPECT_EQ(a.nodes.size(), b.nodes.size());
  EXPECT_EQ(a.meshes.size(), b.meshes.size());
  EXPECT_EQ(a.materials.size(), b.materials.size());
  EXPECT_EQ(a.textures.size(), b.textures.size());
  EXPECT_EQ(a.images.size(), b.images.size());
  EXPECT_EQ(a.cameras.size(), b.cameras.size());
  EXPECT_EQ(a.skins.size(), b.skins.size());
  EXPECT_EQ(a.scenes.size(), b.scenes.size());
  EXPECT_EQ(a.animations.size(), b.animations.size());
}

// Every written time of every baked track reproduces the input's curve (spec evaluation of the input).
void expect_resampled(const Loaded& in, const Loaded& baked, const std::set<gltf::Path>& paths) {
  int checked = 0;
  for (const gltf::Track& t : baked.tracks) {
    if (!paths.count(t.path)) continue;
    const gltf::Track* orig = find_track(in, t.node, t.path, t.animation);
    ASSERT_NE(orig, nullptr);
    SCOPED_TRACE(t.where() + " " + gltf::to_string(t.path));
    EXPECT_GE(t.key_count(), orig->key_count());
    EXPECT_DOUBLE_EQ(t.times.front(), orig->times.front());
    EXPECT_FLOAT_EQ(static_cast<float>(t.times.back()), static_cast<float>(orig->times.back()));
    double worst = 0;
    for (double time : t.times) {
      const std::vector<double> want = gltf::evaluate(*orig, time), got = gltf::evaluate(t, time);
      for (size_t j = 0; j < want.size(); ++j) worst = std::max(worst, std::abs(want[j] - got[j]));
    }
    EXPECT_LE(worst, kResample);
    ++checked;
  }
  EXPECT_GT(checked, 0);
}

TEST(ResampleBake, EveryTestdataFileReproducesItsCurveOnAllPaths) {
  for (const char* file : {"spring_linear.gltf", "spring_step.gltf", "spring_cubic.glb", "spring_appendix_a.glb",
                           "spring_keys5.gltf", "spring_damped.gltf", "spring_sparse.gltf", "spring_embedded.gltf", "multi_anim.glb",
                           "chain.gltf", "passthrough.gltf", "demo.gltf"}) {
    SCOPED_TRACE(file);
    TempDir tmp;
    const fs::path out = tmp / "out.glb";
    const RunResult r = bake(quote(testdata(file).string()) + " -o " + quote(out.string()) + " --method resample --paths all");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const Loaded in = load(testdata(file)), baked = load(out);
    expect_same_objects(in.asset.model, baked.asset.model);
    expect_resampled(in, baked, {gltf::Path::translation, gltf::Path::rotation, gltf::Path::scale, gltf::Path::weights});
    expect_validator_clean(out, testdata(file));
  }
}

TEST(ResampleBake, PassthroughKeepsUntouchedChannelsBitIdentical) {
  TempDir tmp;
  const fs::path in_path = testdata("passthrough.gltf");
  const fs::path out = tmp / "out.gltf";
  const RunResult r = bake(quote(in_path.string()) + " -o " + quote(out.string()) + " --method resample");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Loaded in = load(in_path), baked = load(out);
  expect_same_objects(in.asset.model, baked.asset.model);
  expect_resampled(in, baked, {gltf::Path::translation});
  ASSERT_EQ(baked.tracks.size(), in.tracks.size());
  int untouched = 0;
  for (const gltf::Track& t : in.tracks) {
    if (t.path == gltf::Path::translation) continue;
    SCOPED_TRACE(t.where());
    expect_same_channel(in, baked, t);
    ++untouched;
  }
  EXPECT_EQ(untouched, 4);  // Mass scale, Spinner rotation, Spinner2 rotation, Morph weights
  expect_validator_clean(out, in_path);
}

// Cubic output of the same fit: within --tolerance of the linear bake at every linear sample (where the
// linear curve is the model rounded to float32), and smaller.
TEST(CubicBake, StaysWithinToleranceOfTheLinearBakeWithFewerBytes) {
  constexpr double kTolerance = 1e-4;    // m, --tolerance
  constexpr double kFloat32Slack = 1e-6;  // m: float32 rounding of both written curves at |x| <= 6 m
  TempDir tmp;
  const fs::path in_path = testdata("spring_keys5.gltf");
  const fs::path linear = tmp / "linear.glb", cubic = tmp / "cubic.glb";
  RunResult r = bake(quote(in_path.string()) + " -o " + quote(linear.string()) + " --fps 60 --output linear");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = bake(quote(in_path.string()) + " -o " + quote(cubic.string()) + " --output cubic --tolerance 1e-4");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Loaded l = load(linear), c = load(cubic);
  const gltf::Track* tl = find_track(l, "Mass", gltf::Path::translation);
  const gltf::Track* tc = find_track(c, "Mass", gltf::Path::translation);
  ASSERT_TRUE(tl && tc);
  EXPECT_EQ(tc->interpolation, gltf::Interpolation::cubic);
  double worst = 0;
  for (double t : tl->times) worst = std::max(worst, distance(gltf::evaluate(*tc, t), gltf::evaluate(*tl, t)));
  EXPECT_LE(worst, kTolerance + kFloat32Slack);
  const auto lb = fs::file_size(linear), cb = fs::file_size(cubic);
  EXPECT_LT(cb, lb);
  // Observed on spring_keys5: max distance 9.5e-5 m; 51 cubic knots in 3480 bytes vs 287 linear samples in
  // 6028 bytes.
  std::printf("  observed cubic vs linear: max distance %.3g m, %ju vs %ju bytes, %d vs %d keys\n", worst,
              static_cast<std::uintmax_t>(cb), static_cast<std::uintmax_t>(lb), tc->key_count(), tl->key_count());
  const nlohmann::json rep = read_json(tmp / "cubic.report.json");
  EXPECT_LE(rep["files"][0]["nodes"][0]["max_cubic_deviation"].get<double>(), kTolerance);
  expect_validator_clean(linear, in_path);
  expect_validator_clean(cubic, in_path);
}

TEST(KeepOriginal, AddsTheBakedAnimationBesideTheUnchangedOriginal) {
  TempDir tmp;
  const fs::path in_path = testdata("spring_linear.gltf");
  const fs::path out = tmp / "out.gltf";
  const RunResult r = bake(quote(in_path.string()) + " -o " + quote(out.string()) + " --method resample --keep-original");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Loaded in = load(in_path), baked = load(out);
  ASSERT_EQ(in.asset.model.animations.size(), 1u);
  ASSERT_EQ(baked.asset.model.animations.size(), 2u);
  EXPECT_EQ(baked.asset.model.animations[0].name, in.asset.model.animations[0].name);
  EXPECT_EQ(baked.asset.model.animations[1].name, in.asset.model.animations[0].name + " (pinnbake)");
  const gltf::Track* orig = find_track(baked, "Mass", gltf::Path::translation, 0);
  const gltf::Track* added = find_track(baked, "Mass", gltf::Path::translation, 1);
  ASSERT_TRUE(orig && added);
  EXPECT_TRUE(same_bits(orig->times, in.tracks[0].times));
  EXPECT_TRUE(same_bits(orig->values, in.tracks[0].values));
  EXPECT_GT(added->key_count(), orig->key_count());
  expect_validator_clean(out, in_path);

  // Without the flag the original is replaced.
  const fs::path out2 = tmp / "replaced.gltf";
  ASSERT_EQ(bake(quote(in_path.string()) + " -o " + quote(out2.string()) + " --method resample").exit_code, 0);
  const Loaded replaced = load(out2);
  ASSERT_EQ(replaced.asset.model.animations.size(), 1u);
  EXPECT_GT(replaced.tracks.at(0).key_count(), in.tracks[0].key_count());
  expect_validator_clean(out2, in_path);
}

// docs/cli.md's pipeline recipe: config defaults.method = resample, node extras method = spring on the marked
// node only, a folder of assets baked in one run.
TEST(PipelineRecipe, OnlyMarkedNodesGetPhysics) {
  TempDir tmp;
  const fs::path lib = tmp / "library";
  fs::create_directories(lib);
  const fs::path demo = copy_testdata("demo.gltf", lib);
  copy_testdata("spring_keys5.gltf", lib);
  nlohmann::json j = read_json(demo);
  for (auto& n : j["nodes"])
    if (n.value("name", "") == "Sway") n["extras"]["pinnbake"]["method"] = "spring";
  spit(demo, j.dump(2));
  spit(tmp / "bake.json", R"({ "defaults": { "method": "resample" } })");
  const RunResult r = bake(quote((lib / "demo.gltf").string()) + " " + quote((lib / "spring_keys5.gltf").string()) +
                           " -o " + quote((tmp / "baked").string() + "/") + " --config " + quote((tmp / "bake.json").string()) +
                           " --strict");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  int springs = 0, resampled = 0;
  for (const char* stem : {"demo", "spring_keys5"}) {
    const nlohmann::json rep = read_json(tmp / "baked" / (std::string(stem) + ".report.json"));
    for (const nlohmann::json& n : rep["files"][0]["nodes"]) {
      const bool marked = n["name"] == "Sway";
      EXPECT_EQ(n["model"], marked ? "spring" : "resample") << n["name"];
      EXPECT_EQ(n["settings"]["method"], marked ? "spring" : "resample") << n["name"];
      (marked ? springs : resampled)++;
    }
  }
  EXPECT_EQ(springs, 1);
  EXPECT_EQ(resampled, 3);  // Spring, Bounce and spring_keys5's Mass
  // The resampled nodes reproduce their input curves; the marked one was fitted (dense samples off the keys'
  // straight lines).
  const Loaded in = load(lib / "demo.gltf"), baked = load(tmp / "baked" / "demo.gltf");
  for (const char* name : {"Spring", "Bounce"}) {
    const gltf::Track* a = find_track(in, name, gltf::Path::translation);
    const gltf::Track* b = find_track(baked, name, gltf::Path::translation);
    ASSERT_TRUE(a && b) << name;
    for (double t : b->times) EXPECT_LE(distance(gltf::evaluate(*a, t), gltf::evaluate(*b, t)), kResample) << name;
  }
  const gltf::Track* a = find_track(in, "Sway", gltf::Path::translation);
  const gltf::Track* b = find_track(baked, "Sway", gltf::Path::translation);
  ASSERT_TRUE(a && b);
  double off = 0;
  for (double t : b->times) off = std::max(off, distance(gltf::evaluate(*a, t), gltf::evaluate(*b, t)));
  EXPECT_GT(off, 1e-2);  // the spring bends between keys; the key interpolant is straight
}


// ---- rotational springs on testdata/torsion.gltf.

// The acceptance bound for the single-axis oscillator, as played (rad).
constexpr double kTorsionSingle = 1e-3;
// A written rotation key against the analytic truth: float32 rounding of the stored and the written
// quaternion (rad).
constexpr double kRotationKeyHit = 1e-6;
// A written rotation key against the input file's key (rad): "keys exact".
constexpr double kRotationKeyExact = 1e-9;
// Validator-grade unit length of every written quaternion (float32 rounding only).
constexpr double kUnitLength = 1e-6;

struct RotationMotion {
  const char* node;
  td::Quat (*rotation)(double);
  td::Keys keys;
  double bound;  // rad, between keys
};

void expect_torsion_baked(const std::string& output_args) {
  TempDir tmp;
  const fs::path out = tmp / "torsion.glb";
  // Zero damping (the default) cannot follow a decaying motion: the damped node learns its damping.
  const fs::path config = tmp / "config.json";
  spit(config, R"({"nodes": {"Damped": {"learn-damping": true}}})");
  const RunResult r = bake(quote(testdata("torsion.gltf").string()) + " -o " + quote(out.string()) + " --config " +
                           quote(config.string()) + " --paths rotation --method spring --plots " +
                           quote((tmp / "plots").string()) + " " + output_args);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Loaded in = load(testdata("torsion.gltf")), baked = load(out);
  double damped_amplitude = 0;
  for (int i = 0; i <= kDenseSamples; ++i) {
    const td::Vec3 x = td::torsion_damped.position(td::torsion_damped_keys.t1 * i / kDenseSamples);
    damped_amplitude = std::max(damped_amplitude, std::sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]));
  }
  const std::vector<RotationMotion> motions = {
      {"Single", td::torsion_rotation, td::torsion_keys, kTorsionSingle},
      {"Flipped", td::torsion_rotation, td::torsion_keys, kTorsionSingle},
      {"Cubic", td::torsion_rotation, td::torsion_keys, kTorsionSingle},
      {"Damped", td::torsion_damped_rotation, td::torsion_damped_keys, kBetweenKeys * damped_amplitude},
  };
  for (const RotationMotion& m : motions) {
    SCOPED_TRACE(std::string(m.node) + " " + output_args);
    const gltf::Track* t = find_track(baked, m.node, gltf::Path::rotation);
    ASSERT_NE(t, nullptr);
    EXPECT_GT(t->key_count(), m.keys.count);
    double worst_key = 0, worst_between = 0;
    for (int k = 0; k < m.keys.count; ++k)
      worst_key = std::max(worst_key, rotation_angle(gltf::evaluate(*t, m.keys.time(k)), vec(m.rotation(m.keys.time(k)))));
    // Against the file's own (float32) keys the written keys are exact: 1e-9 rad. The analytic
    // truth above is 2.9e-7 rad from them by the input's float32 storage alone.
    const gltf::Track* keyed = find_track(in, m.node, gltf::Path::rotation);
    ASSERT_NE(keyed, nullptr);
    for (int k = 0; k < keyed->key_count(); ++k) {
      const double tk = keyed->times[static_cast<std::size_t>(k)];
      EXPECT_LE(rotation_angle(gltf::evaluate(*t, tk), gltf::evaluate(*keyed, tk)), kRotationKeyExact) << "key " << k;
    }
    for (int i = 0; i <= kDenseSamples; ++i) {
      const double ti = m.keys.t0 + (m.keys.t1 - m.keys.t0) * i / kDenseSamples;
      worst_between = std::max(worst_between, rotation_angle(gltf::evaluate(*t, ti), vec(m.rotation(ti))));
    }
    EXPECT_LE(worst_key, kRotationKeyHit);
    EXPECT_LE(worst_between, m.bound);
    // Unit quaternions, each on the same side as the one before: a player's slerp between written samples
    // takes the short way, which is the fitted curve's way (no spin).
    for (int k = 0; k < t->key_count(); ++k) {
      const double* q = &t->values[static_cast<size_t>(4 * k)];
      EXPECT_NEAR(std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]), 1.0, kUnitLength) << k;
      if (k) {
        EXPECT_GT(q[0] * q[-4] + q[1] * q[-3] + q[2] * q[-2] + q[3] * q[-1], 0.0) << k;
      }
    }
    std::printf("  observed torsion %-8s %s: key miss %.2e rad, between keys %.2e rad, %d samples\n", m.node,
                output_args.c_str(), worst_key, worst_between, t->key_count());
  }
  // STEP rotations stay STEP and keep their curve.
  const gltf::Track* step = find_track(baked, "Stepped", gltf::Path::rotation);
  const gltf::Track* step_in = find_track(in, "Stepped", gltf::Path::rotation);
  ASSERT_TRUE(step && step_in);
  EXPECT_EQ(step->interpolation, gltf::Interpolation::step);
  for (int i = 0; i <= kDenseSamples; ++i) {
    const double ti = td::torsion_keys.t1 * i / kDenseSamples;
    EXPECT_LE(distance(gltf::evaluate(*step, ti), gltf::evaluate(*step_in, ti)), kResample) << ti;
  }
  const nlohmann::json rep = read_json(fs::path(out).replace_extension(".report.json"));
  int torsion = 0;
  for (const auto& n : rep["files"][0]["nodes"]) {
    if (n["model"] != "torsion") continue;
    ++torsion;
    // EXR layers <node>_rotation.<term>; plots of the rotation vector beside them.
    EXPECT_EQ(n["layer"], n["name"].get<std::string>() + "_rotation") << n.dump();
    EXPECT_TRUE(fs::exists(n["plot"].get<std::string>())) << n.dump();
    EXPECT_EQ(n["parameters"]["anchor"]["value"].size(), 4u) << n.dump();
  }
  EXPECT_EQ(torsion, 4) << rep.dump();
  expect_validator_clean(out, testdata("torsion.gltf"));
}

// Observed (seed 1, defaults): keys within 2.9e-7 rad (float32); between keys the 120-degree single-axis
// nodes 8.4e-4 rad LINEAR, 8.5e-4 (6.1e-4 with tangents) cubic in 46-53 knots; Damped 3.3e-4 rad = 0.24 %
// of its amplitude.
TEST(RotationBake, TorsionLinearFollowsTheAnalyticRotation) { expect_torsion_baked(""); }
TEST(RotationBake, TorsionCubicFollowsTheAnalyticRotation) { expect_torsion_baked("--output cubic --tolerance 1e-4"); }

// Rotation plots: --plots writes, per rotation track, the rotation vector about the reported
// anchor against time per axis; its baked curves are the written samples, computed here independently
// (log map of anchor^-1 q, by hand) from the baked file at a few samples.
TEST(RotationBake, PlotsShowTheRotationVectorAgainstTime) {
  TempDir tmp;
  const fs::path out = tmp / "torsion.glb", plots = tmp / "plots";
  const RunResult r = bake(quote(testdata("torsion.gltf").string()) + " -o " + quote(out.string()) +
                           " --nodes Single --paths rotation --plots " + quote(plots.string()));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json rep = read_json(fs::path(out).replace_extension(".report.json"));
  const nlohmann::json* node = nullptr;
  for (const auto& n : rep["files"][0]["nodes"])
    if (n["name"] == "Single") node = &n;
  ASSERT_NE(node, nullptr) << rep.dump();
  const std::string svg = slurp((*node)["plot"].get<std::string>());
  ASSERT_EQ(svg.rfind("<?xml", 0), 0u);
  EXPECT_NE(svg.find("</svg>"), std::string::npos);
  if (run("command -v xmllint").exit_code == 0) {
    const RunResult lint = run("xmllint --noout " + quote((*node)["plot"].get<std::string>()));
    EXPECT_EQ(lint.exit_code, 0) << lint.err;
  }
  const std::vector<double> a = (*node)["parameters"]["anchor"]["value"].get<std::vector<double>>();
  ASSERT_EQ(a.size(), 4u);
  const Loaded baked = load(out);
  const gltf::Track* t = find_track(baked, "Single", gltf::Path::rotation);
  ASSERT_NE(t, nullptr);
  // theta of sample k: r = conj(anchor) q as (x, y, z, w), on the w >= 0 side, theta = 2 atan2(|v|, w) v / |v|.
  auto theta = [&](int k) {
    const double* q = &t->values[static_cast<size_t>(4 * k)];
    const double w0 = a[3], x0 = -a[0], y0 = -a[1], z0 = -a[2];
    double v[3] = {w0 * q[0] + x0 * q[3] + y0 * q[2] - z0 * q[1], w0 * q[1] - x0 * q[2] + y0 * q[3] + z0 * q[0],
                   w0 * q[2] + x0 * q[1] - y0 * q[0] + z0 * q[3]};
    double w = w0 * q[3] - x0 * q[0] - y0 * q[1] - z0 * q[2];
    if (w < 0) w = -w, v[0] = -v[0], v[1] = -v[1], v[2] = -v[2];
    const double s = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    const double f = s > 0 ? 2 * std::atan2(s, w) / s : 2;
    return std::array<double, 3>{f * v[0], f * v[1], f * v[2]};
  };
  const char* names[3] = {"x", "y", "z"};
  for (int j = 0; j < 3; ++j) {
    SCOPED_TRACE(names[j]);
    const std::regex re(std::string("<polyline class=\"baked ") + names[j] + "\" points=\"([^\"]*)\"");
    std::smatch m;
    ASSERT_TRUE(std::regex_search(svg, m, re));
    std::vector<std::pair<double, double>> pts;
    std::istringstream in(m[1].str());
    for (std::string p; in >> p;) pts.emplace_back(std::stod(p.substr(0, p.find(','))), std::stod(p.substr(p.find(',') + 1)));
    ASSERT_EQ(pts.size(), static_cast<size_t>(t->key_count()));
    for (int k : {0, t->key_count() / 3, t->key_count() / 2, t->key_count() - 1}) {
      EXPECT_NEAR(pts[static_cast<size_t>(k)].first, t->times[static_cast<size_t>(k)], 1e-7) << k;
      EXPECT_NEAR(pts[static_cast<size_t>(k)].second, theta(k)[static_cast<size_t>(j)], 1e-6) << k;
    }
  }
  // A dot per key and axis.
  int dots = 0;
  for (size_t at = svg.find("class=\"key "); at != std::string::npos; at = svg.find("class=\"key ", at + 1)) ++dots;
  EXPECT_EQ(dots, 3 * td::torsion_keys.count);
}

}  // namespace
}  // namespace pinnbake::test::cli

namespace pinnbake::test::cli {
namespace {

namespace td = pinnbake::testdata;

// The report entry of the node named `name`.
nlohmann::json report_node(const nlohmann::json& rep, const std::string& name) {
  for (const auto& n : rep["files"][0]["nodes"])
    if (n["name"] == name) return n;
  ADD_FAILURE() << name << " not in the report";
  return nlohmann::json::object();
}

// Per component, how often the curve turns back (its derivative changes sign), at kDeviationFps frames
// over [t0, t1]; a component that moves less than `still` over the clip does not count. For rotation tracks
// the component is the signed angle about `axis` from the first sample.
int reversals(const gltf::Track& t, double t0, double t1, const Eigen::Vector3d& axis, double still) {
  std::vector<std::vector<double>> series(t.path == gltf::Path::rotation ? 1 : 3);
  std::vector<double> first;
  for (double time = t0; time <= t1 + 1e-9; time += 1.0 / 60) {
    const std::vector<double> v = gltf::evaluate(t, std::min(time, t1));
    if (t.path == gltf::Path::rotation) {
      if (first.empty()) first = v;
      // relative rotation first^-1 v, its signed angle about the axis
      const Eigen::Quaterniond a(first[3], first[0], first[1], first[2]), b(v[3], v[0], v[1], v[2]);
      Eigen::Quaterniond r = a.conjugate() * b;
      if (r.w() < 0) r.coeffs() *= -1;
      series[0].push_back(2 * std::atan2(r.vec().dot(axis), r.w()));
    } else {
      for (int c = 0; c < 3; ++c) series[static_cast<size_t>(c)].push_back(v[static_cast<size_t>(c)]);
    }
  }
  // A turn counts once the curve has come back from its last extreme by more than `still`: float32
  // samples and a trained curve's last digits do not turn anything.
  int turns = 0;
  for (const std::vector<double>& s : series) {
    const auto [lo, hi] = std::minmax_element(s.begin(), s.end());
    if (*hi - *lo < still) continue;
    int sign = 0;
    double extreme = s.front();
    for (double v : s) {
      if (sign >= 0 && v >= extreme) extreme = v;
      else if (sign <= 0 && v <= extreme) extreme = v;
      if (std::abs(v - extreme) <= still) continue;
      const int now = v < extreme ? 1 : -1;  // back from a maximum: now going down
      if (sign != 0 && now != -sign) ++turns;
      sign = v > extreme ? 1 : -1;
      extreme = v;
    }
  }
  return turns;
}

// testdata/few_keys.gltf baked with translations and rotations through the springs: every track whose keys
// cannot determine a stiffness has it held (the report says so) and turns back exactly as often as its
// original curve, no more (a lid keyed 180 degrees apart turns once, the way playback slerps it, and does not
// spin); the stiff spring keyed 5 times over 4 s keeps its oscillation, within 1e-5 of its amplitude of the
// analytic truth where the keys' straight lines miss it by 77 %; the 400-key track is kept bit-identical.
// Closed-form paths but FewEase2 and FewSwing2 (CUBICSPLINE, trained). Fails with the held parameters
// learned (the lid then spins by up to 179 degrees, FewTurn3 turns back by 64 degrees).
TEST(FewKeysBake, NoTurnTheKeysDoNotShowAndTheHeldParametersReported) {
  TempDir tmp;
  const fs::path in = testdata("few_keys.gltf"), out = tmp / "few.glb";
  const RunResult r = bake(quote(in.string()) + " -o " + quote(out.string()) + " --paths translation,rotation");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  expect_validator_clean(out, in);
  const nlohmann::json rep = read_json(tmp / "few.report.json");
  const Loaded a = load(in), b = load(out);
  const Eigen::Vector3d axis(td::few_axis[0], td::few_axis[1], td::few_axis[2]);
  for (const char* name : {"FewLift2", "FewDrift2", "FewHop3", "FewEase2", "FewLid2", "FewNod2", "FewTurn3", "FewSwing2"}) {
    SCOPED_TRACE(name);
    const nlohmann::json n = report_node(rep, name);
    const gltf::Path path = n["path"] == "rotation" ? gltf::Path::rotation : gltf::Path::translation;
    const gltf::Track* orig = find_track(a, name, path);
    const gltf::Track* baked = find_track(b, name, path);
    ASSERT_NE(orig, nullptr);
    ASSERT_NE(baked, nullptr);
    const bool cubic = orig->interpolation == gltf::Interpolation::cubic;
    // The trained CUBICSPLINE pair may stop at the iteration cap (training's own limits), never implausible.
    EXPECT_TRUE(n["status"] == "ok" || (cubic && n["status"] == "capped")) << n.dump();
    const std::string stiffness = n["path"] == "rotation" ? "torsion_stiffness" : "stiffness";
    // Two CUBICSPLINE keys hold 4 values per axis: the frequency is estimated and learned from them.
    EXPECT_EQ(n["parameters"][stiffness]["source"], cubic ? "learned" : "held") << n.dump();
    EXPECT_EQ(n["parameters"]["damping"]["source"], "held") << n.dump();
    EXPECT_EQ(n["solver"], cubic ? "trained" : "closed-form");
    const double t0 = orig->times.front(), t1 = orig->times.back();
    constexpr double still = 1e-3;  // m or rad
    EXPECT_EQ(reversals(*baked, t0, t1, axis, still), reversals(*orig, t0, t1, axis, still));
    // How far each moved from its keyed path: the in-betweens of a spring through few keys, never a spin.
    EXPECT_LT(n["max_deviation"]["fraction"].get<double>(), 0.3) << n.dump();
  }
  // The lid: within float32 rounding of the slerp between its keys as stored.
  EXPECT_LT(report_node(rep, "FewLid2")["max_deviation"]["value"].get<double>(), 1e-4 * 180 / M_PI);  // 1e-4 rad, in deg
  // Stiff5: the keys sample the oscillation, which is estimated and followed.
  const nlohmann::json stiff = report_node(rep, "FewStiff5");
  EXPECT_EQ(stiff["parameters"]["omega"]["source"], "estimated");
  EXPECT_NEAR(stiff["parameters"]["omega"]["value"].get<double>(), td::few_stiff.omega, 1e-4);
  const gltf::Track* s5 = find_track(b, "FewStiff5", gltf::Path::translation);
  ASSERT_NE(s5, nullptr);
  double worst = 0, amplitude = 0;
  for (double t = 0; t <= 4; t += 1.0 / 240) {
    const std::vector<double> want = vec(td::few_stiff.position(t));
    worst = std::max(worst, distance(gltf::evaluate(*s5, t), want));
    amplitude = std::max(amplitude, distance(want, {0, 0, 0}));
  }
  // LINEAR output at 60 fps: the chords between frames bound the error (omega^2 A h^2 / 8 = 2.9e-4 A).
  EXPECT_LT(worst / amplitude, 4e-4);
  // Dense: the input sampler passes through bit-identical.
  const nlohmann::json dense = report_node(rep, "FewDense");
  EXPECT_EQ(dense["status"], "kept");
  const gltf::Track* d0 = find_track(a, "FewDense", gltf::Path::translation);
  const gltf::Track* d1 = find_track(b, "FewDense", gltf::Path::translation);
  ASSERT_NE(d1, nullptr);
  EXPECT_EQ(d0->times, d1->times);
  EXPECT_EQ(d0->values, d1->values);
  std::printf("  observed moved (fraction of extent):");
  for (const auto& n : rep["files"][0]["nodes"])
    if (!n["max_deviation"].is_null()) std::printf(" %s %.3g", n["name"].get<std::string>().c_str(), n["max_deviation"]["fraction"].get<double>());
  std::printf("\n");
}

// --max-deviation at both ends of its default: the most a physical motion of the tests moves from its
// LINEAR original (FewStiff5, the spring keyed 5 times over 4 s) stays below it, a spin between two keys (the
// lid with a torsion constant given that turns it a whole extra turn: the old estimate's choice) goes beyond
// it and is kept as it was, status implausible, a warning naming the node; --strict fails on it (exit 4).
TEST(FewKeysBake, MaxDeviationKeepsAnImplausibleFitAndStrictFailsOnIt) {
  TempDir tmp;
  const fs::path in = testdata("few_keys.gltf"), out = tmp / "few.glb";
  ASSERT_EQ(bake(quote(in.string()) + " -o " + quote(out.string()) + " --nodes FewStiff5").exit_code, 0);
  const double stiff = report_node(read_json(tmp / "few.report.json"), "FewStiff5")["max_deviation"]["fraction"];
  EXPECT_LT(stiff, pinnbake::bake::kDefaultMaxDeviation);
  // kappa = (2 pi / 1.25 s)^2 for the unit inertia: one whole oscillation between the keys.
  const std::string spin = " --paths rotation --nodes FewLid2 --learn-stiffness off --torsion-stiffness 25.266";
  const RunResult r = bake(quote(in.string()) + " -o " + quote(out.string()) + spin);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json spun = read_json(tmp / "few.report.json");
  EXPECT_NE(spun["files"][0]["warnings"].dump().find("'FewLid2': the fitted curve moved"), std::string::npos) << spun.dump();
  const nlohmann::json lid = report_node(spun, "FewLid2");
  EXPECT_EQ(lid["status"], "implausible");
  EXPECT_GT(lid["max_deviation"]["fraction"].get<double>(), pinnbake::bake::kDefaultMaxDeviation);
  EXPECT_EQ(lid["parameters"]["torsion_stiffness"]["source"], "given");
  const Loaded input = load(in), output = load(out);
  const gltf::Track* a = find_track(input, "FewLid2", gltf::Path::rotation);
  const gltf::Track* b = find_track(output, "FewLid2", gltf::Path::rotation);
  ASSERT_NE(b, nullptr);
  EXPECT_EQ(a->times, b->times);
  EXPECT_EQ(a->values, b->values);
  EXPECT_EQ(bake(quote(in.string()) + " -o " + quote(out.string()) + spin + " --strict").exit_code, 4);
  // Tightened below what the stiff spring moves, the setting flags it too.
  const RunResult tight = bake(quote(in.string()) + " -o " + quote(out.string()) + " --nodes FewStiff5 --max-deviation 0.1");
  EXPECT_EQ(report_node(read_json(tmp / "few.report.json"), "FewStiff5")["status"], "implausible") << tight.err;
  std::printf("  observed FewStiff5 moved %.3g of its extent, the spun lid %.3g (default --max-deviation %g)\n", stiff,
              lid["max_deviation"]["fraction"].get<double>(), pinnbake::bake::kDefaultMaxDeviation);
}

}  // namespace
}  // namespace pinnbake::test::cli
