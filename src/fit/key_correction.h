// Exact keys for the springs (translation and rotation vector): the constrained expression of the theory
// of functional connections,
//     f(tau) = N(tau) + G[y_k - N(tau_k), v_k - N'(tau_k)](tau)
// with N the network and G the keys' interpolant (fit/interpolant.h) applied to the network's misses at
// the keys. Keys (and key velocities) hold to rounding whatever N does, and f is as smooth as N: the exact
// solution is N itself with a zero correction, which the Ansatz's f = g + D N cannot offer (fit/ansatz.h).
// A velocity-only key has a zero position miss in G (fit/interpolant.h): f(tau_k) = N(tau_k) stays free
// while f'(tau_k) = v_k holds.
// The network is therefore also evaluated at the key times: network_points() appends them to the fit's
// points, and the wrap and its adjoint read and write N there.
// With a baseline b (a curve with its first two derivatives, e.g. the spring's least-squares free
// oscillation, fit/estimate.h) the form is f = b + N + G[y_k - b(tau_k) - N(tau_k), ...]: the keys still
// hold to rounding, and N only carries what b misses, so a fit whose b already solves the physics starts
// next to its answer.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "fit/ansatz.h"
#include "fit/constraint.h"
#include "fit/interpolant.h"

namespace pinnbake::fit {

class KeyCorrection final : public KeyConstraint {
 public:
  explicit KeyCorrection(const std::vector<UnitKey>& keys, Baseline baseline = {});

  struct Table : KeyConstraint::Table {
    KeyInterpolant::Weights w;
    Eigen::MatrixXd g;  // 3 x 3n: the baseline plus the interpolant of its misses at the keys, | ' | ''
  };

  int dims() const override { return 1; }
  int outputs() const override { return 3; }
  bool soft() const override { return false; }
  Eigen::MatrixXd network_points(const Eigen::MatrixXd& points) const override;
  std::unique_ptr<KeyConstraint::Table> table(const Eigen::MatrixXd& points) const override;
  void wrap(const KeyConstraint::Table& t, const Eigen::MatrixXd& N, int order, physics::Streams* f) const override;
  void adjoint(const KeyConstraint::Table& t, const physics::Streams& df, Eigen::MatrixXd* dN) const override;
  bool linear_wrap(const KeyConstraint::Table& t, const Eigen::MatrixXd& N, int order, Eigen::MatrixXd* f) const override;
  const Eigen::MatrixXd& key_points() const override { return measure_.key_points(); }
  // With N = 0 the field is b + G[misses of b]: its largest distance from the baseline over the points
  // (unit field, the position rows), i.e. how far the untrained field is from an exact solution when b is
  // one. 0 without a baseline is not meaningful: callers ask only with one.
  double baseline_correction(const Eigen::MatrixXd& points) const;
  double key_loss(const physics::Streams& f, double weight, physics::Streams* df,
                  std::vector<double>* per_key) const override {
    return measure_.key_loss(f, weight, df, per_key);
  }

 private:
  Baseline baseline_;
  KeyInterpolant interpolant_;  // of the keys' misses of the baseline (of the keys without one)
  Ansatz measure_;  // the soft form: its key loss measures the (rounding-level) misses
};

}  // namespace pinnbake::fit
