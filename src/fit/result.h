// What a fit returns besides the curve itself: learned physics, key misses, residuals and the
// training record that the EXR diagnostics (diag/exr.h) and the JSON report are made from.
// Everything here is in physical (scene) units unless the name says nondimensional.
#pragma once

#include <array>
#include <string>
#include <vector>

namespace pinnbake::fit {

// Mean loss terms, nondimensional (see fit/train.h for the scaling).
struct LossTerms {
  double momentum = 0;
  double energy = 0;
  double keys = 0;
  double total = 0;  // w_m momentum + w_e energy + w_b keys
};

// The training "waterfall": rows = training progress (log-spaced iterations, first row = the
// initial network, last row = the returned one), columns = a fixed time grid over the clip. Pixel =
// that term's squared residual at that time after that many iterations (keys: the squared key miss of
// the keys that fall in that column, 0 elsewhere; total: the weighted sum).
struct Waterfall {
  std::vector<double> times;    // columns, seconds
  std::vector<int> iterations;  // rows: optimiser iterations completed (Adam then L-BFGS, counted together)
  std::vector<float> momentum, energy, keys, total;  // rows x columns, row-major
  std::vector<LossTerms> history;                    // per row: the mean loss terms at that iteration

  int rows() const { return static_cast<int>(iterations.size()); }
  int columns() const { return static_cast<int>(times.size()); }
};

enum class FitStatus { ok, diverged, dense_keys };
const char* to_string(FitStatus);

struct FitReport {
  FitStatus status = FitStatus::ok;
  std::string message;  // why, when status != ok

  // Learned (or fixed) physics. omega = sqrt(k / m): the only stiffness motion identifies.
  double omega = 0;      // rad/s
  double stiffness = 0;  // N/m, = m omega^2 with the configured mass
  double mass = 0;       // kg, as configured (not identifiable from motion)
  double damping = 0;    // N s/m
  std::array<double, 3> anchor{0, 0, 0};
  double rest_length = 0;

  // How well keys and physics were met.
  double max_key_miss = 0;       // scene units
  double rms_key_miss = 0;       // scene units
  double max_velocity_miss = 0;  // scene units / s, over velocity keys
  double rms_residual = 0;       // nondimensional momentum residual, RMS over the diagnostic grid
  LossTerms final_loss;

  int adam_iterations = 0;
  int lbfgs_iterations = 0;
  int evaluations = 0;
  double seconds = 0;

  Waterfall waterfall;  // empty when diagnostics were not requested
};

}  // namespace pinnbake::fit
