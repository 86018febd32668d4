// The physics a fit enforces, behind one interface so the spring f(t) and the rope f(t, u) share the
// training loop. A model sees the (wrapped) network output at the collocation points as derivative
// streams laid out like nn::Workspace::out (3 x S*N: value, d/dx_i, d2/dx_i^2) and returns its loss terms,
// per-point residuals and, when asked, the adjoints of the weighted terms with respect to the streams and to
// its learnable parameters. Everything is nondimensional (see fit/problem.h for the scaling).
//
// Learnable physical parameters are unconstrained reals theta (e.g. log omega^2), so any optimiser step
// keeps the physical values valid (positive stiffness, non-negative damping).
#pragma once

#include <Eigen/Core>
#include <vector>

namespace pinnbake::physics {

struct Terms {
  double momentum = 0;      // L_m: mean squared momentum residual
  double energy = 0;        // L_e: mean squared energy deviation (0 when the model has no reference energy)
  Eigen::MatrixXd residual; // 3 x N momentum residual at each point (nondimensional)
  Eigen::VectorXd energy_residual;  // N: H(point) - H_total
};

class Model {
 public:
  virtual ~Model() = default;
  virtual int inputs() const = 0;      // network inputs D: 1 (t) or 2 (t, u)
  virtual int num_params() const = 0;  // learnable parameters
  virtual std::vector<double> initial_params() const = 0;

  // f: 3 x S*N streams (order 2) over n points. With df/dtheta non-null, ADDS w_m dL_m/df + w_e dL_e/df
  // to *df (same shape as f) and the same weighted derivative w.r.t. theta to dtheta[0..num_params).
  virtual Terms evaluate(const Eigen::MatrixXd& f, int n, const double* theta, double w_m, double w_e,
                         Eigen::MatrixXd* df, double* dtheta) const = 0;
};

}  // namespace pinnbake::physics
