// The rope acceptance, as three.js plays the output: the 8-node test chain (testdata/rope_chain.gltf)
// baked with --method rope, its nodes' world positions composed through the hierarchy from three.js's
// local transforms, against the reference integrator (physics/chain.h) driven by the input's top.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <png.h>

#include <regex>
#include <set>
#include <sstream>

#include "cli_util.h"
#include "diag/png.h"
#include "fit/rope_fit.h"
#include "gltf/evaluate.h"
#include "physics/chain.h"
#include "physics/spring_bone.h"

namespace pinnbake::test::cli {
namespace {

constexpr double kStretchBound = 0.035;
constexpr double kLagBound = 0.1;  // relative

// The reference's top: the input's top as glTF plays it.
physics::TopMotion input_top(const gltf::Track& top) {
  return [&top](double t, Eigen::Vector3d* x, Eigen::Vector3d* v) {
    const auto a = gltf::evaluate(top, t), ahead = gltf::evaluate(top, t + kChainVelocityStep),
               behind = gltf::evaluate(top, t - kChainVelocityStep);
    *x = Eigen::Vector3d(a[0], a[1], a[2]);
    *v = (Eigen::Vector3d(ahead[0], ahead[1], ahead[2]) - Eigen::Vector3d(behind[0], behind[1], behind[2])) / (2 * kChainVelocityStep);
  };
}

// The reference's start: the chain straight and moving with the top at t = 0.
physics::ChainState input_start(const gltf::Track& top) {
  physics::ChainState start;
  const auto a0 = gltf::evaluate(top, 0), a1 = gltf::evaluate(top, kChainVelocityStep);
  const Eigen::Vector3d v0 = (Eigen::Vector3d(a1[0], a1[1], a1[2]) - Eigen::Vector3d(a0[0], a0[1], a0[2])) / kChainVelocityStep;
  for (int i = 0; i < testdata::rope_nodes; ++i) {
    start.x.push_back(Eigen::Vector3d(a0[0], a0[1] - testdata::rope_segment * i, a0[2]));
    start.v.push_back(v0);
  }
  return start;
}

// The test chain's nodes (1 .. rope_nodes of the file, below Anchor) at `times`, as three.js plays `glb`.
void play_chain(const fs::path& glb, const std::vector<double>& times, std::vector<std::vector<Eigen::Vector3d>>* got) {
  const Playback p = play(glb, times);
  ASSERT_EQ(p.times.size(), times.size());
  std::vector<int> chain;
  for (int i = 1; i <= testdata::rope_nodes; ++i) chain.push_back(i);
  *got = world_positions(p, chain);
}

// Bakes the test chain with the extra arguments and checks the playback against the integrator at wave
// speed c (m/s).
void expect_follows_integrator(const TempDir& dir, const std::string& args, double c) {
  const fs::path in = testdata("rope_chain.gltf");
  const RunResult r = bake(quote(in.string()) + " -o " + quote((dir / "out.glb").string()) + " --nodes RopeTop --method rope" + args);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  expect_validator_clean(dir / "out.glb", in);

  const Loaded input = load(in);
  const gltf::Track* top = find_track(input, "RopeTop", gltf::Path::translation);
  ASSERT_NE(top, nullptr);
  const int N = testdata::rope_nodes;
  const std::vector<double> times = chain_frames(testdata::rope_clip);
  std::vector<std::vector<Eigen::Vector3d>> got;
  ASSERT_NO_FATAL_FAILURE(play_chain(dir / "out.glb", times, &got));

  physics::ChainSpec spec;
  spec.rest.assign(N - 1, testdata::rope_segment);
  spec.wave_speed = c;
  const ChainMiss miss = chain_miss(got, 0, spec, input_start(*top), input_top(*top), times);
  const auto& ref = miss.reference;
  const double L = testdata::rope_segment * (N - 1), top_miss = miss.top, distance = miss.distance;
  double stretch = 0;
  for (std::size_t j = 0; j < times.size(); ++j)
    for (int s = 0; s + 1 < N; ++s)
      stretch = std::max(stretch, (got[j][static_cast<std::size_t>(s + 1)] - got[j][static_cast<std::size_t>(s)]).norm() / testdata::rope_segment - 1);
  const double lag = fit::rope_lag(got, times), ref_lag = fit::rope_lag(ref, times);
  std::printf("  observed rope_chain%s: top %.2g m, distance %.3f %% of length, stretch %.3f %%, lag %.4f s (integrator %.4f s)\n",
              args.c_str(), top_miss, 100 * distance / L, 100 * stretch, lag, ref_lag);
  EXPECT_LE(top_miss, kChainTopTolerance);
  EXPECT_LE(distance, kChainDistanceBound * L);
  EXPECT_LE(stretch, kStretchBound);
  EXPECT_NEAR(lag, ref_lag, kLagBound * ref_lag);
}

TEST(CliRope, TestChainFollowsTheIntegratorAsThreePlaysIt) {
  PINNBAKE_SKIP_UNLESS(have_node_tools(), "node or three.js missing in " << PINNBAKE_JS_DIR << ": no playback check");
  TempDir dir;
  expect_follows_integrator(dir, "", 50);
  const fs::path in = testdata("rope_chain.gltf");

  // The report lists the chain; the bytes do not depend on --jobs.
  const nlohmann::json rep = read_json(dir / "out.report.json");
  EXPECT_NE(rep.dump().find("RopeTop, RopeLink1, RopeLink2, RopeLink3, RopeLink4, RopeLink5, RopeLink6, RopeLink7"), std::string::npos);
  // Each of its nodes says how the chain's windows ended: 8 of 0.25 s over the 2 s clip, in order, none
  // at a cap; the chain's stop is one of theirs.
  for (const nlohmann::json& node : rep["files"][0]["nodes"]) {
    if (node["model"] != "rope") continue;
    ASSERT_EQ(node["windows"].size(), 8u) << node.dump();
    std::set<std::string> stops;
    for (std::size_t w = 0; w < 8; ++w) {
      const nlohmann::json& win = node["windows"][w];
      EXPECT_NEAR(win["start"].get<double>(), 0.25 * static_cast<double>(w), 1e-9);
      EXPECT_NEAR(win["end"].get<double>(), 0.25 * static_cast<double>(w + 1), 1e-9);
      EXPECT_GT(win["iterations"].get<int>(), 0);
      EXPECT_NE(win["stop"], "iterations");
      stops.insert(win["stop"].get<std::string>());
    }
    EXPECT_TRUE(stops.count(node["stop"].get<std::string>())) << node["stop"];
  }
  const RunResult again = pinnbake("bake -q --jobs 1 " + quote(in.string()) + " -o " + quote((dir / "again.glb").string()) +
                                   " --nodes RopeTop --method rope");
  ASSERT_EQ(again.exit_code, 0) << again.err;
  EXPECT_EQ(sha256sum(dir / "out.glb"), sha256sum(dir / "again.glb"));
}

// The stiffer ropes of the fit-level tests, as three.js plays them.
TEST(CliRope, StiffChainFollowsTheIntegratorAsThreePlaysIt) {
  PINNBAKE_SKIP_UNLESS(have_node_tools(), "node or three.js missing in " << PINNBAKE_JS_DIR << ": no playback check");
  TempDir dir;
  expect_follows_integrator(dir, " --wave-speed 150", 150);
}

TEST(CliRope, InextensibleChainFollowsTheIntegratorAsThreePlaysIt) {
  PINNBAKE_SKIP_UNLESS(have_node_tools(), "node or three.js missing in " << PINNBAKE_JS_DIR << ": no playback check");
  TempDir dir;
  expect_follows_integrator(dir, " --wave-speed inextensible", fit::kInextensibleWaveSpeed);
}

// CUBICSPLINE output ("LINEAR at --fps or CUBICSPLINE within --tolerance"): the refined samplers,
// as three.js plays them, hold the same bounds; every written sampler of the chain's bones is cubic.
TEST(CliRope, CubicOutputFollowsTheIntegratorAsThreePlaysIt) {
  PINNBAKE_SKIP_UNLESS(have_node_tools(), "node or three.js missing in " << PINNBAKE_JS_DIR << ": no playback check");
  TempDir dir;
  expect_follows_integrator(dir, " --output cubic", 50);
  const Loaded out = load(dir / "out.glb");
  int cubic = 0;
  for (const gltf::Track& t : out.tracks)
    if (t.path == gltf::Path::rotation) {
      EXPECT_EQ(t.interpolation, gltf::Interpolation::cubic) << t.where();
      ++cubic;
    }
  EXPECT_EQ(cubic, testdata::rope_nodes - 1);  // every bone but the last swings
}

// A sphere riding with the top (a config collider on RopeTop, bake/config.h) where the links lag behind its
// swing. The integrator with it (physics/spring_bone.h, the same physics) stays out and the free one passes
// through (the sphere is in the way); the bake, as three.js plays it, follows the integrator with the sphere
// within the acceptance bound, no played node is deeper in it than kColliderTolerance, nor is the fitted
// chain (the report's collider_depth). Fails when the config's collider does not reach the bake's
// integrator, its PINN or the output's projection.
TEST(CliRope, ConfigColliderKeepsTheSwungChainOut) {
  PINNBAKE_SKIP_UNLESS(have_node_tools(), "node or three.js missing in " << PINNBAKE_JS_DIR << ": no playback check");
  TempDir dir;
  const Eigen::Vector3d offset(-0.25, -1.25, 0);
  const double radius = 0.1;
  const nlohmann::json sphere = {{"offset", {offset.x(), offset.y(), offset.z()}}, {"radius", radius}};
  spit(dir / "cfg.json", nlohmann::json{{"colliders", {{{"node", "RopeTop"}, {"shape", {{"sphere", sphere}}}}}}}.dump());
  const fs::path in = testdata("rope_chain.gltf");
  const RunResult r = bake(quote(in.string()) + " -o " + quote((dir / "out.glb").string()) + " --nodes RopeTop --method rope --config " +
                           quote((dir / "cfg.json").string()));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  expect_validator_clean(dir / "out.glb", in);
  const nlohmann::json rep = read_json(dir / "out.report.json");
  const nlohmann::json& params = rep["files"][0]["nodes"][0]["parameters"];
  ASSERT_TRUE(params.contains("collider_depth")) << params.dump();
  const double fitted_depth = params["collider_depth"]["value"].get<double>();

  const Loaded input = load(in);
  const gltf::Track* top = find_track(input, "RopeTop", gltf::Path::translation);
  ASSERT_NE(top, nullptr);
  const int N = testdata::rope_nodes;
  const std::vector<double> times = chain_frames(testdata::rope_clip);
  std::vector<std::vector<Eigen::Vector3d>> got;
  ASSERT_NO_FATAL_FAILURE(play_chain(dir / "out.glb", times, &got));

  const physics::TopMotion motion = input_top(*top);
  auto bones = std::make_shared<physics::SpringBoneChain>();
  bones->joints.resize(static_cast<std::size_t>(N - 1));
  for (auto& j : bones->joints) j.colliders = {0};
  bones->frames.push_back([motion](double t, Eigen::Quaterniond* q, Eigen::Vector3d* o) {  // RopeTop only translates
    Eigen::Vector3d v;
    motion(t, o, &v);
    q->setIdentity();
  });
  physics::SpringBoneCollider col;
  col.offset = offset;
  col.radius = radius;
  bones->colliders = {col};
  physics::ChainSpec spec;
  spec.rest.assign(N - 1, testdata::rope_segment);
  const ChainMiss free = chain_miss(got, 0, spec, input_start(*top), motion, times);
  spec.external = [bones](double t, const physics::ChainState& st, std::vector<Eigen::Vector3d>* a) { bones->accelerations(t, st.x, st.v, a); };
  const ChainMiss miss = chain_miss(got, 0, spec, input_start(*top), motion, times);
  const auto deepest = [&](const std::vector<std::vector<Eigen::Vector3d>>& pos) {
    double d = 0;
    for (std::size_t j = 0; j < times.size(); ++j)
      for (int i = 1; i < N; ++i) d = std::max(d, bones->depth(times[j], i, pos[j][static_cast<std::size_t>(i)]));
    return d;
  };
  const double L = testdata::rope_segment * (N - 1);
  std::printf("  observed rope_chain with a sphere: free integrator %.1f mm into it, integrator %.3f mm, fitted %.3f mm, played %.3f mm; "
              "distance %.3f %% of length (the free integrator %.2f %%)\n",
              1000 * deepest(free.reference), 1000 * deepest(miss.reference), 1000 * fitted_depth, 1000 * deepest(got), 100 * miss.distance / L,
              100 * free.distance / L);
  EXPECT_GT(deepest(free.reference), 0.02);
  EXPECT_LE(deepest(miss.reference), physics::kColliderTolerance);
  EXPECT_GE(fitted_depth, 0);
  EXPECT_LE(fitted_depth, physics::kColliderTolerance);
  EXPECT_LE(deepest(got), physics::kColliderTolerance);
  EXPECT_LE(miss.distance, kChainDistanceBound * L);
  EXPECT_LE(miss.top, kChainTopTolerance);

  // A bad entry: exit 2, one line naming the config file and the entry, nothing written.
  spit(dir / "bad.json", R"({"colliders": [{"node": "RopeTop", "shape": {"sphere": {"radius": 0}}}]})");
  const RunResult bad = bake(quote(in.string()) + " -o " + quote((dir / "bad.glb").string()) + " --nodes RopeTop --method rope --config " +
                             quote((dir / "bad.json").string()));
  EXPECT_EQ(bad.exit_code, 2) << bad.err;
  EXPECT_TRUE(one_line(bad.err)) << bad.err;
  EXPECT_NE(bad.err.find((dir / "bad.json").string() + ": colliders[0]: shape.sphere.radius: expected a finite number > 0, got 0"), std::string::npos)
      << bad.err;
  EXPECT_FALSE(fs::exists(dir / "bad.glb"));
}

// Warnings: a fitted chain deeper in a collider than kColliderTolerance (here the bottom starts 3 mm inside
// a sphere, and the start state is exact), and a collider on a node the file does not have, each naming
// what it is about. Fails when either goes unsaid.
TEST(CliRope, ColliderWarningsNameTheChainAndTheEntry) {
  TempDir dir;
  spit(dir / "cfg.json", R"({"colliders": [{"node": "RopeTop", "shape": {"sphere": {"offset": [0, -1.75, 0], "radius": 0.003}}},
                                           {"node": "Nope", "shape": {"sphere": {"radius": 0.1}}}]})");
  const fs::path in = testdata("rope_chain.gltf");
  const RunResult r = pinnbake("bake --jobs 1 " + quote(in.string()) + " -o " + quote((dir / "out.glb").string()) +
                                " --nodes RopeTop --method rope --config " + quote((dir / "cfg.json").string()));  // not -q: the warnings
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("'RopeTop': the fitted chain enters a collider by 3 mm (more than 1 mm)"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find((dir / "cfg.json").string() + ": colliders[1]: no node named 'Nope' in " + in.string() + ": not used"), std::string::npos)
      << r.err;
}

TEST(CliRope, StrobePlotAndChainLayerShowTheBakedChain) {
  TempDir dir;
  const fs::path in = testdata("rope_chain.gltf");
  const RunResult r = bake(quote(in.string()) + " -o " + quote((dir / "out.glb").string()) + " --nodes RopeTop --method rope" +
                           " --lbfgs-iterations 150 --plots " + quote((dir / "plots").string()));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json rep = read_json(dir / "out.report.json");
  const std::string plot = rep["files"][0]["nodes"][0]["plot"].get<std::string>();
  EXPECT_EQ(fs::path(plot).filename(), "out.RopeTop.svg");
  // Regression: the report (and the page's table) said 0 keys for a keyed top: the chain's channels are
  // new, the keys are the top's.
  int top_keys = 0;
  for (const gltf::Track& t : load(in).tracks)
    if (t.node == 1) top_keys += t.key_count();
  ASSERT_GT(top_keys, 0);
  EXPECT_EQ(rep["files"][0]["nodes"][0]["keys"], top_keys);
  const std::string svg = slurp(plot);
  // Every frame's polyline: its time and world positions, read back and checked against the output.
  const Loaded out = load(dir / "out.glb");
  const int N = testdata::rope_nodes;
  std::vector<int> chain;
  for (int i = 1; i <= N; ++i) chain.push_back(i);
  const std::regex frame("<polyline class=\"frame\" data-time=\"([^\"]+)\" data-world=\"([^\"]+)\"");
  int frames = 0;
  std::vector<double> times;
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), frame); it != std::sregex_iterator(); ++it, ++frames) {
    const double t = std::stod((*it)[1]);
    times.push_back(t);
    std::vector<double> world;
    std::string list = (*it)[2];
    for (char& ch : list)
      if (ch == ',') ch = ' ';
    std::istringstream ss(list);
    for (double v; ss >> v;) world.push_back(v);
    ASSERT_EQ(world.size(), static_cast<std::size_t>(3 * N));
    const auto want = composed_positions(out, chain, t);
    for (int i = 0; i < N; ++i)
      for (int k = 0; k < 3; ++k)
        EXPECT_NEAR(world[static_cast<std::size_t>(3 * i + k)], want[static_cast<std::size_t>(i)][k], 1e-6) << "t " << t << " node " << i;
  }
  EXPECT_EQ(frames, 12);
  ASSERT_FALSE(times.empty());
  EXPECT_EQ(times.front(), 0);
  EXPECT_NEAR(times.back(), testdata::rope_clip, 1e-9);
  // The top's keys as red dots.
  const std::regex key("class=\"key\"");
  EXPECT_EQ(std::distance(std::sregex_iterator(svg.begin(), svg.end(), key), std::sregex_iterator()), testdata::rope_top_frames + 1);

  // diag names the chain layer; --png draws its three (t, u) maps below the history.
  const RunResult d = pinnbake("diag " + quote((dir / "out.loss.exr").string()) + " --png " + quote((dir / "png").string()));
  ASSERT_EQ(d.exit_code, 0) << d.err;
  EXPECT_NE(d.out.find("RopeTop.tu (time x 8 chain nodes): constitutive max"), std::string::npos) << d.out;
  const std::string png = slurp(dir / "png" / "out.loss.RopeTop.png");
  png_image image{};
  image.version = PNG_IMAGE_VERSION;
  ASSERT_TRUE(png_image_begin_read_from_memory(&image, png.data(), png.size())) << image.message;
  const auto layers = diag::read_loss_layers((dir / "out.loss.exr").string());
  ASSERT_EQ(layers.size(), 1u);
  EXPECT_EQ(static_cast<int>(image.height), diag::png_height(static_cast<int>(layers[0].terms.size()), 3));
  png_image_free(&image);
}

}  // namespace
}  // namespace pinnbake::test::cli
