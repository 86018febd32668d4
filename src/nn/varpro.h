// Separable nonlinear least squares by variable projection (Golub and Pereyra; Kaufman's Jacobian):
//
//     minimise over theta (q values) and W (p x R)    || A(theta) W - Y(theta) ||_F^2
//
// A (m x p) is shared by the R right-hand sides (columns of Y). For each theta the linear part W is solved
// exactly (Householder QR of the column-scaled A with a small ridge below it, so a basis with redundant
// columns stays solvable with bounded weights), which leaves a small problem in theta alone. That
// one is solved by Levenberg-Marquardt on the projected residual r(theta) = A W(theta) - Y with Kaufman's
// Jacobian P_perp dr/dtheta|_W (P_perp the projector onto the complement of A's range): the caller
// supplies dr/dtheta at fixed W, which for a model that is linear in its curve is the model's own
// parameter derivative at the solved curve.
// With q = 0 it is one linear solve. Stops when converged: an accepted step whose predicted reduction of
// |r|^2 is at most `tolerance` of |r|^2, or whose scaled gradient |J^T r| / (|J| |r|) is at most
// `gradient_tolerance`; else at the cap (StopReason::iterations). Deterministic, single-threaded.
#pragma once

#include <Eigen/Core>
#include <functional>

#include "nn/optim.h"

namespace pinnbake::nn {

struct Separable {
  int q = 0;  // nonlinear parameters
  // A and Y at theta; false where they cannot be evaluated.
  std::function<bool(const Eigen::VectorXd& theta, Eigen::MatrixXd& A, Eigen::MatrixXd& Y)> linear;
  // D = d vec(A W - Y) / d theta at fixed W (m R x q, vec column-major: right-hand side r's rows at r m).
  std::function<bool(const Eigen::VectorXd& theta, const Eigen::MatrixXd& W, Eigen::MatrixXd& D)> derivative;
};

struct VarproOptions {
  int max_iterations = 100;
  double tolerance = 1e-14;           // predicted reduction of |r|^2 relative to |r|^2
  double gradient_tolerance = 1e-10;  // |J^T r| relative to |J| |r|
  double ridge = 1e-8;                // Tikhonov weight on W, relative to A's largest column (0: none)
  double initial_damping = 1e-6;      // relative to diag(J^T J)
  double max_damping = 1e12;
};

struct VarproResult : OptimResult {
  Eigen::MatrixXd W;  // the linear part at the final theta
};

// The linear part at theta: W minimising |A W - Y|^2 + (ridge a)^2 |W|^2 (a: A's largest column norm), its
// residual (with the ridge's rows under A's; false: not evaluable).
bool solve_linear(const Separable& problem, const Eigen::VectorXd& theta, double ridge, Eigen::MatrixXd& W,
                  Eigen::MatrixXd* residual = nullptr);

// Called after every accepted step with (iteration from 0, |r|^2, theta, W there); false stops.
using VarproCallback = std::function<bool(int iteration, double loss, const Eigen::VectorXd& theta, const Eigen::MatrixXd& W)>;

// theta: start in, optimum out.
VarproResult variable_projection(const Separable& problem, Eigen::VectorXd& theta, const VarproOptions& options,
                                 const VarproCallback& callback = {});

}  // namespace pinnbake::nn
