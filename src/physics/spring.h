// A point mass on a spring, nondimensional: time tau = (t - t0) / T on [0, 1], position y = (x - c) / S.
// Physical residual  m x'' + c_d x' + k (|x - a| - L0) (x - a)/|x - a| - m g  divided by m S / T^2 gives
//     r = y'' + gamma y' + omega2 F(y) - g,   F(y) = (|d| - L0) d / |d|,  d = y - a
// with omega2 = (omega T)^2, omega^2 = k/m (the only stiffness motion identifies: m and k are not separately
// learnable), gamma = (c_d/m) T, g and a, L0 scaled by T^2/S and 1/S. The restoring sign is the correct one
// (the thesis's k f = m f'' has exponential solutions; see NOTES.md).
// Energy per unit mass, scaled by T^2/S^2:  h = |y'|^2/2 + omega2 (|d| - L0)^2 / 2 - g.y.
// Both losses are divided by residual_scale^2 (a constant, ~omega2 at the start) so they are O(1).
#pragma once

#include <Eigen/Core>
#include <optional>

#include "physics/model.h"

namespace pinnbake::physics {

struct SpringConstants {
  double omega2 = 1;          // (omega T)^2, initial value when learned
  double gamma = 0;           // (c/m) T, initial value when learned
  Eigen::Vector3d gravity = Eigen::Vector3d::Zero();
  Eigen::Vector3d anchor = Eigen::Vector3d::Zero();  // initial value when learned
  double rest_length = 0;
  bool learn_omega = false;
  bool learn_gamma = false;
  bool learn_anchor = false;
  // Reference energy h_total. Either fixed, or from a key with position and velocity (then it follows the
  // learned omega). Without either, L_e is 0 and w_e is ignored.
  std::optional<double> energy;
  std::optional<Eigen::Vector3d> energy_key_position, energy_key_velocity;
  double residual_scale = 1;
};

// theta layout: [log omega2]? [softplus^-1 gamma]? [anchor xyz]? in that order, each present when learned.
class Spring final : public Model {
 public:
  explicit Spring(const SpringConstants& c);
  int inputs() const override { return 1; }
  int outputs() const override { return 3; }
  // {"momentum", "energy"}: L_m and L_e (the energy term is 0 without a reference energy).
  std::vector<std::string> terms() const override;
  int num_params() const override;
  std::vector<double> initial_params() const override;
  Evaluation evaluate(const Streams& f, const double* theta, const std::vector<double>& weights, Streams* df,
                      double* dtheta) const override;

  // Linear without a rest length; the energy term must be off.
  bool linear_residual(const Streams& f, const double* theta, const std::vector<double>& weights,
                       LinearResidual* out) const override;

  // The physical constants that theta stands for.
  SpringConstants resolve(const double* theta) const;
  const SpringConstants& constants() const { return c_; }

 private:
  SpringConstants c_;
};

double softplus(double x);
double softplus_inverse(double y);
// d softplus(x) / dx, for the gradient of a softplus-parametrised constant.
double sigmoid(double x);

}  // namespace pinnbake::physics
