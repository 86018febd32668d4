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
// With q = 0 it is one linear solve.
// A basis that is affine in few coefficients, A(theta) = sum_s a_s(theta) B_s (Separable::basis), is
// solved faster: the Gram blocks B_s^T B_t are formed once, and each theta's solve is a Cholesky
// factorisation of the p x p matrix sum_s sum_t a_s a_t B_s^T B_t (column-scaled, with the same ridge:
// the same objective as the QR's), refined by one step on the explicit residual (corrected semi-normal
// equations), instead of an m x p QR; where that factorisation fails, the QR. Squaring the condition
// number costs no accuracy the trained fits can see: the spring's basis, column-scaled, has a condition
// number near 3e7, and the corrected solve leaves the curves where the QR left them (to 3 digits of their
// distance from the oracle, tests/fit/spring_fit_test.cpp). Separable::affine then stands for `linear`.
// Before the first step the solver can scan candidate starts (VarproOptions::starts) and begin from the one
// with the smallest projected loss (the given theta first, so a tie keeps it): a local method on a
// reduced objective with several minima then starts in the deepest basin the candidates sample. In the
// affine form the candidates are ranked without the refinement step, and only the one taken is solved in
// full (the step is a third of a solve; ranking basins needs no more than the normal equations give).
// The steps' model is J^T J plus, with `secant`, the second-order part sum_i r_i d2r_i / dtheta2 that
// Gauss-Newton leaves out, built up from the steps by Dennis, Gay and Welsch's structured secant update
// (NL2SOL, ACM TOMS 1981), each step taken on the model that predicted the last step's reduction better:
// where keys lie on no single spring the projected residual stays large and its curvature is not J^T J's,
// and plain Gauss-Newton zig-zags down a curved valley at a linear rate (sparse-two-springs-15 of
// tools/corpus.h ran into the iteration cap). Stops when converged: an accepted step whose predicted
// reduction of |r|^2 is at most `tolerance` of |r|^2, or whose scaled gradient |J^T r| / (|J| |r|) is at most
// `gradient_tolerance`; else at the cap (StopReason::iterations). Deterministic, single-threaded.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <vector>

#include "nn/optim.h"

namespace pinnbake::nn {

struct Separable {
  int q = 0;  // nonlinear parameters
  // A and Y at theta; false where they cannot be evaluated.
  std::function<bool(const Eigen::VectorXd& theta, Eigen::MatrixXd& A, Eigen::MatrixXd& Y)> linear;
  // D = d vec(A W - Y) / d theta at fixed W (m R x q, vec column-major: right-hand side r's rows at r m).
  std::function<bool(const Eigen::VectorXd& theta, const Eigen::MatrixXd& W, Eigen::MatrixXd& D)> derivative;
  // Optional affine form: A(theta) = sum_s coef_s B_s over `terms` matrices B_s (m x p), given transposed
  // side by side: basis is p x (terms m), its columns s m .. s m + m - 1 hold B_s^T. affine gives coef
  // (terms values) and Y at theta. With terms > 0, linear is not called.
  int terms = 0;
  Eigen::MatrixXd basis;
  std::function<bool(const Eigen::VectorXd& theta, Eigen::VectorXd& coef, Eigen::MatrixXd& Y)> affine;
};

struct VarproOptions {
  int max_iterations = 100;
  double tolerance = 1e-14;           // predicted reduction of |r|^2 relative to |r|^2
  double gradient_tolerance = 1e-10;  // |J^T r| relative to |J| |r|
  double ridge = 1e-8;                // Tikhonov weight on W, relative to A's largest column (0: none)
  double initial_damping = 1e-6;      // relative to diag(J^T J)
  double max_damping = 1e12;
  std::vector<Eigen::VectorXd> starts;  // candidate starts scanned before the first step (see above)
  bool secant = true;                   // the structured secant term in the steps' model (see above)
};

struct VarproResult : OptimResult {
  Eigen::MatrixXd W;  // the linear part at the final theta
  int start = -1;     // the candidate start the steps began from (-1: the given theta)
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
