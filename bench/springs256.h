// The bake benchmarks' 256 springs: node n oscillates at w = 1 + 0.37 (n mod 11) rad/s, keyed at 5
// evenly spaced times over 1.5 periods, about the parent's origin (x(t) = x0 cos wt + v0/w sin wt).
// Shared by bake_bench (the whole bake), fit_bench (per-node accuracy against this truth) and springs_gen
// (the scale bench's 1k / 10k-node files, bench/scale.sh).
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <filesystem>
#include <numbers>
#include <string>
#include <vector>

#include "gltf/synthetic.h"

namespace pinnbake::bench {

constexpr int kSprings = 256;
constexpr int kSpringKeys = 5;

struct SpringSpec {
  double w = 1, clip = 1;
  Eigen::Vector3d x0, v0;
  Eigen::Vector3d x(double t) const { return x0 * std::cos(w * t) + v0 / w * std::sin(w * t); }
  double key_time(int k) const { return clip * k / (kSpringKeys - 1); }
};

inline SpringSpec spring_spec(int n) {
  SpringSpec s;
  s.w = 1.0 + 0.37 * (n % 11);
  s.clip = 1.5 * 2 * std::numbers::pi / s.w;
  s.x0 = Eigen::Vector3d(1.0 + 0.01 * n, 0.5, -0.25);
  s.v0 = Eigen::Vector3d(0.0, 2.0, 1.0 + 0.005 * n);
  return s;
}

// A .gltf (with its .bin beside it) holding springs 0 .. nodes-1 under one root node "Anchor".
inline void write_springs(const std::filesystem::path& file, int nodes, const std::string& bin_name) {
  test::Gltf g;
  nlohmann::json root = {{"name", "Anchor"}, {"children", nlohmann::json::array()}};
  const int root_index = g.node(root);
  for (int n = 0; n < nodes; ++n) {
    const SpringSpec spec = spring_spec(n);
    std::vector<float> times, values;
    for (int k = 0; k < kSpringKeys; ++k) {
      const double t = spec.key_time(k);
      times.push_back(static_cast<float>(t));
      for (int j = 0; j < 3; ++j) values.push_back(static_cast<float>(spec.x(t)[j]));
    }
    const int in = g.times(times);
    const int out = g.accessor(g.view_of(values), test::FLOAT, "VEC3", kSpringKeys);
    const int node = g.node({{"name", "Mass" + std::to_string(n)}});
    g.doc["nodes"][root_index]["children"].push_back(node);
    g.animate(node, "translation", in, out);
  }
  g.doc["scenes"] = {{{"nodes", {root_index}}}};
  g.doc["scene"] = 0;
  g.write_external(file, bin_name);
}

}  // namespace pinnbake::bench
