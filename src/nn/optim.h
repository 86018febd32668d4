// First- and quasi-second-order minimisers over a flat parameter vector: Adam and L-BFGS with a
// strong-Wolfe line search, and Levenberg-Marquardt for sums of squares. All are deterministic (no threads, no randomness) and treat a non-finite
// loss or gradient as a failure: they stop, restore the best finite point seen, and say so.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <string>
#include <vector>

namespace pinnbake::nn {

// Returns the loss at x and writes its gradient (grad is pre-sized; the objective overwrites it).
using Objective = std::function<double(const Eigen::VectorXd& x, Eigen::VectorXd& grad)>;
// Called after every completed iteration with (iteration index from 0, loss); x already holds the new
// iterate when it runs (the fit records diagnostics from it). Return false to stop.
using IterationCallback = std::function<bool(int iteration, double loss)>;

struct AdamOptions {
  int iterations = 0;
  double learning_rate = 1e-3;
  double beta1 = 0.9;
  double beta2 = 0.999;
  double epsilon = 1e-8;
};

struct LbfgsOptions {
  int max_iterations = 2000;
  int history = 20;
  double relative_tolerance = 1e-12;  // stop when |f_k - f_{k+1}| <= tol * max(|f_k|, |f_{k+1}|, 1e-300)
                                      // for `patience` consecutive iterations
  int patience = 5;
  double gradient_tolerance = 1e-12;  // stop when ||g||_inf <= tol
  int max_line_search_evaluations = 25;
};

// plateau: the loss stopped falling (`patience` iterations in a row within the tolerance); optimality: the
// Gauss-Newton model's predicted reduction fell below the tolerance of the loss (Levenberg-Marquardt, variable
// projection: a converged least-squares fit); converged_gradient: the gradient vanished (to the tolerance, or
// to round-off where no step predicts a reduction).
enum class StopReason { iterations, plateau, optimality, converged_gradient, line_search, non_finite, callback };
const char* to_string(StopReason);

struct OptimResult {
  int iterations = 0;
  int evaluations = 0;  // objective calls
  double loss = 0;
  StopReason reason = StopReason::iterations;
  bool failed() const { return reason == StopReason::non_finite; }
};

// A sum of squares: fills r (the residuals) at x and, when Jt is non-null, Jt = (d r / d x)^T (params x
// residuals). Returns false where it cannot evaluate; the optimiser itself takes non-finite values in r or
// Jt as that.
using Residuals = std::function<bool(const Eigen::VectorXd& x, Eigen::VectorXd& r, Eigen::MatrixXd* Jt)>;

// Levenberg-Marquardt with Marquardt's scaling (the damping scaled by diag(J^T J)) and Nielsen's damping
// schedule; each step solves the damped normal equations in whichever is smaller, the parameters or the
// residuals (then as J^T (J J^T + lambda)^-1 r). Stops when converged: an accepted step whose predicted
// reduction of |r|^2 is at most `tolerance` of |r|^2 (and which the model predicted well:
// StopReason::optimality, as is a point where |r|^2 is at most `zero_loss`), or `patience` accepted steps
// in a row that each lowered |r|^2 by at most that (StopReason::plateau); else at the cap.
struct LmOptions {
  int max_iterations = 300;
  double tolerance = 1e-12;
  int patience = 3;
  // |r|^2 at or below this is a zero of the residual up to rounding: a start or a step there is optimal
  // (StopReason::optimality). The relative tests cannot see it: at rounding's floor the model's predicted
  // reduction is noise of the size of the loss itself, and the steps only shuffle that noise.
  double zero_loss = 0;
  double initial_damping = 1e-3;  // relative to diag(J^T J)
  double max_damping = 1e16;      // beyond it no step can be found (StopReason::line_search)
  // 0: each step solves the damped normal equations exactly (a Cholesky factorisation per damping).
  // > 0: the trust-region form instead, its step by Steihaug's truncated conjugate gradients on the
  // Gauss-Newton model (products with J and J^T only, at most cg_iterations of them per Jacobian, to a
  // residual of cg_tolerance of the gradient), preconditioned by the Gram blocks of `blocks` (index sets of
  // parameters, e.g. one per neuron: its incoming weights and bias) and J^T J's diagonal elsewhere; a
  // rejected step shortens the same path, so no solve is repeated. No normal matrix is formed or factored,
  // which for a thousand weights and residuals costs far more than the products. Its optimality test is
  // taken at the current point on the model's minimiser (the path run to cg_tolerance; a path its cap cut
  // short that passes is run on to five times the cap first, as a truncated path under-predicts): its
  // predicted reduction below `tolerance` of |r|^2. The `patience` rule holds as above.
  int cg_iterations = 0;
  double cg_tolerance = 1e-2;
  std::vector<std::vector<int>> blocks;
  // The exact form's J^T J (P x P, both triangles) from Jt, by a caller that knows where Jt is zero (a model
  // whose residual rows each see a few outputs); empty: one dense symmetric rank update of Jt.
  std::function<void(const Eigen::MatrixXd& Jt, Eigen::MatrixXd& G)> gram;
};

OptimResult levenberg_marquardt(const Residuals& f, Eigen::VectorXd& x, const LmOptions& options,
                                const IterationCallback& callback = {});

OptimResult adam(const Objective& f, Eigen::VectorXd& x, const AdamOptions& options,
                 const IterationCallback& callback = {});
OptimResult lbfgs(const Objective& f, Eigen::VectorXd& x, const LbfgsOptions& options,
                  const IterationCallback& callback = {});

}  // namespace pinnbake::nn
