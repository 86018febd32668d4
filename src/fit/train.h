// Stage 4: fit one node's keys. fit_spring() builds the unit problem (fit/problem.h), the key ansatz
// (fit/ansatz.h) and the spring physics (physics/spring.h), starts a learnable stiffness from the
// classical estimate (fit/estimate.h), trains the network and physical parameters together (Adam, then
// L-BFGS with a strong-Wolfe line search) and returns the fitted curve with its FitReport.
//
// Deterministic: the result depends only on the problem, the settings and the seed - one fit runs on one
// thread, and nothing reads the clock except the reported seconds.
// A diverged fit (non-finite loss, runaway stiffness, non-finite curve) is returned with
// status == diverged and must not be used; the caller keeps the original curve.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <memory>
#include <vector>

#include "fit/ansatz.h"
#include "fit/problem.h"
#include "fit/result.h"
#include "fit/settings.h"
#include "nn/mlp.h"

namespace pinnbake::fit {

// The fitted motion in physical units: x(t) = center + S f(tau(t)).
class Curve {
 public:
  Curve(nn::Mlp net, Eigen::VectorXd params, Ansatz ansatz, Scaling scaling, bool use_network);
  // Positions (and, if vel is non-null, velocities in units/s) at the given times.
  void evaluate(const std::vector<double>& times, std::vector<Eigen::Vector3d>* pos,
                std::vector<Eigen::Vector3d>* vel = nullptr) const;
  const Scaling& scaling() const { return scaling_; }

 private:
  nn::Mlp net_;
  Eigen::VectorXd params_;
  Ansatz ansatz_;
  Scaling scaling_;
  bool use_network_;
};

struct Fit {
  std::shared_ptr<const Curve> curve;  // null when status == diverged
  FitReport report;
};

// Optional observer of training, e.g. the benchmark's time-to-accuracy: called after every iteration with
// the iteration count and the curve as it is then; return false to stop early.
using FitObserver = std::function<bool(int iteration, const Curve& curve)>;

// The objective the optimisers minimise, for gradient checks: x = network weights (the first
// network_params entries) then the physical parameters; f returns the loss and, if grad is non-null,
// its exact gradient. x0 is the starting point fit_spring() would use.
struct ObjectiveProbe {
  Eigen::VectorXd x0;
  int network_params = 0;
  std::function<double(const Eigen::VectorXd& x, Eigen::VectorXd* grad)> f;
};
ObjectiveProbe spring_objective(const Problem& problem, const FitSettings& settings);

// Throws Error(usage) "fit settings: ..." for settings out of range or contradicting each other.
void check_settings(const FitSettings& settings);

// Throws Error(bad_input) for an invalid problem (check_problem) or settings out of range.
Fit fit_spring(const Problem& problem, const FitSettings& settings, const FitObserver& observer = {});

}  // namespace pinnbake::fit
