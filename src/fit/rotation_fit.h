// Stage 4 for rotations: the rotational (torsional) spring on one node's rotation keys. The keys are
// mapped to rotation vectors theta relative to the anchor orientation (physics/torsion.h: log map with
// sign and turn continuity, quaternion tangents through the derivative of the log map), the spring fit
// (fit/spring_fit.h) fits theta(t) with the linearised torsion physics - the zero-length spring on theta,
// the same Model, Ansatz (exact keys: the rotation-vector Hermite through the log-mapped keys) and trainer -
// and the curve maps back to unit quaternions q(t) = q_anchor exp(theta(t)/2) with the exact rate dq/dt.
// The report names the rotational parameters (omega, torsion_stiffness, inertia, damping, anchor: the
// orientation, learned or given) and
// measures key misses as rotation angles (radians).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <memory>
#include <optional>
#include <vector>

#include "fit/result.h"
#include "fit/settings.h"
#include "fit/spring_fit.h"

namespace pinnbake::fit {

struct RotationKey {
  double time = 0;  // s
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  std::optional<Eigen::Vector4d> rate;  // dq/dt (x, y, z, w) per second, e.g. a CUBICSPLINE tangent
};

struct RotationProblem {
  std::vector<RotationKey> keys;  // strictly increasing times inside [start, end]
  double start = 0, end = 0;
  Eigen::Quaterniond anchor = Eigen::Quaterniond::Identity();  // q_anchor (unit)
};

// The rotation-vector problem: theta keys (and theta' keys where a key has a rate), as positions and
// velocities of a fit::Problem. Throws Error(bad_input) for a non-finite or zero quaternion.
Problem rotation_vector_problem(const RotationProblem& problem);

// The fitted rotation in physical units.
class RotationCurve {
 public:
  RotationCurve(std::shared_ptr<const Curve> theta, const Eigen::Quaterniond& anchor);
  // Unit quaternions (and, if rates is non-null, dq/dt per second as x, y, z, w) at the times; consecutive
  // times give sign-consistent quaternions (q(t) is continuous).
  void evaluate(const std::vector<double>& times, std::vector<Eigen::Quaterniond>* rotations,
                std::vector<Eigen::Vector4d>* rates = nullptr) const;
  // theta(t) and theta'(t), radians and radians per second.
  void rotation_vectors(const std::vector<double>& times, std::vector<Eigen::Vector3d>* theta,
                        std::vector<Eigen::Vector3d>* rate = nullptr) const;

 private:
  std::shared_ptr<const Curve> theta_;
  Eigen::Quaterniond anchor_;
};

struct RotationFit {
  std::shared_ptr<const RotationCurve> curve;  // null when status == diverged
  FitReport report;
};

// The translation spring's settings that fit theta: inertia as the mass, the torsion stiffness and damping,
// no gravity, a zero-length spring anchored at theta = 0 (a learned anchor point started there when
// settings.torsion.learn_anchor).
FitSettings theta_settings(const FitSettings& settings);

// Throws Error(bad_input) for an invalid problem, Error(usage) for settings out of range.
RotationFit fit_rotation(const RotationProblem& problem, const FitSettings& settings);

}  // namespace pinnbake::fit
