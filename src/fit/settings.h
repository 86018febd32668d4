// Everything a fit can be told, in physical (scene) units, with the built-in defaults. These
// initialisers are THE defaults: the CLI help, the config-file reader and the docs/cli.md table all read
// them from a default-constructed FitSettings (bake/options.cpp), never from a copy.
#pragma once

#include <array>
#include <cstdint>
#include <optional>

#include "nn/mlp.h"

namespace pinnbake::fit {

enum class KeyMode {
  exact,  // keys hold by construction: f = N + G[y_k - N(t_k)], the keys' interpolant of the network's own
          // misses (fit/key_correction.h; the theory of functional connections)
  soft,   // the thesis's penalty form: keys are a loss term and can be missed (noisy, measured data)
};
const char* to_string(KeyMode);

// The optimiser of the network's training (fit/train.h). varpro (the default) and lm need the loss as a
// plain sum of squares (exact keys, zero rest length, no energy term; elsewhere L-BFGS trains) and use
// Gauss-Legendre collocation (kGaussPerInterval nodes or more per key interval, weighted by the rule).
// varpro: variable projection (nn/varpro.h) on a random-feature network: one tanh layer of seeded features
// (varpro_features()), its output layer solved exactly for every stiffness and damping, those (and a
// learned anchor) by Gauss-Newton on the projected residual. lm: Levenberg-Marquardt over every weight of
// the configured network. lbfgs: L-BFGS on the mean loss at linearly spaced points.
enum class Optimizer { varpro, lbfgs, lm };
// The report's and the EXR header's name (inline: the diagnostics layer names it without the fit library).
inline const char* to_string(Optimizer o) {
  switch (o) {
    case Optimizer::varpro: return "variable-projection";
    case Optimizer::lm: return "levenberg-marquardt";
    case Optimizer::lbfgs: return "lbfgs";
  }
  return "?";
}

enum class AnchorMode {
  parent_origin,  // the thesis's spring anchor: the origin of the node's parent space
  point,          // a fixed point in the parent space
  learned,        // a learnable point, initialised at `anchor`
};

// The rotational spring's physics (fit/rotation_fit.h), in SI rotational units. Only omega^2 = kappa/I
// is identifiable from motion; the inertia scales the reported stiffness and energy. learn_stiffness and
// learn_damping of FitSettings apply to it as to the translation spring.
struct TorsionSettings {
  double inertia = 1;                         // moment of inertia I, kg m^2
  std::optional<double> stiffness;            // kappa, N m/rad; unset: estimated from the keys
  double damping = 0;                         // c, N m s/rad
  std::optional<std::array<double, 4>> anchor;  // anchor orientation x, y, z, w; unset: the node's rest rotation
  // Learn the anchor orientation: a learnable anchor point theta_a of the spring on the rotation vector
  // (AnchorMode::learned), started at theta_a = 0, i.e. at `anchor`; reported as anchor exp(theta_a / 2).
  bool learn_anchor = false;
};

struct FitSettings {
  KeyMode keys = KeyMode::exact;
  int collocation = 100;  // linearly spaced points over the clip (thesis: 1, 10, 100); raised to
                          // kCollocationPerInterval per key interval when keys are denser
  // Loss weights (thesis section 4.1.1 best values). In exact mode w_b has nothing left to do.
  double w_momentum = 1e-3;
  double w_energy = 0;
  double w_keys = 1e-1;

  // Physics. Only omega^2 = k/m is identifiable from motion: the mass is kept for reporting k and energy.
  double mass = 1;                   // kg
  std::optional<double> stiffness;   // N/m; unset: estimated from the keys (classical least squares)
  bool learn_stiffness = true;       // train omega (initialised from `stiffness` or the estimate)
  double damping = 0;                // N s/m
  bool learn_damping = true;         // started from the keys' classical estimate (decay fitted with omega)
  std::array<double, 3> gravity{0, 0, 0};  // m/s^2 in the parent space
  AnchorMode anchor_mode = AnchorMode::parent_origin;
  std::array<double, 3> anchor{0, 0, 0};   // point / initial learned anchor
  double rest_length = 0;                  // m
  std::optional<double> energy;            // total energy H in J; unset: from a key with position and velocity

  // Network and training.
  nn::MlpShape network{1, 16, 5, 3};
  std::uint64_t seed = 1;
  int adam_iterations = 0;  // none: L-BFGS alone converges; an Adam warm-up did not make it converge sooner
  double adam_learning_rate = 1e-3;
  int lbfgs_iterations = 1000;
  double lbfgs_tolerance = 1e-12;  // relative loss change
  int lbfgs_history = 20;
  Optimizer optimizer = Optimizer::varpro;
  int lm_iterations = 300;  // Levenberg-Marquardt's cap; it stops at its own convergence test first
  int varpro_iterations = 100;  // variable projection's cap on Gauss-Newton steps; it stops at optimality first
  // The stop, in scene units (radians on rotation tracks): training ends when the curve's estimated
  // error, kRemainingPerMovement x its largest move over the last kConvergenceWindow iterations
  // (fit/train.h), is below max(stop_floor, convergence x S) twice in a row, S the keys' extent
  // (fit/problem.h); 0: run to the iteration caps / loss tolerance. 6e-4 is the loosest the tests'
  // accuracy bounds allow (tests/fit/spring_fit_test.cpp, rotation_fit_test.cpp fail with a looser stop);
  // a looser stop trades accuracy for time: bench/fit_bench.cpp measures the trade.
  double convergence = 6e-4;
  double stop_floor = 0;  // scene units; the bake sets it to --key-tolerance: no stop asks for more than that

  double max_seconds = 60;  // s, wall clock per fit: then the best curve so far is used (status capped)
  bool diagnostics = true;  // record the training waterfall
  // Exact keys, zero rest length: start from the keys' least-squares free oscillation (fit/estimate.h) as
  // the baseline under the network (fit/key_correction.h). Off only to measure what it brings.
  bool baseline = true;

  TorsionSettings torsion;  // rotation tracks
};

// Named constants of the fitting method.
constexpr int kCollocationPerInterval = 8;   // fewer and the net satisfies physics only at the points
constexpr int kMaxCollocation = 1024;
constexpr int kGaussPerInterval = 8;         // Optimizer::lm and varpro: Gauss-Legendre nodes per key interval, at least
// Optimizer::varpro's network: kFeaturesPerInterval tanh features per key interval, or kFeaturesPerRadian
// per radian of the start's oscillation over the clip (omega T) where that is more, within
// [kMinFeatures, kMaxFeatures], and kPointsPerFeature Gauss-Legendre points per feature (at least
// `collocation`), so that the basis never outnumbers what the quadrature sees. Between keys the optimum
// oscillates at about the spring's frequency: a stiff spring (omega T 59 over 31 intervals) was 2.9e-4 of
// its amplitude from the optimum at 4 features per interval, 6e-5 at 7.
constexpr int kFeaturesPerInterval = 4;
constexpr double kFeaturesPerRadian = 5;
// A learned stiffness's variable projection first scans the projected loss over omega at the start times
// kScanFactor^(i / kScanSteps), i = -kScanSteps .. kScanSteps (the other parameters at their start), and
// steps from the best: the reduced objective has several minima in omega (a start 2x too stiff walked
// into the one at 1.67x), each a few percent of one step to evaluate.
constexpr double kScanFactor = 4;
constexpr int kScanSteps = 8;
// A trained varpro fit whose learned stiffness asks for more than kRefitGrowth times the features it had
// (its start, the classical estimate, was softer) is trained again on the basis sized by what it learned,
// from there, after a scan of its damping at kRefitZetas of critical (fit/spring_fit.cpp refit_starts).
// 1.25: a basis within a quarter of its size has about the accuracy of the sized one (the error falls
// about as W^-3 at fixed omega). The dampings: a decade apart from near 0 to 0.05 of critical, where the
// corpus's off-spring optima lie (0 to 0.02), so one of them starts near the optimum's basin.
constexpr double kRefitGrowth = 1.25;
constexpr double kRefitZetas[] = {0.002, 0.01, 0.05};
constexpr int kMinFeatures = 32;
constexpr int kMaxFeatures = 256;
constexpr int kPointsPerFeature = 2;
// beyond this the keys alone define the curve
constexpr int kDenseKeyIntervals = kMaxCollocation / kCollocationPerInterval;
constexpr int kDiagnosticColumns = 128;      // waterfall time grid
constexpr int kDiagnosticRows = 64;          // waterfall rows (log-spaced iterations)
constexpr double kMaxOmegaT = 1e4;           // |omega T| beyond this is a diverged stiffness

}  // namespace pinnbake::fit
