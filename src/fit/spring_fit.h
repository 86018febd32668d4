// Stage 4 for the translation spring: fit one node's keys. fit_spring() builds the unit problem
// (fit/problem.h), the exact keys (fit/key_correction.h; the soft form: fit/ansatz.h) and the spring physics
// (physics/spring.h, the Model), starts a learnable stiffness from the classical estimate
// (fit/estimate.h), puts the keys' least-squares free oscillation under the network as its baseline where
// it meets them (FitSettings::baseline, kMaxBaselineMiss), trains with the generic trainer (fit/train.h) and returns the fitted curve in
// physical units with its FitReport (parameters omega, stiffness, mass, damping, anchor, rest_length).
//
// A diverged fit (non-finite loss, runaway stiffness, non-finite curve) is returned with
// status == diverged and no curve; the caller keeps the original curve. Keys denser than
// kDenseKeyIntervals are their own interpolant (status dense_keys) only when every key has a position.
// The report's key misses cover the keys with a position and, for velocities, those with a velocity.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <memory>
#include <vector>

#include "fit/ansatz.h"
#include "fit/problem.h"
#include "fit/result.h"
#include "fit/settings.h"
#include "fit/train.h"

namespace pinnbake::fit {

// The fitted motion in physical units: x(t) = center + S f(tau(t)).
class Curve {
 public:
  Curve(Field field, Scaling scaling);
  // Positions (and, if vel is non-null, velocities in units/s) at the given times.
  void evaluate(const std::vector<double>& times, std::vector<Eigen::Vector3d>* pos,
                std::vector<Eigen::Vector3d>* vel = nullptr) const;
  const Scaling& scaling() const { return scaling_; }

 private:
  Field field_;
  Scaling scaling_;
};

struct Fit {
  std::shared_ptr<const Curve> curve;  // null when status == diverged
  FitReport report;
};

// Optional observer of training, e.g. the benchmark's time-to-accuracy: called with the starting curve
// (iteration 0) and after every iteration with the iteration count and the curve as it is then; return
// false to stop early.
using FitObserver = std::function<bool(int iteration, const Curve& curve)>;

// The spring fit's objective (network weights, then the learnable physical parameters), for gradient checks.
ObjectiveProbe spring_objective(const Problem& problem, const FitSettings& settings);

// Throws Error(usage) "fit settings: ..." for settings out of range or contradicting each other.
void check_settings(const FitSettings& settings);

// The trainer's settings from a fit's settings (network, optimisers, stops) for keys of extent S
// (Scaling::S, scene units): the stop's scene-unit tolerance becomes a move of the unit field.
TrainSettings train_settings(const FitSettings& settings, double extent);
// Optimizer::varpro's network width for these keys and (omega T)^2: kFeaturesPerInterval per key interval
// or kFeaturesPerRadian per radian of omega T, the larger, clamped to [kMinFeatures, kMaxFeatures]
// (fit/settings.h). fit_spring sizes the basis by the start's stiffness, and trains again on the basis
// sized by the learned one when that is more than kRefitGrowth times as wide.
int varpro_features(const std::vector<UnitKey>& keys, double omega2);

// The free-oscillation baseline (FitSettings::baseline) is used when it misses the keys by at most this:
// RMS over the key values (positions, and velocities per clip), in units of the keys' extent.
constexpr double kMaxBaselineMiss = 1e-2;

// Throws Error(bad_input) for an invalid problem (check_problem) or settings out of range.
Fit fit_spring(const Problem& problem, const FitSettings& settings, const FitObserver& observer = {});

}  // namespace pinnbake::fit
