// Helpers for the CLI tests (tests/tools/cli_*_test.cpp): run `pinnbake bake`, reload what it wrote
// with the gltf layer, check the Khronos validator, hash files with the system's sha256sum.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "core/text.h"
#include "gltf/evaluate.h"
#include "gltf/extract.h"
#include "gltf/load.h"
#include "gltf/scene.h"
#include "physics/chain.h"
#include "test_util.h"
#include "../../tools/testdata_motions.h"

namespace pinnbake::test::cli {

namespace fs = std::filesystem;

inline void spit(const fs::path& p, const std::string& bytes) {
  std::ofstream out(p, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

inline nlohmann::json read_json(const fs::path& p) { return nlohmann::json::parse(slurp(p)); }

// `pinnbake bake ARGS`, quiet, two workers (the test machine's cores are shared).
inline RunResult bake(const std::string& args) { return pinnbake("bake -q --jobs 2 " + args); }

// Exactly one line on stderr, as every pinnbake error promises.
inline bool one_line(const std::string& err) {
  return !err.empty() && err.back() == '\n' && std::count(err.begin(), err.end(), '\n') == 1;
}

struct Loaded {
  gltf::Asset asset;
  std::vector<gltf::Track> tracks;
};

inline Loaded load(const fs::path& p) {
  Loaded l;
  l.asset = gltf::load(p.string());
  l.tracks = gltf::extract_tracks(l.asset);
  return l;
}

inline int node_index(const Loaded& l, const std::string& name) {
  for (size_t i = 0; i < l.asset.model.nodes.size(); ++i)
    if (l.asset.model.nodes[i].name == name) return static_cast<int>(i);
  return -1;
}

// The track animating `node` along `path` in animation `animation` (-1: any); null when there is none.
inline const gltf::Track* find_track(const Loaded& l, int node, gltf::Path path, int animation = -1) {
  for (const gltf::Track& t : l.tracks)
    if (t.node == node && t.path == path && (animation < 0 || t.animation == animation)) return &t;
  return nullptr;
}
inline const gltf::Track* find_track(const Loaded& l, const std::string& name, gltf::Path path, int animation = -1) {
  return find_track(l, node_index(l, name), path, animation);
}

// A node's own translation, rotation (x, y, z, w) or scale, from its matrix or TRS as glTF composes it.
inline std::vector<double> rest_value(const tinygltf::Node& node, gltf::Path path) {
  const Eigen::Matrix4d m = gltf::local_matrix(node);
  const Eigen::Matrix3d a = m.topLeftCorner<3, 3>();
  const Eigen::Vector3d s = a.colwise().norm();
  if (path == gltf::Path::translation) return {m(0, 3), m(1, 3), m(2, 3)};
  if (path == gltf::Path::scale) return {s.x(), s.y(), s.z()};
  const Eigen::Quaterniond q(a * s.cwiseInverse().asDiagonal());
  return {q.x(), q.y(), q.z(), q.w()};
}

inline double distance(const std::vector<double>& a, const std::vector<double>& b) {
  double d2 = 0;
  for (size_t i = 0; i < a.size() && i < b.size(); ++i) d2 += (a[i] - b[i]) * (a[i] - b[i]);
  return std::sqrt(d2);
}
inline std::vector<double> vec(const testdata::Vec3& v) { return {v[0], v[1], v[2]}; }
inline std::vector<double> vec(const testdata::Quat& q) { return {q[0], q[1], q[2], q[3]}; }

// The angle (radians, in [0, pi]) between two rotations given as quaternions x, y, z, w of any length and
// sign, from |a - b| and |a + b| of the unit quaternions (accurate for tiny angles, unlike acos).
inline double rotation_angle(const std::vector<double>& a, const std::vector<double>& b) {
  const double na = std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2] + a[3] * a[3]);
  const double nb = std::sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2] + b[3] * b[3]);
  double d = 0, s = 0;
  for (int i = 0; i < 4; ++i) {
    d += (a[i] / na - b[i] / nb) * (a[i] / na - b[i] / nb);
    s += (a[i] / na + b[i] / nb) * (a[i] / na + b[i] / nb);
  }
  return 4 * std::atan2(std::sqrt(std::min(d, s)), std::sqrt(std::max(d, s)));
}

// Validator report of a file, cached for inputs that several tests check against.
inline ValidatorReport validator(const fs::path& file, bool cache = false) {
  static std::mutex m;
  static std::map<std::string, ValidatorReport> reports;
  if (!cache) return validate_with_khronos(file);
  std::lock_guard<std::mutex> lock(m);
  const std::string key = fs::absolute(file).string();
  auto it = reports.find(key);
  if (it == reports.end()) it = reports.emplace(key, validate_with_khronos(file)).first;
  return it->second;
}

// The validator passes `output` with 0 errors and no warning code that `input` did not have already.
// Without Node the check cannot run: the test fails in CI or is marked skipped (node_tools), never passes.
inline void expect_validator_clean(const fs::path& output, const fs::path& input) {
  if (!node_tools("the Khronos validator check of " + output.string())) return;
  const ValidatorReport out = validator(output);
  ASSERT_GE(out.errors, 0) << "validator did not run on " << output << ": " << out.raw;
  EXPECT_EQ(out.errors, 0) << output << ": " << out.raw;
  const ValidatorReport in = validator(input, true);
  ASSERT_GE(in.errors, 0) << "validator did not run on " << input << ": " << in.raw;
  const std::set<std::string> allowed(in.warning_codes.begin(), in.warning_codes.end());
  for (const std::string& code : out.warning_codes)
    EXPECT_TRUE(allowed.count(code)) << output << ": warning " << code << " that " << input << " did not have: " << out.raw;
}

// sha256sum(1), independent of the code under test.
inline std::string sha256sum(const fs::path& p) {
  const RunResult r = run("sha256sum " + quote(p.string()));
  return r.exit_code == 0 ? r.out.substr(0, 64) : "sha256sum failed: " + r.err;
}

// Files (not folders) in `dir`, by name.
inline std::set<std::string> files_in(const fs::path& dir) {
  std::set<std::string> names;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec))
    if (e.is_regular_file()) names.insert(e.path().filename().string());
  return names;
}

// Copies a testdata .gltf with its .bin (and any image) into `dir`.
inline fs::path copy_testdata(const std::string& name, const fs::path& dir) {
  const fs::path src = testdata(name);
  fs::copy_file(src, dir / name, fs::copy_options::overwrite_existing);
  if (src.extension() == ".gltf") {
    const nlohmann::json j = read_json(src);
    for (const char* list : {"buffers", "images"})
      if (j.contains(list))
        for (const auto& b : j[list])
          if (b.contains("uri") && b["uri"].get<std::string>().rfind("data:", 0) != 0)
            fs::copy_file(src.parent_path() / b["uri"].get<std::string>(), dir / b["uri"].get<std::string>(),
                          fs::copy_options::overwrite_existing);
  }
  return dir / name;
}

// Plays `file` with three.js (tests/js/playback.mjs) at `times`: per node its local TRS and weights.
struct Playback {
  std::vector<double> times;
  nlohmann::json nodes;  // "<node index>" -> {translation, rotation, scale, weights}: one entry per time
};

// A player's distance from the spec: the angle (rad) for rotations, else relative to the value's size (at
// least 1 scene unit).
inline double playback_distance(gltf::Path path, const std::vector<double>& got, const std::vector<double>& want) {
  if (path == gltf::Path::rotation) return rotation_angle(got, want);
  double scale = 1;
  for (double x : want) scale = std::max(scale, std::abs(x));
  return distance(got, want) / scale;
}

// Every node and path a player reports (`nodes`: "<node index>" -> {path: [one sample per time]}) that no
// (node, path) in `animated` drives must stay at the node's own transform: calls add(node, path, got, want)
// for each of those samples.
template <class Add>
void for_each_still_sample(const Loaded& l, const nlohmann::json& nodes, const std::set<std::pair<int, gltf::Path>>& animated,
                           Add add) {
  for (const auto& [key, paths] : nodes.items()) {
    const int node = std::stoi(key);
    for (gltf::Path path : {gltf::Path::translation, gltf::Path::rotation, gltf::Path::scale}) {
      if (animated.count({node, path})) continue;
      SCOPED_TRACE("still node " + key + " " + gltf::to_string(path));
      const std::vector<double> want = rest_value(l.asset.model.nodes.at(static_cast<size_t>(node)), path);
      for (const nlohmann::json& got : paths[gltf::to_string(path)]) add(node, path, got.get<std::vector<double>>(), want);
    }
  }
}

// "T0,T1,...", each time to the last bit: the players' command line.
inline std::string time_list(const std::vector<double>& times) {
  std::string list;
  for (double t : times) list += (list.empty() ? "" : ",") + format_number("%.17g", t);
  return list;
}

// Where the players are probed: T i / kPlaybackSamples for i = 0 .. kPlaybackSamples, T the end of the longest
// track (every clip plays from 0), and a quarter second past it (the players hold the last value).
constexpr int kPlaybackSamples = 37;  // t = T i / 37 rarely lands on a 60 fps frame or a key
inline std::vector<double> playback_times(const std::vector<gltf::Track>& tracks) {
  double end = 0;
  for (const gltf::Track& t : tracks) end = std::max(end, t.times.back());
  std::vector<double> times;
  for (int i = 0; i <= kPlaybackSamples; ++i) times.push_back(end * i / kPlaybackSamples);
  times.push_back(end + 0.25);
  return times;
}

inline Playback play(const fs::path& file, const std::vector<double>& times) {
  const std::string list = time_list(times);
  const auto script = fs::path(PINNBAKE_JS_SCRIPTS) / "playback.mjs";
  const RunResult r = run("PINNBAKE_JS_DIR=" + quote(PINNBAKE_JS_DIR) + " node " + quote(script.string()) + " " +
                          quote(fs::absolute(file).string()) + " " + list);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  Playback p;
  const nlohmann::json j = nlohmann::json::parse(r.out, nullptr, false);
  if (j.is_discarded()) {
    ADD_FAILURE() << "playback.mjs printed no JSON: " << r.out << r.err;
    return p;
  }
  p.times = j["times"].get<std::vector<double>>();
  p.nodes = j["nodes"];
  return p;
}

// World positions per played time of the nodes of `path` (a root's child first, each the child of the previous),
// composed through the hierarchy from three.js's local transforms as a viewer does (the root, Anchor, has no
// transform).
inline std::vector<std::vector<Eigen::Vector3d>> world_positions(const Playback& p, const std::vector<int>& path) {
  std::vector<std::vector<Eigen::Vector3d>> out(p.times.size());
  for (std::size_t j = 0; j < p.times.size(); ++j) {
    Eigen::Affine3d m = Eigen::Affine3d::Identity();
    for (int i : path) {
      const nlohmann::json& n = p.nodes[std::to_string(i)];
      const auto t = n["translation"][j].get<std::vector<double>>();
      const auto r = n["rotation"][j].get<std::vector<double>>();
      const auto s = n["scale"][j].get<std::vector<double>>();
      m = m * Eigen::Translation3d(t[0], t[1], t[2]) * Eigen::Quaterniond(r[3], r[0], r[1], r[2]) *
          Eigen::Scaling(s[0], s[1], s[2]);
      out[j].push_back(m.translation());
    }
  }
  return out;
}

// World positions at `t` of the nodes of `path` (as world_positions) from the file's own tracks (the gltf
// layer's spec evaluation; a node without a track at its rest TRS), composed down from the root.
inline std::vector<Eigen::Vector3d> composed_positions(const Loaded& l, const std::vector<int>& path, double t) {
  std::vector<Eigen::Vector3d> out;
  Eigen::Affine3d m = Eigen::Affine3d::Identity();
  for (int i : path) {
    const tinygltf::Node& n = l.asset.model.nodes[static_cast<std::size_t>(i)];
    std::vector<double> tr = n.translation.empty() ? std::vector<double>{0, 0, 0} : n.translation;
    std::vector<double> r = n.rotation.empty() ? std::vector<double>{0, 0, 0, 1} : n.rotation;
    std::vector<double> s = n.scale.empty() ? std::vector<double>{1, 1, 1} : n.scale;
    if (const gltf::Track* k = find_track(l, i, gltf::Path::translation)) tr = gltf::evaluate(*k, t);
    if (const gltf::Track* k = find_track(l, i, gltf::Path::rotation)) r = gltf::evaluate(*k, t);
    if (const gltf::Track* k = find_track(l, i, gltf::Path::scale)) s = gltf::evaluate(*k, t);
    m = m * Eigen::Translation3d(tr[0], tr[1], tr[2]) * Eigen::Quaterniond(r[3], r[0], r[1], r[2]).normalized() *
        Eigen::Scaling(s[0], s[1], s[2]);
    out.push_back(m.translation());
  }
  return out;
}

// The acceptance for a chain as three.js plays it, compared at kChainFrameRate frames per second over
// the clip: the top on its motion, every node near the reference integrator. Velocities from differences of
// kChainVelocityStep, as the bake takes them (bake/rope.cpp).
constexpr double kChainFrameRate = 30;
constexpr double kChainTopTolerance = 1e-6;    // m
constexpr double kChainDistanceBound = 0.015;  // of the chain length
constexpr double kChainVelocityStep = 1e-6;    // s
inline std::vector<double> chain_frames(double clip) {
  std::vector<double> times;
  for (int k = 0; k <= static_cast<int>(clip * kChainFrameRate); ++k) times.push_back(k / kChainFrameRate);
  return times;
}

// A played chain against the reference integrator (physics/chain.h) from `start` at times.front(), its top
// driven by `top`: `got` holds world positions per time, the chain's nodes from index `first` on.
struct ChainMiss {
  double top = 0;       // the played top's largest distance from `top`'s motion, m
  double distance = 0;  // any node's largest distance from the integrator's, m
  std::vector<std::vector<Eigen::Vector3d>> reference;  // the integrator's positions per time and node
};
inline ChainMiss chain_miss(const std::vector<std::vector<Eigen::Vector3d>>& got, std::size_t first, const physics::ChainSpec& spec,
                            const physics::ChainState& start, const physics::TopMotion& top, const std::vector<double>& times) {
  ChainMiss m;
  for (const auto& s : physics::simulate_chain(spec, start, top, times.front(), times)) m.reference.push_back(s.x);
  for (std::size_t j = 0; j < times.size(); ++j) {
    Eigen::Vector3d x, v;
    top(times[j], &x, &v);
    m.top = std::max(m.top, (got[j][first] - x).norm());
    for (std::size_t i = 0; i < m.reference[j].size(); ++i) m.distance = std::max(m.distance, (got[j][first + i] - m.reference[j][i]).norm());
  }
  return m;
}

}  // namespace pinnbake::test::cli
