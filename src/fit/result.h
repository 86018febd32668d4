// What a fit returns besides the curve itself: learned physics, key misses, residuals and the
// training record that the EXR diagnostics (diag/exr.h) and the JSON report are made from.
// Model-agnostic: parameters and loss terms are named lists, so the report, the EXR, the summary table
// and the plots iterate over them and never name a model's fields. Physical (scene) units unless the
// name says nondimensional.
//
// Plain structs only: diag reads them without linking fit (CMakeLists.txt), so nothing here may need
// fit's compiled code but to_string(FitStatus), which diag does not call.
#pragma once

#include <cmath>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "fit/settings.h"

namespace pinnbake::fit {

// One physical parameter of a fitted model, as reported.
struct Parameter {
  Parameter() = default;
  Parameter(std::string name_, std::string symbol_, std::string unit_, std::vector<double> value_, bool learned_ = false,
            std::string source_ = "given", std::string why_ = {})
      : name(std::move(name_)), symbol(std::move(symbol_)), unit(std::move(unit_)), value(std::move(value_)),
        learned(learned_), source(std::move(source_)), why(std::move(why_)) {}

  std::string name;           // report key, e.g. "stiffness"
  std::string symbol;         // short form for one-line summaries, e.g. "k"
  std::string unit;           // e.g. "N/m"
  std::vector<double> value;  // one number, or a vector (an anchor point)
  bool learned = false;       // trained with the network (else fixed or derived from the settings)
  // How the value was made: "given" (the settings), "estimated" (the keys' closed form, no training moved
  // it), "learned" (trained with the network) or "held" (the keys cannot determine it: kept at the
  // settings' value or the prior, `why` says which and why).
  std::string source = "given";
  std::string why;
};

// Mean loss terms, nondimensional: the model's terms, then "keys" (L_b), then "total" (the weighted sum).
struct Losses {
  std::vector<std::string> names;
  std::vector<double> values;
  double get(std::string_view name) const {
    for (std::size_t i = 0; i < names.size(); ++i)
      if (names[i] == name) return values[i];
    return NAN;
  }
};

// The training "waterfall": rows = training progress (log-spaced iterations, first row = the initial
// network, last row = the returned one), columns = a fixed time grid over the clip. Pixel = that term's
// squared residual at that time after that many iterations (keys: the squared key miss of the keys that
// fall in that column, 0 elsewhere; total: the weighted sum). Terms as in Losses::names.
struct Waterfall {
  std::vector<std::string> terms;
  std::vector<double> times;               // columns, seconds
  std::vector<int> iterations;             // rows: optimiser iterations completed (Adam then L-BFGS together)
  std::vector<std::vector<float>> planes;  // per term: rows x columns, row-major
  std::vector<std::vector<double>> history;  // per row: the mean loss terms at that iteration

  int rows() const { return static_cast<int>(iterations.size()); }
  int columns() const { return static_cast<int>(times.size()); }
};

// A chain model's final residuals over time and the position along the chain (the rope: u in [0, 1] from
// cumulative rest lengths, one row per node, top first): per term a rows (u) x columns (times) plane,
// row-major, for the returned field. Terms as the model names them per node (rope: momentum, constitutive
// of the segment above the node, keys: the squared miss of the node's keys in the column of their time).
struct ChainMap {
  std::vector<std::string> terms;
  std::vector<double> times;  // columns, seconds
  std::vector<double> u;      // rows
  std::vector<std::vector<double>> planes;

  int rows() const { return static_cast<int>(u.size()); }
  int columns() const { return static_cast<int>(times.size()); }
};

enum class FitStatus { ok, diverged, dense_keys };
const char* to_string(FitStatus);

// FitReport::stop, how training ended (docs/report.md), from the most converged to the least:
inline constexpr const char* kStopOptimality = "optimality";  // the Gauss-Newton model predicts no further reduction worth a step
inline constexpr const char* kStopGradient = "gradient";      // the gradient vanished
inline constexpr const char* kStopField = "field";            // the curve stopped moving (TrainSettings::convergence)
inline constexpr const char* kStopPlateau = "plateau";        // the loss stopped falling
inline constexpr const char* kStopObserver = "observer";      // the caller stopped it
inline constexpr const char* kStopLineSearch = "line-search"; // no step lowered the loss
inline constexpr const char* kStopIterations = "iterations";  // the iteration cap
inline constexpr const char* kStopBudget = "time-budget";     // the wall-clock budget
inline constexpr const char* kStopNonFinite = "non-finite";   // a non-finite loss the optimiser could not leave
inline constexpr const char* kStops[] = {kStopOptimality, kStopGradient, kStopField,      kStopPlateau, kStopObserver,
                                         kStopLineSearch, kStopIterations, kStopBudget, kStopNonFinite};

// Of two stops, the later in kStops (an empty one, no training, yields to the other; a name not in kStops
// counts as the least converged).
inline std::string least_converged(const std::string& a, const std::string& b) {
  auto rank = [](const std::string& s) {
    if (s.empty()) return -1;
    int i = 0;
    for (const char* k : kStops) {
      if (s == k) return i;
      ++i;
    }
    return i;
  };
  return rank(b) > rank(a) ? b : a;
}

// One time window of a chain model's training (the rope's, fit/rope_fit.h).
struct WindowStop {
  double start = 0, end = 0;  // seconds
  int iterations = 0;         // of its optimiser
  std::string stop;           // as FitReport::stop
};

struct FitReport {
  FitStatus status = FitStatus::ok;
  std::string message;  // why, when status != ok

  std::string model;                  // "spring", ...
  std::vector<Parameter> parameters;  // in report order

  // How well keys and physics were met.
  double max_key_miss = 0;       // scene units, over keys with a position (0 without one)
  double rms_key_miss = 0;       // scene units, over keys with a position (0 without one)
  double max_velocity_miss = 0;  // scene units / s, over keys with a velocity (0 without one)
  double rms_residual = 0;       // nondimensional main residual (term 0), RMS over the diagnostic grid
  Losses final_loss;

  // "closed-form": the keys' free oscillation met them and the physics without training (0 iterations);
  // "trained": the network was trained; "interpolant": keys too dense for physics, not fitted.
  std::string solver;

  int adam_iterations = 0;
  int lbfgs_iterations = 0;
  int lm_iterations = 0;
  int varpro_iterations = 0;
  std::string optimizer;   // the one that trained ("variable-projection", "lbfgs", "levenberg-marquardt"); empty without training
  bool capped = false;     // training stopped at an iteration cap or the wall-clock budget (curve still used)
  bool converged = false;  // training stopped because the curve stopped moving
  // How training ended (kStops above); empty without training. A chain's: its least converged window's
  // (the latest of kStops among `windows`), each window's in `windows`.
  std::string stop;
  std::vector<WindowStop> windows;
  int evaluations = 0;
  double seconds = 0;

  Waterfall waterfall;  // empty when diagnostics were not requested
  ChainMap chain;       // empty but for chain models with diagnostics

  // Whether o trained the fit (its name is `optimizer`). The report and the EXR header give its count then,
  // 0 included (a window that starts at its optimum takes no step), and the others' only where they ran.
  bool trained_by(Optimizer o) const { return optimizer == to_string(o); }

  const Parameter* parameter(std::string_view name) const {
    for (const Parameter& p : parameters)
      if (p.name == name) return &p;
    return nullptr;
  }
  // The parameter's first number, NaN when the model has no such parameter.
  double value(std::string_view name) const {
    const Parameter* p = parameter(name);
    return p && !p->value.empty() ? p->value[0] : NAN;
  }
};

}  // namespace pinnbake::fit
