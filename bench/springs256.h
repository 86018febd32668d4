// The bake benchmarks' 256 springs: node n oscillates at w = 1 + 0.37 (n mod 11) rad/s, keyed at 5
// evenly spaced times over 1.5 periods, about the parent's origin (x(t) = x0 cos wt + v0/w sin wt).
// Shared by bake_bench (the whole bake) and fit_bench (per-node accuracy against this truth).
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <numbers>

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

}  // namespace pinnbake::bench
