// Stage 3 of a bake: the fit problem. A Problem is one node's keys in physical units over a clip; the
// Scaling maps it to the nondimensional unit problem the network and the physics see:
//   tau = (t - t0) / T in [0, 1],   y = (x - center) / S
// with T the clip length and S the keys' extent (or their distance from the anchor, or the distance the
// key velocities cover, whichever is largest), so every fit looks alike to the optimiser whatever the
// scene units and clip length.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <vector>

#include "fit/settings.h"

namespace pinnbake::fit {

struct Key {
  double time = 0;  // s
  std::optional<Eigen::Vector3d> position;  // scene units
  std::optional<Eigen::Vector3d> velocity;  // scene units / s
};

struct Problem {
  std::vector<Key> keys;  // strictly increasing times inside [start, end]
  double start = 0, end = 0;
};

struct Scaling {
  double t0 = 0, T = 1;
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  double S = 1;

  double tau(double t) const { return (t - t0) / T; }
  Eigen::Vector3d y(const Eigen::Vector3d& x) const { return (x - center) / S; }
  Eigen::Vector3d x(const Eigen::Vector3d& y) const { return center + S * y; }
};

// A key in the unit problem.
struct UnitKey {
  double tau = 0;
  bool has_position = true;
  Eigen::Vector3d y = Eigen::Vector3d::Zero();  // 0 without a position
  bool has_velocity = false;
  Eigen::Vector3d v = Eigen::Vector3d::Zero();  // dy/dtau
};

// Throws Error(bad_input) for an empty key list, an empty clip, keys outside it, non-increasing times or a
// key with neither position nor velocity.
void check_problem(const Problem& problem);
// center: the middle of the position keys' bounding box (the anchor when no key has a position).
Scaling make_scaling(const Problem& problem, const Eigen::Vector3d& anchor);
std::vector<UnitKey> unit_keys(const Problem& problem, const Scaling& scaling);

}  // namespace pinnbake::fit
