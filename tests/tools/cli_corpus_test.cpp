// The corpus (tools/corpus.h: keys on no single spring, what animators key) as a user bakes it and a
// viewer plays it: each group of tracks that shares the bake's settings is written as a glTF (a node per
// track, LINEAR input, CUBICSPLINE where the kind has tangents), baked by the CLI with the default fit and
// CUBICSPLINE output within kOutputTolerance, and played by three.js (tests/js/playback.mjs). What three
// plays is judged against the oracle's optimum of the same objective (fit/oracle.h: its own search over
// stiffness, damping and a learned anchor, then its curve at those values on kOracleCells), computed from
// the keys as the file holds them (float32); the report's learned stiffness and damping against the
// oracle's. Path: trained (variable projection), checked per node in the report.
#include <gtest/gtest.h>

#include <algorithm>

#include "../../tools/corpus.h"
#include "cli_util.h"
#include "fit/oracle.h"
#include "fit/problem.h"
#include "physics/torsion.h"

namespace pinnbake::test::cli {
namespace {

// The corpus's acceptance: in units of a track's extent S (fit/problem.h Scaling), radians on rotations.
constexpr double kAcceptance = 1e-4;
// Cubic output within this of the fitted curve (scene units, radians): far below the acceptance on the
// smallest extent here (0.26 rad), so what three plays is the fit.
constexpr double kOutputTolerance = 1e-6;
// The oracle's curve grid: its default (2048 cells) is itself up to 1.6e-4 off on the stiffest tracks.
constexpr int kOracleCells = 8192;
// Times each track is played at.
constexpr int kPlayTimes = 400;

// The learned stiffness relative to the oracle's, and the damping's distance as a fraction of critical
// damping (2 omega T, at least 1: the oracle's damping is near 0 on many tracks), both within 1e-3.
constexpr double kPhysicsAcceptance = 1e-3;

struct Group {
  std::string name, options;
  std::vector<corpus::Track> tracks;
};

float f32(double x) { return static_cast<float>(x); }

// A glTF with one node per track (named as it), each animated on translation or rotation in a clip of its
// own (a clip spans its longest track: a shorter one would hold its end pose there, another objective);
// the buffer beside it. Rotation tracks' keys are q = exp(theta / 2) (physics/torsion.h), tangents dq/dt.
void write_group(const Group& g, const fs::path& gltf) {
  std::string bin;
  nlohmann::json nodes = nlohmann::json::array(), views = nlohmann::json::array(), accessors = nlohmann::json::array(),
                 animations = nlohmann::json::array();
  auto add = [&](const std::vector<float>& v, const char* type, int count, bool bounds) {
    while (bin.size() % 4) bin.push_back('\0');
    views.push_back({{"buffer", 0}, {"byteOffset", bin.size()}, {"byteLength", 4 * v.size()}});
    bin.append(reinterpret_cast<const char*>(v.data()), 4 * v.size());
    nlohmann::json a = {{"bufferView", views.size() - 1}, {"componentType", 5126}, {"count", count}, {"type", type}};
    if (bounds) a["min"] = {*std::min_element(v.begin(), v.end())}, a["max"] = {*std::max_element(v.begin(), v.end())};
    accessors.push_back(a);
    return static_cast<int>(accessors.size()) - 1;
  };
  for (const corpus::Track& tr : g.tracks) {
    const bool cubic = tr.problem.keys.front().velocity.has_value();
    std::vector<float> t, out;
    for (const fit::Key& k : tr.problem.keys) {
      t.push_back(f32(k.time));
      Eigen::Vector4d value, rate = Eigen::Vector4d::Zero();
      if (tr.rotation) {
        const Eigen::Quaterniond q = physics::rotation_exp(*k.position);
        value = q.coeffs();  // x, y, z, w
        if (cubic) rate = physics::rotation_exp_jacobian(*k.position) * *k.velocity;
      } else {
        value.head<3>() = *k.position;
        if (cubic) rate.head<3>() = *k.velocity;
      }
      const int n = tr.rotation ? 4 : 3;
      // CUBICSPLINE: in-tangent, value, out-tangent per key, the tangents d/dt (glTF scales them by the interval).
      if (cubic)
        for (int i = 0; i < n; ++i) out.push_back(f32(rate[i]));
      for (int i = 0; i < n; ++i) out.push_back(f32(value[i]));
      if (cubic)
        for (int i = 0; i < n; ++i) out.push_back(f32(rate[i]));
    }
    const int keys = static_cast<int>(t.size());
    const int input = add(t, "SCALAR", keys, true);
    const int output = add(out, tr.rotation ? "VEC4" : "VEC3", cubic ? 3 * keys : keys, false);
    animations.push_back({{"name", tr.name},
                          {"samplers", {{{"input", input}, {"output", output}, {"interpolation", cubic ? "CUBICSPLINE" : "LINEAR"}}}},
                          {"channels", {{{"sampler", 0}, {"target", {{"node", nodes.size()}, {"path", tr.rotation ? "rotation" : "translation"}}}}}}});
    nodes.push_back({{"name", tr.name}});
  }
  std::vector<int> roots(nodes.size());
  for (std::size_t i = 0; i < roots.size(); ++i) roots[i] = static_cast<int>(i);
  const fs::path bin_path = fs::path(gltf).replace_extension(".bin");
  spit(bin_path, bin);
  const nlohmann::json j = {{"asset", {{"version", "2.0"}}},
                            {"scene", 0},
                            {"scenes", {{{"nodes", roots}}}},
                            {"nodes", nodes},
                            {"buffers", {{{"byteLength", bin.size()}, {"uri", bin_path.filename().string()}}}},
                            {"bufferViews", views},
                            {"accessors", accessors},
                            {"animations", animations}};
  spit(gltf, j.dump());
}

// The track's keys as the file holds them (float32; rotations back through the log map, their tangents
// through its derivative, as the CLI reads them).
fit::Problem as_written(const corpus::Track& tr) {
  fit::Problem p;
  p.start = f32(tr.problem.keys.front().time);
  p.end = f32(tr.problem.keys.back().time);
  for (const fit::Key& k : tr.problem.keys) {
    fit::Key w;
    w.time = f32(k.time);
    if (tr.rotation) {
      const Eigen::Quaterniond q(physics::rotation_exp(*k.position).coeffs().cast<float>().cast<double>());
      w.position = physics::rotation_log(q);
      if (k.velocity) {
        const Eigen::Vector4d dq = (physics::rotation_exp_jacobian(*k.position) * *k.velocity).cast<float>().cast<double>();
        w.velocity = physics::rotation_vector_rate(Eigen::Quaterniond::Identity(), *w.position, dq);
      }
    } else {
      w.position = k.position->cast<float>().cast<double>();
      if (k.velocity) w.velocity = k.velocity->cast<float>().cast<double>();
    }
    p.keys.push_back(w);
  }
  return p;
}

class CliCorpus : public ::testing::Test {
 protected:
  void SetUp() override { PINNBAKE_SKIP_UNLESS(have_node_tools(), "node or three.js missing in " << PINNBAKE_JS_DIR << ": no playback"); }
  TempDir tmp_;
};

// Two tracks of every translation kind and one of every rotation kind, in three bakes (the default
// settings, rotations baked too; gravity; a learned anchor). Fails where a trained curve as three plays it
// is off the oracle's optimum by more than the acceptance, where the learned physics is off the oracle's,
// or where a node is not trained by variable projection or not ok (capped, kept as implausible). With
// --optimizer lbfgs it fails on 9 of the 16 (up to 0.22 rad). The default LINEAR output at 60 fps fails
// too, by its own interpolation error (up to 2e-2 of the extent on the fastest track here): cubic output
// is what carries the fit's accuracy into the file (docs/cli.md).
TEST_F(CliCorpus, ThreePlaysTrainedCorpusTracksOnTheOracleOptimum) {
  std::vector<Group> groups = {{"default", " --paths translation,rotation", {}}, {"gravity", " --gravity 0,-9.81,0", {}}, {"anchor", " --anchor learned", {}}};
  for (corpus::Track& tr : corpus::tracks(2, 1)) {
    Group& g = tr.learn_anchor ? groups[2] : tr.gravity[1] != 0 ? groups[1] : groups[0];
    g.tracks.push_back(std::move(tr));
  }
  std::vector<double> distances;
  for (const Group& g : groups) {
    SCOPED_TRACE(g.name);
    const fs::path in = tmp_ / (g.name + ".gltf"), out = tmp_ / (g.name + "_out.glb");
    write_group(g, in);
    const RunResult r = bake(quote(in.string()) + " -o " + quote(out.string()) + " --output cubic --tolerance " +
                             std::to_string(kOutputTolerance) + g.options);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const nlohmann::json nodes = read_json(tmp_ / (g.name + "_out.report.json"))["files"][0]["nodes"];
    ASSERT_EQ(nodes.size(), g.tracks.size());
    // Every track played at kPlayTimes + 1 times over its own clip, in one run of three.
    std::vector<double> times;
    for (const corpus::Track& tr : g.tracks)
      for (int i = 0; i <= kPlayTimes; ++i) times.push_back(f32(tr.problem.start) + (f32(tr.problem.end) - f32(tr.problem.start)) * i / kPlayTimes);
    const Playback played = play(out, times);
    for (std::size_t n = 0; n < g.tracks.size(); ++n) {
      const corpus::Track& tr = g.tracks[n];
      SCOPED_TRACE(tr.name);
      const auto it = std::find_if(nodes.begin(), nodes.end(), [&](const nlohmann::json& j) { return j["name"] == tr.name; });
      ASSERT_NE(it, nodes.end());
      const nlohmann::json& node = *it;
      EXPECT_EQ(node["status"], "ok");
      EXPECT_EQ(node["solver"], "trained");
      EXPECT_EQ(node["optimizer"], "variable-projection");
      EXPECT_TRUE(node["stop"] == "optimality" || node["stop"] == "gradient") << node["stop"];
      // The oracle: its own search from the keys as written over what the fit learned (a parameter the keys
      // cannot identify is held, fit/estimate.h, and the report says so), then its curve on the fine grid.
      const nlohmann::json& params = node["parameters"];
      const double omega = params["omega"]["value"].get<double>();
      const double gamma_per_s = params["damping"]["value"].get<double>() / params[tr.rotation ? "inertia" : "mass"]["value"].get<double>();
      const fit::Problem p = as_written(tr);
      const fit::Scaling sc = fit::make_scaling(p, Eigen::Vector3d::Zero());
      const std::vector<fit::UnitKey> keys = fit::unit_keys(p, sc);
      const double omega2 = omega * omega * sc.T * sc.T, gamma = gamma_per_s * sc.T;
      fit::OracleSpring os;
      os.omega2 = omega2, os.gamma = gamma;
      os.learn_omega = params["omega"]["learned"].get<bool>();
      os.learn_gamma = params["damping"]["learned"].get<bool>();
      os.learn_anchor = params["anchor"]["learned"].get<bool>();
      EXPECT_EQ(os.learn_anchor, tr.learn_anchor);
      os.anchor = sc.y(Eigen::Vector3d::Zero());  // the parent's origin (theta = 0: the rest rotation)
      os.gravity = Eigen::Vector3d(tr.gravity[0], tr.gravity[1], tr.gravity[2]) * (sc.T * sc.T / sc.S);
      const fit::Optimum best = fit::spring_optimum(keys, os);
      ASSERT_TRUE(best.valid);
      fit::OracleOptions fine;
      fine.cells = kOracleCells;
      const fit::Optimum curve = fit::spring_curve_at(keys, os, best, fine);
      ASSERT_TRUE(curve.valid);
      // The learned physics against the oracle's (an optimum at zero stiffness: the stiffness's distance
      // from it relative to 1).
      const double dk = std::abs(omega2 - best.omega2) / std::max(best.omega2, 1.0);
      const double dc = std::abs(gamma - best.gamma) / std::max(2 * std::sqrt(best.omega2), 1.0);
      EXPECT_LT(dk, kPhysicsAcceptance) << omega2 << " vs " << best.omega2;
      EXPECT_LT(dc, kPhysicsAcceptance) << gamma << " vs " << best.gamma;
      // What three plays against the oracle's curve.
      const nlohmann::json& track = played.nodes[std::to_string(n)][tr.rotation ? "rotation" : "translation"];
      double d = 0;
      for (int i = 0; i <= kPlayTimes; ++i) {
        const std::size_t at_time = n * (kPlayTimes + 1) + static_cast<std::size_t>(i);
        const std::vector<double> v = track[at_time].get<std::vector<double>>();
        const Eigen::Vector3d x = tr.rotation ? physics::rotation_log(Eigen::Quaterniond(v[3], v[0], v[1], v[2])) : Eigen::Vector3d(v[0], v[1], v[2]);
        d = std::max(d, (sc.y(x) - curve.at(sc.tau(times[at_time]))).norm());
      }
      // Rotations: the acceptance is in radians (d S), at most d here (their extents are below 1 rad).
      const double judged = tr.rotation ? d * sc.S : d;
      EXPECT_LT(judged, kAcceptance);
      std::printf("  observed %-20s three.js vs the oracle %.2e %s, stiffness %.1e, damping %.1e of critical\n", tr.name.c_str(), judged,
                  tr.rotation ? "rad" : "of S", dk, dc);
      distances.push_back(d);
    }
  }
  EXPECT_EQ(distances.size(), 16u);
}

}  // namespace
}  // namespace pinnbake::test::cli
