// Stage 4, model-agnostic: train a network behind a key constraint so that a physics model holds.
//
//   TrainProblem = physics::Model (residual on typed derivative streams, named terms and parameters)
//                + KeyConstraint (how keys enter: exact by construction, or a soft penalty)
//                + points (collocation, diagnostic grid), all in unit coordinates
//   train()      = Adam, then L-BFGS with a strong-Wolfe line search (or, TrainSettings::optimizer lm,
//                  Levenberg-Marquardt on the residuals; varpro: variable projection, below), over the network weights and the model's
//                  parameters together; stops when the fitted field stops moving on the diagnostic grid,
//                  at the optimiser's own convergence test, at the iteration caps or at the wall-clock
//                  budget; records the waterfall snapshots.
// Levenberg-Marquardt needs a least-squares form: the model's LinearResidual (physics/model.h) or its
// general LeastSquares (per point the residual vector and its Jacobian blocks in the streams at that point
// and in the parameters: the rope models), and the constraint's linear_wrap (fit/constraint.h); the
// residual Jacobian is the network's (nn::Mlp::jacobian) through the constraint's linear map, times the
// model's stream blocks, and the model's in its parameters; for a pointwise constraint (fit/constraint.h:
// the rope's windows) it is taken point by point instead, each residual row's stream derivatives pulled
// back through the constraint's adjoint and through the network by nn::Mlp::jacobian_products, without the
// full network Jacobian. Its stop is nn::levenberg_marquardt's optimality test (the predicted reduction of
// a step relative to the loss, TrainSettings::lm_tolerance) besides the field's movement; with
// TrainSettings::lm_cg_iterations > 0 its trust-region form (Steihaug's conjugate gradients, preconditioned
// per neuron: nn::Mlp::neuron_blocks, and the model's parameters as one block). With TrainSettings::lm_output_layer
// only the output layer and the model's parameters train (the rope's windows on their integrator baseline). Without either form (soft keys, a rest length, an energy term) train() uses L-BFGS. Only lm and varpro weigh the points by collocation_weights.
// varpro keeps every layer but the last at its start (initial_point(): the first layer's tanh features
// placed at seeded, stratified centres over the clip; see feature_init) and solves the separable problem
// (nn/varpro.h): the residual is linear in the output layer for fixed physics, so that layer is solved
// exactly (the features' residual images are affine in the physics' coefficients: their Gram blocks once
// per fit, then one Cholesky solve per parameter value, shared by the outputs) inside every Gauss-Newton
// step over the model's parameters, after a scan of TrainSettings::varpro_starts; the stop is the solver's
// optimality test, not the field's movement.
// The network sees xi = 2 c - 1 for every unit coordinate c (fit/input.h). A model-specific fit (the
// spring: fit/spring_fit.h) builds the problem, calls train() and turns the result into physical units.
//
// Deterministic: the result depends only on the problem and the settings - one fit runs on one thread and
// nothing reads the clock except the wall-clock budget (off unless set) and the reported seconds.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include "fit/constraint.h"
#include "fit/result.h"
#include "fit/settings.h"
#include "nn/mlp.h"
#include "physics/model.h"

namespace pinnbake::fit {

struct TrainSettings {
  nn::MlpShape network;
  Optimizer optimizer = Optimizer::lbfgs;
  int varpro_iterations = 100;     // nn::VarproOptions::max_iterations (Gauss-Newton steps in the physics)
  double varpro_tolerance = 1e-14;  // nn::VarproOptions::tolerance
  // Candidate values of the model's parameters scanned before the first step (nn::VarproOptions::starts):
  // the steps begin from the one with the smallest projected loss, the start if none is smaller.
  std::vector<Eigen::VectorXd> varpro_starts;
  int lm_iterations = 300;
  double lm_tolerance = 1e-12;  // nn::LmOptions::tolerance
  int lm_cg_iterations = 0;      // nn::LmOptions::cg_iterations (0: the exact normal equations)
  double lm_cg_tolerance = 1e-2;  // nn::LmOptions::cg_tolerance
  // lm on the general least-squares form: only the output layer and the model's parameters train, every
  // hidden layer keeps its start (random features). The output layer is taken in the significant singular
  // directions of the last hidden layer's streams at the collocation points; its Jacobian is, per point,
  // the residual rows' stream seeds times those fixed features (no reverse pass), and for a pointwise
  // constraint the Gauss-Newton matrix is summed per residual row over the outputs it sees
  // (nn::LmOptions::gram); its steps solve the exact damped normal equations (a few hundred variables),
  // whatever lm_cg_iterations says. Needs one input and two hidden layers or more (else lm over every weight).
  bool lm_output_layer = false;
  std::uint64_t seed = 1;
  int adam_iterations = 0;
  double adam_learning_rate = 1e-3;
  int lbfgs_iterations = 1000;
  double lbfgs_tolerance = 1e-12;
  int lbfgs_history = 20;
  double convergence = 1e-4;  // stop when the unit field moves less than this per window, twice (0: never)
  double max_seconds = 0;     // wall-clock budget per fit; 0: none
  bool diagnostics = true;    // record the waterfall
  // Start with N = 0 (the last layer's weights zero; its gradient is not): for a constraint whose
  // baseline already solves the physics (fit/key_correction.h), training then starts on it.
  bool zero_output = false;
};

// The convergence test: the field's largest move on the diagnostic grid over kConvergenceWindow
// iterations, below TrainSettings::convergence in kConvergenceWindows consecutive windows.
constexpr int kConvergenceWindow = 20;
constexpr int kConvergenceWindows = 2;
// The error of a field that moved m in its last window, estimated as kRemainingPerMovement m, for a
// model fit that states its stop as an error tolerance (fit/settings.h). L-BFGS shrinks the move by a
// roughly constant ratio per window at first (a few moves still to come), then the field jitters about its
// limit by about its own error; the stop fires in the jitter's dips, where the error is larger than the
// move suggests. 6 keeps the true error within the stop's tolerance on the tests' spring and torsion fits
// (tests/fit/spring_fit_test.cpp, rotation_fit_test.cpp) and on bench/springs256.h (bench/fit_bench.cpp).
constexpr double kRemainingPerMovement = 6;
// nn::LmOptions::zero_loss of every Levenberg-Marquardt fit. The models' losses are nondimensional (a
// residual of 1 is the size of its physics' own terms), and rounding leaves residuals of about 1e-16 of
// that: this is their mean square at 1e-14, a hundred times rounding and far below anything the field
// shows. A window that starts on its integrator's chain starts there, and its steps at that floor found
// nothing to lower while their predictions stayed at a fifth of the loss.
constexpr double kRoundoffLoss = 1e-28;

struct TrainProblem {
  const physics::Model* model = nullptr;
  const KeyConstraint* constraint = nullptr;
  Eigen::MatrixXd collocation;       // dims x n: where the physics is enforced
  Eigen::MatrixXd grid;              // dims x G: the diagnostic grid (waterfall, convergence, rms residual)
  std::vector<int> grid_column;      // per grid point its waterfall column; empty: point j is column j
  std::vector<double> column_times;  // seconds per waterfall column
  // Quadrature weights of the collocation points (summing to 1), for the least-squares optimiser; empty:
  // 1/n each (the mean every optimiser minimises).
  std::vector<double> collocation_weights;
  std::vector<double> weights;       // per model term
  double key_weight = 0;             // soft keys (L_b); 0 for exact constraints
};

// The trained state. x = network weights (the first network_params entries) then the model's parameters.
struct Trained {
  Eigen::VectorXd x;
  int network_params = 0;
  // varpro counts its linear solve as one iteration, then one per Gauss-Newton step in the physics.
  int adam_iterations = 0, lbfgs_iterations = 0, lm_iterations = 0, varpro_iterations = 0, evaluations = 0;
  Optimizer optimizer = Optimizer::lbfgs;  // the one that ran (lm and varpro fall back to lbfgs without the form)
  bool failed = false;     // a non-finite loss the optimiser could not leave
  bool converged = false;  // stopped because the field stopped moving (or lm and varpro on their own tests)
  bool capped = false;     // stopped by an iteration cap or the wall-clock budget
  // How training ended (FitReport::stop names them, docs/report.md): the last optimiser's reason
  // (optimality, gradient, plateau, iterations, line-search, non-finite), or the trainer's own stop
  // (field: the curve stopped moving; time-budget; observer). Empty when no optimiser ran.
  std::string stop;
  Losses final_loss;
  double rms_residual = 0;
  Waterfall waterfall;  // empty without diagnostics
};

// Called with the starting state (iteration 0), then after every iteration with the iteration count and the
// state; return false to stop (at 0: no optimiser runs).
using TrainObserver = std::function<bool(int iteration, const Eigen::VectorXd& x)>;

// The objective the optimisers minimise, for gradient checks: f returns the loss at x and, if grad is
// non-null, its exact gradient. x0 is the starting point train() uses.
struct ObjectiveProbe {
  Eigen::VectorXd x0;
  int network_params = 0;
  std::function<double(const Eigen::VectorXd& x, Eigen::VectorXd* grad)> f;
  // Where the model offers the general least-squares form (physics/model.h LeastSquares): the residuals
  // Levenberg-Marquardt takes (|R|^2 = f's loss) and, with Jt, their transposed Jacobian; else empty.
  std::function<bool(const Eigen::VectorXd& x, Eigen::VectorXd& R, Eigen::MatrixXd* Jt)> residuals;
  // Where TrainSettings::lm_output_layer's form applies (one input, two or more hidden layers, the
  // general least-squares form): its variables' start z0 (the output layer in the features' directions at
  // x0, then the model's parameters), its residuals and transposed Jacobian, and the normal matrix the
  // optimiser is given from that Jacobian (nn::LmOptions::gram: summed per residual row over the outputs it
  // touches; empty where the optimiser forms J^T J densely); else all empty.
  Eigen::VectorXd z0;
  std::function<bool(const Eigen::VectorXd& z, Eigen::VectorXd& R, Eigen::MatrixXd* Jt)> output_layer_residuals;
  std::function<void(const Eigen::MatrixXd& Jt, Eigen::MatrixXd& G)> output_layer_gram;
};

// The network's initial weights followed by the model's initial parameters.
Eigen::VectorXd initial_point(const TrainProblem& problem, const TrainSettings& settings);
Trained train(const TrainProblem& problem, const TrainSettings& settings, const TrainObserver& observer = {});
// The problem is copied; the model and constraint it points to must outlive the probe.
ObjectiveProbe objective_probe(const TrainProblem& problem, const TrainSettings& settings);

// Points per block of Field::evaluate: large enough to amortise the constraint's table, small enough to keep
// its table and streams cache-sized (the network itself evaluates nn::kEvalBlock points at a time).
constexpr int kFieldBlock = 1024;

// A trained network behind its constraint: the fitted field at any unit points.
class Field {
 public:
  // use_network false: the constraint's interpolant alone (N = 0), e.g. for keys too dense to fit.
  Field(nn::Mlp net, Eigen::VectorXd params, std::shared_ptr<const KeyConstraint> constraint, bool use_network);
  // The field's streams up to `order` (1 or 2) at the points (dims x n). Any n: the points are evaluated
  // kFieldBlock at a time, so the memory stays cache-sized; one call over a 600,000-sample track used to
  // take 1.8 GB.
  physics::Streams evaluate(const Eigen::MatrixXd& points, int order) const;

 private:
  physics::Streams evaluate_block(const Eigen::MatrixXd& points, int order) const;

  nn::Mlp net_;
  Eigen::VectorXd params_;
  std::shared_ptr<const KeyConstraint> constraint_;
  bool use_network_;
};

}  // namespace pinnbake::fit
