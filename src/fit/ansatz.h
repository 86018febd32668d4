// How keys enter the curve. The fitted curve is f(tau) = g(tau) + D(tau) N(tau) with N the network:
//
// exact: g is the keys' interpolant (fit/interpolant.h: C1 piecewise-cubic Hermite, tangents the key
//   velocity where given, else the natural cubic spline's), so g(tau_k) = y_k and g'(tau_k) = v_k; D vanishes at every key
//   (and so does D' at keys with a velocity), so keys hold to rounding whatever N does.
//   D is piecewise, on key interval i with local s in [0, 1] and width h:
//       D = sigma_i h sin(pi s)/pi * (s if the left key has a velocity) * (1 - s if the right key has one)
//   with sigma_i = (-1)^i, which makes D' continuous (|D'| = 1 at position-only keys, from both sides) and
//   keeps |D| <= h/pi: no product over keys, so nothing under- or overflows for any key count or spacing.
//   Before the first / after the last key D = (tau - tau_k)^m (m = 2 with a velocity), signed to match.
//   Every key needs a position here (a velocity-only key would need D = D' = 0, which fixes f there
//   too): Error(internal) otherwise; the springs' exact keys take velocity-only keys (fit/key_correction.h).
// soft: g = 0, D = 1: f = N, and the keys are a penalty term (the thesis's form).
//
// The wrap and its adjoint act on derivative streams laid out like nn::Workspace::out. The rope's free
// nodes use this form per node (fit/rope_fit.h). The springs' exact keys use fit/key_correction.h
// instead: with f = g + D N the exact solution needs N = (f - g) / D, which is not smooth at the keys
// (g''' jumps there), and training stalls on that kink well short of the accuracy the correction form
// reaches (tests/fit/rotation_fit_test.cpp's bounds hold only with the correction form).
#pragma once

#include <Eigen/Core>
#include <vector>

#include "fit/constraint.h"
#include "fit/interpolant.h"
#include "fit/problem.h"
#include "fit/settings.h"

namespace pinnbake::fit {

class Ansatz final : public KeyConstraint {
 public:
  Ansatz() = default;
  Ansatz(const std::vector<UnitKey>& keys, KeyMode mode);

  // g and its first two derivatives (columns of *g, 3 x 3) and D, D', D'' at tau.
  void at(double tau, Eigen::Matrix3d* g, Eigen::Vector3d* D) const;

  // g and D tabulated at fixed points (the collocation points stay fixed through training).
  struct Tabulated : KeyConstraint::Table {
    Eigen::MatrixXd g;  // 3 x 3n: g | g' | g''
    Eigen::MatrixXd D;  // 3 x n: rows D, D', D''
  };
  Tabulated tabulate(const Eigen::VectorXd& tau) const;

  // f = g + D N with derivatives, for streams of order 1 (f, f') or 2 (f, f', f'').
  static void wrap(const Tabulated& t, const Eigen::MatrixXd& N, int order, Eigen::MatrixXd* f);
  // D N with derivatives (wrap's part linear in N) for any number of rows of N, into f (same shape).
  static void linear_wrap(const Tabulated& t, const Eigen::Ref<const Eigen::MatrixXd>& N, int order, Eigen::Ref<Eigen::MatrixXd> f);
  // dL/dN from dL/df (both 3 x (1 + order) n).
  static void adjoint(const Tabulated& t, const Eigen::MatrixXd& df, int order, Eigen::MatrixXd* dN);

  KeyMode mode() const { return mode_; }

  // KeyConstraint. Key loss (thesis eq. 13): mean squared position miss over the keys with a position +
  // mean squared velocity miss over the keys with a velocity.
  int dims() const override { return 1; }
  int outputs() const override { return 3; }
  bool soft() const override { return mode_ == KeyMode::soft; }
  std::unique_ptr<Table> table(const Eigen::MatrixXd& points) const override;
  void wrap(const Table& t, const Eigen::MatrixXd& N, int order, physics::Streams* f) const override;
  void adjoint(const Table& t, const physics::Streams& df, Eigen::MatrixXd* dN) const override;
  const Eigen::MatrixXd& key_points() const override { return key_points_; }
  double key_loss(const physics::Streams& f, double weight, physics::Streams* df,
                  std::vector<double>* per_key) const override;

 private:
  KeyMode mode_ = KeyMode::soft;
  std::vector<UnitKey> keys_;
  Eigen::MatrixXd key_points_;          // 1 x K key taus
  int position_keys_ = 0, velocity_keys_ = 0;
  Eigen::Vector3d D_at(double tau) const;  // D, D', D''

  KeyInterpolant interpolant_;          // exact mode: g
  std::vector<double> tau_;             // exact mode: the key times D vanishes at
  std::vector<int> order_;              // 1: position key, 2: position and velocity
};

}  // namespace pinnbake::fit
