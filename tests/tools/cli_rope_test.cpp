// The rope acceptance, as three.js plays the output: the 8-node test chain (testdata/rope_chain.gltf)
// baked with --method rope, its nodes' world positions composed through the hierarchy from three.js's
// local transforms, against the reference integrator (physics/chain.h) driven by the input's top.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <png.h>

#include <regex>
#include <sstream>

#include "cli_util.h"
#include "diag/png.h"
#include "fit/rope_fit.h"
#include "gltf/evaluate.h"
#include "physics/chain.h"

namespace pinnbake::test::cli {
namespace {

constexpr double kStretchBound = 0.035;
constexpr double kLagBound = 0.1;  // relative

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
  const Playback p = play(dir / "out.glb", times);
  ASSERT_EQ(p.times.size(), times.size());
  std::vector<int> chain;  // nodes 1 .. N of the file, below Anchor
  for (int i = 1; i <= N; ++i) chain.push_back(i);
  const auto got = world_positions(p, chain);

  // The reference: the input's top as glTF plays it, the chain straight and moving with it at t = 0.
  const physics::TopMotion motion = [top](double t, Eigen::Vector3d* x, Eigen::Vector3d* v) {
    const auto a = gltf::evaluate(*top, t), ahead = gltf::evaluate(*top, t + kChainVelocityStep),
               behind = gltf::evaluate(*top, t - kChainVelocityStep);
    *x = Eigen::Vector3d(a[0], a[1], a[2]);
    *v = (Eigen::Vector3d(ahead[0], ahead[1], ahead[2]) - Eigen::Vector3d(behind[0], behind[1], behind[2])) / (2 * kChainVelocityStep);
  };
  physics::ChainSpec spec;
  spec.rest.assign(N - 1, testdata::rope_segment);
  spec.wave_speed = c;
  physics::ChainState start;
  const auto a0 = gltf::evaluate(*top, 0), a1 = gltf::evaluate(*top, kChainVelocityStep);
  const Eigen::Vector3d v0 = (Eigen::Vector3d(a1[0], a1[1], a1[2]) - Eigen::Vector3d(a0[0], a0[1], a0[2])) / kChainVelocityStep;
  for (int i = 0; i < N; ++i) {
    start.x.push_back(Eigen::Vector3d(a0[0], a0[1] - testdata::rope_segment * i, a0[2]));
    start.v.push_back(v0);
  }
  const ChainMiss miss = chain_miss(got, 0, spec, start, motion, times);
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
