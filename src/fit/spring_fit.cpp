#include "fit/spring_fit.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <mutex>
#include <string>

#include "core/clock.h"
#include "core/error.h"
#include "core/text.h"
#include "fit/estimate.h"
#include "fit/key_correction.h"
#include "physics/spring.h"

namespace pinnbake::fit {

const char* to_string(KeyMode m) { return m == KeyMode::exact ? "exact" : "soft"; }

namespace {

Eigen::MatrixXd linspace_row(int n) {
  if (n == 1) return Eigen::MatrixXd::Constant(1, 1, 0.5);
  return Eigen::VectorXd::LinSpaced(n, 0.0, 1.0).transpose();
}

// Gauss-Legendre nodes and weights on [-1, 1] (Newton on the Legendre polynomial from Tricomi's guess).
struct GaussRule {
  std::vector<double> x, w;
};
GaussRule compute_gauss_legendre(int q) {
  GaussRule r;
  r.x.assign(static_cast<std::size_t>(q), 0);
  r.w.assign(static_cast<std::size_t>(q), 0);
  for (int i = 0; i < q; ++i) {
    double z = std::cos(M_PI * (i + 0.75) / (q + 0.5)), dp = 1;
    for (int it = 0; it < 100; ++it) {
      double p0 = 1, p1 = z;
      for (int k = 2; k <= q; ++k) {
        const double p2 = ((2 * k - 1) * z * p1 - (k - 1) * p0) / k;
        p0 = p1, p1 = p2;
      }
      if (q == 1) p1 = z, p0 = 1;
      dp = q * (z * p1 - p0) / (z * z - 1);
      const double dz = p1 / dp;
      z -= dz;
      if (std::abs(dz) < 1e-16) break;
    }
    r.x[static_cast<std::size_t>(q - 1 - i)] = z;
    r.w[static_cast<std::size_t>(q - 1 - i)] = 2 / ((1 - z * z) * dp * dp);
  }
  return r;
}
// Each rule computed once per process: a rule is a few Newton steps of q terms per node, q^2 work that
// every fit of a bake would repeat for the same few orders.
const GaussRule& gauss_legendre(int q) {
  static std::mutex mutex;
  static std::map<int, GaussRule> rules;
  const std::lock_guard<std::mutex> lock(mutex);
  auto it = rules.find(q);
  if (it == rules.end()) it = rules.emplace(q, compute_gauss_legendre(q)).first;
  return it->second;  // std::map nodes stay where they are
}

// Optimizer::lm's collocation: Gauss-Legendre nodes in each stretch between 0, the key times and 1, about
// `total` over the clip shared out by length and at least kGaussPerInterval per stretch; weights the rule's
// (they sum to 1, the clip's length). The optimum of the spring objective is smooth inside a stretch and
// kinks (f''' jumps) at keys: a rule per stretch integrates it to high order, where equal spacing across a
// kink converges at first order.
void gauss_collocation(const std::vector<UnitKey>& keys, int total, Eigen::MatrixXd& points, std::vector<double>& weights) {
  std::vector<double> bp{0.0, 1.0};
  for (const UnitKey& k : keys) bp.push_back(std::clamp(k.tau, 0.0, 1.0));
  std::sort(bp.begin(), bp.end());
  bp.erase(std::unique(bp.begin(), bp.end(), [](double a, double b) { return b - a < 1e-12; }), bp.end());
  std::vector<double> tau;
  weights.clear();
  for (std::size_t s = 0; s + 1 < bp.size(); ++s) {
    const double L = bp[s + 1] - bp[s];
    const GaussRule& rule = gauss_legendre(std::max(kGaussPerInterval, static_cast<int>(std::ceil(L * total))));
    for (std::size_t i = 0; i < rule.x.size(); ++i) {
      tau.push_back(bp[s] + L * (rule.x[i] + 1) / 2);
      weights.push_back(L * rule.w[i] / 2);
    }
  }
  points = Eigen::Map<const Eigen::MatrixXd>(tau.data(), 1, static_cast<Eigen::Index>(tau.size()));
}

// Whether the loss is a plain sum of squares (the least-squares optimisers' form, fit/train.h): exact keys,
// zero rest length, no energy term.
bool least_squares_form(const FitSettings& s) { return s.keys == KeyMode::exact && s.rest_length == 0 && s.w_energy == 0; }

// Everything a spring fit needs before training: the unit problem and the spring's constants in unit terms.
struct Prepared {
  Scaling scaling;
  std::vector<UnitKey> keys;
  physics::SpringConstants constants;
  int collocation = 0;
  Baseline baseline;  // empty: none
  // The baseline is an exact solution of the model (a free oscillation) or the objective's optimum (the
  // least-bending curve at the held prior): where it meets the keys no training could improve on it.
  bool baseline_optimal = false;
  std::vector<std::pair<std::string, std::string>> held;  // parameter (report name) -> why it is held
  std::vector<std::string> notes;                          // further notes for the report's message
};

// The spring as the estimate's free oscillations see it: the anchor (or a free offset) and gravity.
EstimateOptions oscillation_options(const physics::SpringConstants& c) {
  EstimateOptions eo;
  eo.anchor = c.anchor;
  eo.anchor_free = c.learn_anchor;
  eo.gravity = c.gravity;
  return eo;
}

// The keys' least-squares free oscillation at the starting frequency and damping: it solves the spring's
// equation (zero rest length) for those, so with learned ones the network carries only their correction,
// and with keys on a free oscillation the fit starts on the answer. None where it would be no guide: keys
// it misses by more than kMaxBaselineMiss (keys off a physical path, or a given start frequency far from
// theirs: a start on that wrong oscillation, with N = 0, trained into a wrong minimum, 3.3 rad/s for 2 in
// FitSpring.LearnsTheFrequencyFromPositionKeys), or a curve that is not finite on the clip.
// A learned anchor starts where b's offset puts it, so that b solves the model at its starting constants.
Baseline spring_baseline(const std::vector<UnitKey>& keys, physics::SpringConstants& c) {
  constexpr int kChecks = 64;
  const double omega = std::sqrt(c.omega2);
  if (!(omega > 0)) return {};
  const FreeOscillation fo = free_oscillation(keys, oscillation_options(c), omega, std::min(kMaxZeta, c.gamma / (2 * omega)));
  if (!(std::sqrt(fo.residual / (3.0 * fo.equations)) <= kMaxBaselineMiss)) return {};
  for (int i = 0; i <= kChecks; ++i)
    if (!fo.at(static_cast<double>(i) / kChecks).allFinite()) return {};
  if (c.learn_anchor) c.anchor = fo.c - c.gravity / c.omega2;
  return [fo](double tau) { return fo.at(tau); };
}

Prepared prepare(const Problem& problem, const FitSettings& s) {
  check_problem(problem);
  check_settings(s);
  Prepared pr;
  const Eigen::Vector3d anchor_x = s.anchor_mode == AnchorMode::parent_origin
                                       ? Eigen::Vector3d::Zero()
                                       : Eigen::Vector3d(s.anchor[0], s.anchor[1], s.anchor[2]);
  pr.scaling = make_scaling(problem, anchor_x);
  pr.keys = unit_keys(problem, pr.scaling);
  const int K = static_cast<int>(pr.keys.size());
  const double T = pr.scaling.T, S = pr.scaling.S;

  physics::SpringConstants& c = pr.constants;
  c.anchor = pr.scaling.y(anchor_x);
  c.gravity = Eigen::Vector3d(s.gravity[0], s.gravity[1], s.gravity[2]) * (T * T / S);
  c.rest_length = s.rest_length / S;
  c.gamma = s.damping / s.mass * T;

  // Identifiability (docs/in-betweens.md): per axis the keys hold key_equations() values. The free motion's
  // start position and velocity take two, the keys need one more to show that they lie on a spring at all
  // (with exactly as many values as unknowns any keys do), and each parameter the fit is to determine one
  // of its own, in this order: the frequency (unless given and held), a learned anchor, a learned damping.
  // A parameter left without its value is held (at the settings' value, the frequency at the least-motion
  // prior), never picked by the scan's rounding or left to training: every value of it meets the keys.
  const int values = key_equations(pr.keys);
  int extra = values - 3;
  const std::string counted = "not identifiable from " + std::to_string(K) + " key(s) (" + std::to_string(values) +
                              " value(s) per axis: the start state takes two, evidence of a spring one, each parameter "
                              "before this one one)";
  const bool omega_needed = !s.stiffness || s.learn_stiffness;
  const bool omega_identified = omega_needed && extra >= 1;
  if (omega_identified) --extra;
  c.learn_anchor = s.anchor_mode == AnchorMode::learned && extra >= 1;
  if (c.learn_anchor) --extra;
  if (s.anchor_mode == AnchorMode::learned && !c.learn_anchor)
    pr.held.push_back({"anchor", counted + ": held at the given point"});
  // A damping the keys cannot identify would only let the fit drift off the given one (fit_bench's
  // appendix A, one key with position and velocity: 3 m off the undamped truth with it learned).
  c.learn_gamma = s.learn_damping && extra >= 1;
  if (s.learn_damping && !c.learn_gamma)
    pr.held.push_back({"damping", counted + ": held at the given " + format_number("%g", s.damping) + " N s/m"});
  c.learn_omega = s.learn_stiffness && omega_identified;
  if (s.stiffness) {
    c.omega2 = *s.stiffness / s.mass * T * T;
    if (omega_needed && !omega_identified)
      pr.held.push_back({"stiffness", counted + ": held at the given " + format_number("%g", *s.stiffness) + " N/m"});
  } else if (!omega_identified) {
    c.omega2 = kLeastMotionOmega * kLeastMotionOmega;
    pr.held.push_back({"stiffness", counted + ": every frequency meets the keys; held at the least-motion prior (omega = " +
                                       format_number("%.3g", kLeastMotionOmega / T) + " rad/s, the keys joined by free motion)"});
  } else {
    EstimateOptions eo = oscillation_options(c);
    eo.scan_damping = c.learn_gamma;
    eo.gamma = c.gamma;
    const SpringEstimate est = estimate_spring(pr.keys, eo);
    c.omega2 = est.omega2;
    if (c.learn_gamma) c.gamma = est.gamma;
    if (est.fast_rejected)
      pr.notes.push_back("stiffness: a faster spring meets the keys about as well; started from the fastest the keys show (half period >= the longest key interval)");
  }
  if (s.energy) c.energy = *s.energy / s.mass * T * T / (S * S);
  for (const UnitKey& k : pr.keys)
    if (k.has_position && k.has_velocity) {
      c.energy_key_position = k.y;
      c.energy_key_velocity = k.v;
      break;
    }
  c.residual_scale = std::max(1.0, c.omega2);
  if (s.baseline && s.keys == KeyMode::exact && c.rest_length == 0) {
    if (!s.stiffness && !omega_identified) {
      // The stiffness held at the least-motion prior: the least-bending curve through the keys is the
      // objective's optimum there (undamped, no energy term), so with keys it meets no training is needed.
      const LeastBending lb = least_bending(pr.keys, c.gravity);
      if (lb.valid) {
        pr.baseline = [lb](double tau) { return lb.at(tau); };
        pr.baseline_optimal = c.gamma == 0 && s.w_energy == 0;
      }
    } else {
      pr.baseline = spring_baseline(pr.keys, c);
      pr.baseline_optimal = pr.baseline != nullptr;
    }
  }
  pr.collocation = std::min(kMaxCollocation, std::max(s.collocation, kCollocationPerInterval * (K - 1) + 1));
  return pr;
}

// The spring's model, constraint and points, owned together so the TrainProblem's pointers stay valid.
struct SpringSetup {
  Prepared pr;
  physics::Spring model;
  std::shared_ptr<KeyCorrection> correction;  // exact keys; null for soft ones
  std::shared_ptr<KeyConstraint> constraint;  // exact: the correction; soft: the Ansatz's penalty form
  TrainProblem problem;

  SpringSetup(const Problem& p, const FitSettings& s)
      : pr(prepare(p, s)),
        model(pr.constants),
        correction(s.keys == KeyMode::exact ? std::make_shared<KeyCorrection>(pr.keys, pr.baseline) : nullptr),
        constraint(correction ? std::shared_ptr<KeyConstraint>(correction) : std::make_shared<Ansatz>(pr.keys, s.keys)) {
    problem.model = &model;
    problem.constraint = constraint.get();
    if (s.optimizer == Optimizer::varpro && least_squares_form(s))
      gauss_collocation(pr.keys, std::max(pr.collocation, kPointsPerFeature * varpro_features(pr.keys, pr.constants.omega2)), problem.collocation,
                        problem.collocation_weights);
    else if (s.optimizer == Optimizer::lm) gauss_collocation(pr.keys, pr.collocation, problem.collocation, problem.collocation_weights);
    else problem.collocation = linspace_row(pr.collocation);
    problem.grid = Eigen::VectorXd::LinSpaced(kDiagnosticColumns, 0.0, 1.0).transpose();
    for (int c = 0; c < kDiagnosticColumns; ++c)
      problem.column_times.push_back(pr.scaling.t0 + pr.scaling.T * c / (kDiagnosticColumns - 1.0));
    // The weights are the thesis's, which weigh terms in physical units (N^2, J^2, m^2): converted to the
    // unit terms here so that the thesis's appendix-A balance (physics ~100x the keys at m = k = 100,
    // T = 3 s) is what its weights give, then normalised so the largest is 1.
    // In logarithms: a mass of 1e-300 kg (in range) squares to 0 in doubles, and 0 / 0 was the loss.
    const double log_scale = std::log(s.mass) + std::log(pr.constants.residual_scale) - 2 * std::log(pr.scaling.T);
    const double log_m = std::log(s.w_momentum) + 2 * log_scale;
    const double log_e = std::log(s.w_energy) + 2 * (log_scale + std::log(pr.scaling.S));
    const double log_b = s.keys == KeyMode::soft ? std::log(s.w_keys) : -HUGE_VAL;
    const double largest = std::max({log_m, log_e, log_b});
    problem.weights = {std::exp(log_m - largest), std::exp(log_e - largest)};
    problem.key_weight = std::exp(log_b - largest);
  }
  SpringSetup(const SpringSetup&) = delete;
  SpringSetup& operator=(const SpringSetup&) = delete;
};

// The report's parameters, in the order the EXR header and the table show them, with how each was made:
// a learnable one is "learned" when training ran, "estimated" when the closed form answered (no iteration).
std::vector<Parameter> parameters(const physics::SpringConstants& k, const Prepared& pr, const FitSettings& s, bool trained) {
  const Scaling& scaling = pr.scaling;
  const double omega = std::sqrt(k.omega2) / scaling.T;
  const Eigen::Vector3d a = scaling.x(k.anchor);
  const char* fitted = trained ? "learned" : "estimated";
  const char* omega_source = k.learn_omega && trained ? "learned" : s.stiffness ? "given" : "estimated";
  std::vector<Parameter> out = {
      {"omega", "omega", "rad/s", {omega}, k.learn_omega, omega_source},
      {"stiffness", "k", "N/m", {s.mass * omega * omega}, k.learn_omega, ""},
      {"mass", "m", "kg", {s.mass}, false, "given"},
      {"damping", "c", "N s/m", {k.gamma / scaling.T * s.mass}, k.learn_gamma, k.learn_gamma ? fitted : "given"},
      {"anchor", "anchor", "m", {a[0], a[1], a[2]}, k.learn_anchor, k.learn_anchor ? fitted : "given"},
      {"rest_length", "L0", "m", {s.rest_length}, false, "given"},
  };
  out[1].source = out[0].source;
  for (const auto& [name, why] : pr.held)
    for (Parameter& p : out)
      if (p.name == name || (name == "stiffness" && p.name == "omega")) p.source = "held", p.why = why;
  return out;
}

// The report's message: the held parameters' reasons and the notes, in that order.
std::string prepared_message(const Prepared& pr) {
  std::string m;
  for (const auto& h : pr.held) m += (m.empty() ? "" : "; ") + h.first + " " + h.second;
  for (const std::string& n : pr.notes) m += (m.empty() ? "" : "; ") + n;
  return m;
}

// The stop's scene-unit tolerance on the unit field (y = (x - center) / S): the larger of the floor and
// the fraction of the extent. The error the stop accepts, and the untrained field's too (fit_spring).
double unit_tolerance(const FitSettings& s, double extent) { return std::max(s.stop_floor / extent, s.convergence); }

}  // namespace

void check_settings(const FitSettings& s) {
  auto bad = [](const std::string& what) { fail(Exit::usage, "fit settings: " + what); };
  if (s.collocation < 1 || s.collocation > kMaxCollocation) bad("collocation must be in [1, " + std::to_string(kMaxCollocation) + "]");
  if (!(s.mass > 0) || !std::isfinite(s.mass)) bad("mass must be > 0");
  if (s.stiffness && !(*s.stiffness > 0 && std::isfinite(*s.stiffness))) bad("stiffness must be > 0");
  if (!(s.damping >= 0) || !std::isfinite(s.damping)) bad("damping must be >= 0");
  if (!(s.rest_length >= 0) || !std::isfinite(s.rest_length)) bad("rest length must be >= 0");
  for (double w : {s.w_momentum, s.w_energy, s.w_keys})
    if (!(w >= 0) || !std::isfinite(w)) bad("loss weights must be >= 0");
  if (s.w_momentum == 0 && s.w_energy == 0) bad("w_momentum and w_energy cannot both be 0");
  if (s.network.inputs != 1 || s.network.outputs != 3 || s.network.width < 1 || s.network.hidden_layers < 1)
    bad("the spring network maps t to a 3D position with at least one hidden layer");
  if (s.adam_iterations < 0 || s.lbfgs_iterations < 0 || s.lm_iterations < 0 || s.varpro_iterations < 0) bad("iteration counts must be >= 0");
  if (!(s.convergence >= 0 && s.convergence <= 1)) bad("convergence must be in [0, 1]");
  if (!(s.stop_floor >= 0) || !std::isfinite(s.stop_floor)) bad("stop floor must be >= 0");
}

TrainSettings train_settings(const FitSettings& s, double extent) {
  TrainSettings t;
  t.network = s.network;
  t.seed = s.seed;
  t.adam_iterations = s.adam_iterations;
  t.adam_learning_rate = s.adam_learning_rate;
  t.lbfgs_iterations = s.lbfgs_iterations;
  t.lbfgs_tolerance = s.lbfgs_tolerance;
  t.lbfgs_history = s.lbfgs_history;
  t.optimizer = s.optimizer;
  // varpro where the least-squares form holds, else L-BFGS on the configured network.
  if (s.optimizer == Optimizer::varpro && !least_squares_form(s)) t.optimizer = Optimizer::lbfgs;
  t.varpro_iterations = s.varpro_iterations;
  t.lm_iterations = s.lm_iterations;
  // The tolerance as a move of the unit field per window.
  t.convergence = s.convergence > 0 ? unit_tolerance(s, extent) / kRemainingPerMovement : 0;
  t.max_seconds = s.max_seconds;
  t.diagnostics = s.diagnostics;
  return t;
}

int varpro_features(const std::vector<UnitKey>& keys, double omega2) {
  const int intervals = std::max(1, static_cast<int>(keys.size()) - 1);
  // In double until clamped: a hostile stiffness (fuzz: omega T 3e11) overflowed the cast to int.
  const double oscillation = std::ceil(kFeaturesPerRadian * std::sqrt(std::max(0.0, omega2)));
  const double wanted = std::max(static_cast<double>(kFeaturesPerInterval) * intervals, oscillation);
  return static_cast<int>(std::clamp(wanted, static_cast<double>(kMinFeatures), static_cast<double>(kMaxFeatures)));
}

Curve::Curve(Field field, Scaling scaling) : field_(std::move(field)), scaling_(scaling) {}

void Curve::evaluate(const std::vector<double>& times, std::vector<Eigen::Vector3d>* pos,
                     std::vector<Eigen::Vector3d>* vel) const {
  const int n = static_cast<int>(times.size());
  Eigen::MatrixXd tau(1, n);
  for (int j = 0; j < n; ++j) tau(0, j) = scaling_.tau(times[static_cast<std::size_t>(j)]);
  const physics::Streams f = field_.evaluate(tau, 1);
  if (pos) pos->resize(static_cast<std::size_t>(n));
  if (vel) vel->resize(static_cast<std::size_t>(n));
  for (int j = 0; j < n; ++j) {
    if (pos) (*pos)[static_cast<std::size_t>(j)] = scaling_.x(f.value().col(j));
    if (vel) (*vel)[static_cast<std::size_t>(j)] = f.d(0).col(j) * (scaling_.S / scaling_.T);
  }
}

ObjectiveProbe spring_objective(const Problem& problem, const FitSettings& settings) {
  auto setup = std::make_shared<SpringSetup>(problem, settings);
  ObjectiveProbe probe = objective_probe(setup->problem, train_settings(settings, setup->pr.scaling.S));
  auto f = std::move(probe.f);
  probe.f = [setup, f](const Eigen::VectorXd& x, Eigen::VectorXd* grad) { return f(x, grad); };
  return probe;
}

namespace {

// The settings of a refit of a trained varpro fit whose learned physics `k` (unit terms) asks for a
// larger basis than the one it was trained with: the stiffness and the damping start where the first fit
// ended, so the basis is sized by the stiffness the keys show.
FitSettings refit_settings(FitSettings s, const physics::SpringConstants& k, const Scaling& scaling) {
  s.stiffness = s.mass * k.omega2 / (scaling.T * scaling.T);
  if (s.learn_damping) s.damping = s.mass * k.gamma / scaling.T;
  return s;
}

// The refit's candidate starts (TrainSettings::varpro_starts): the learned physics with the damping at
// each of kRefitZetas of critical. A damping the first fit left in the softplus's flat tail (physics/
// spring.h) has vanishing steps there: hand-placed-23 of tools/corpus.h walked from the estimate's omega T
// 0.8 to 16.9 on 48 features and left its damping at 1e-28 (the oracle's: 0.197, 6e-3 of critical; the
// curve 1.1e-3 off). The scan keeps the learned start where it is lowest (an optimum at 0 damping).
std::vector<Eigen::VectorXd> refit_starts(const physics::Spring& model, const physics::SpringConstants& k) {
  std::vector<Eigen::VectorXd> out;
  if (!k.learn_gamma) return out;
  const std::vector<double> start = model.initial_params();
  for (double zeta : kRefitZetas) {
    Eigen::VectorXd th = Eigen::Map<const Eigen::VectorXd>(start.data(), static_cast<Eigen::Index>(start.size()));
    th[k.learn_omega ? 1 : 0] = physics::softplus_inverse(zeta * 2 * std::sqrt(k.omega2));
    out.push_back(th);
  }
  return out;
}

}  // namespace

Fit fit_spring(const Problem& problem, const FitSettings& s, const FitObserver& observer) {
  const auto started = Clock::now();
  auto first = std::make_unique<const SpringSetup>(problem, s);
  const SpringSetup* setup_ptr = first.get();
  const Prepared& pr = first->pr;
  const Scaling& scaling = pr.scaling;
  const physics::SpringConstants& c = pr.constants;
  const int K = static_cast<int>(pr.keys.size());
  TrainSettings ts = train_settings(s, scaling.S);
  ts.zero_output = pr.baseline != nullptr;
  if (ts.optimizer == Optimizer::varpro) {
    ts.network = {1, varpro_features(pr.keys, pr.constants.omega2), 1, 3};
    // The model's parameters start with log omega^2 when the stiffness is learned (physics/spring.h).
    if (c.learn_omega) {
      const std::vector<double> start = setup_ptr->model.initial_params();
      for (int i = -kScanSteps; i <= kScanSteps; ++i) {
        if (i == 0) continue;
        Eigen::VectorXd th = Eigen::Map<const Eigen::VectorXd>(start.data(), static_cast<Eigen::Index>(start.size()));
        th[0] += 2 * std::log(kScanFactor) * i / kScanSteps;
        ts.varpro_starts.push_back(th);
      }
    }
  }
  nn::MlpShape shape = ts.network;

  Fit result;
  FitReport& rep = result.report;
  rep.model = "spring";
  rep.message = prepared_message(pr);
  rep.parameters = parameters(c, pr, s, false);

  // A stiffness no clip can show (omega T beyond kMaxOmegaT) would only be found out after training.
  if (!(std::sqrt(c.omega2) <= kMaxOmegaT)) {
    rep.status = FitStatus::diverged;
    rep.message = "stiffness out of reach (omega T = " + std::to_string(std::sqrt(c.omega2)) + " > " +
                  std::to_string(static_cast<int>(kMaxOmegaT)) + ")";
    rep.seconds = seconds_since(started);
    return result;
  }

  auto finish_keys = [&](const Curve& curve) {
    std::vector<double> times;
    for (const Key& k : problem.keys) times.push_back(k.time);
    std::vector<Eigen::Vector3d> pos, vel;
    curve.evaluate(times, &pos, &vel);
    double sum = 0;
    int positions = 0;
    rep.max_key_miss = rep.max_velocity_miss = 0;
    for (int k = 0; k < K; ++k) {
      const Key& key = problem.keys[static_cast<std::size_t>(k)];
      if (key.position) {
        const double m = (pos[static_cast<std::size_t>(k)] - *key.position).norm();
        rep.max_key_miss = std::max(rep.max_key_miss, m);
        sum += m * m;
        ++positions;
      }
      if (key.velocity) rep.max_velocity_miss = std::max(rep.max_velocity_miss, (vel[static_cast<std::size_t>(k)] - *key.velocity).norm());
    }
    rep.rms_key_miss = positions ? std::sqrt(sum / positions) : 0;
  };

  // Keys this dense already are the curve: the network would only add noise between them. Not so
  // without a position at every key: there only the physics sets the positions.
  const bool all_positions = std::all_of(problem.keys.begin(), problem.keys.end(), [](const Key& k) { return k.position.has_value(); });
  if (K - 1 > kDenseKeyIntervals && all_positions) {
    rep.status = FitStatus::dense_keys;
    rep.solver = "interpolant";
    rep.message = std::to_string(K) + " keys: denser than " + std::to_string(kDenseKeyIntervals) +
                  " intervals per clip, the key interpolant is used as is";
    const nn::Mlp net(shape);
    result.curve = std::make_shared<Curve>(Field(net, Eigen::VectorXd::Zero(net.num_params()), setup_ptr->constraint, false), scaling);
    finish_keys(*result.curve);
    rep.seconds = seconds_since(started);
    return result;
  }

  // Keys on a free oscillation (float32 keys of a spring, or within the stop's tolerance of one), or keys
  // whose stiffness is held (the least-bending baseline through them), need no training: with N = 0 the
  // field meets the keys exactly and lies within the baseline correction of b, an exact solution of the
  // spring at the starting constants or the objective's optimum, so no training could bring it closer to
  // the physics than the stop asks (tests/fit/spring_fit_test.cpp KeysOnAFreeOscillation...).
  if (pr.baseline && pr.baseline_optimal && s.convergence > 0 &&
      setup_ptr->correction->baseline_correction(setup_ptr->problem.grid) <= unit_tolerance(s, scaling.S)) {
    ts.adam_iterations = ts.lbfgs_iterations = ts.lm_iterations = ts.varpro_iterations = 0;
    rep.converged = true;
  }

  nn::Mlp net(shape);
  TrainObserver watch;
  if (observer)
    watch = [&](int iteration, const Eigen::VectorXd& x) {
      return observer(iteration, Curve(Field(net, x.head(net.num_params()), setup_ptr->constraint, true), scaling));
    };
  Trained t = train(setup_ptr->problem, ts, watch);

  // The basis's adequacy for what was learned: the width is set by the start's stiffness, and a fit that
  // learned a stiffer spring than its start (the classical estimate sees keys far off any spring as a soft
  // one) was solved on a basis too coarse for its own answer. Such a fit is trained again on the basis its
  // learned stiffness asks for, from its learned physics (refit_settings), and that one is the answer (its
  // waterfall is the refit's; the iterations count both).
  std::unique_ptr<const SpringSetup> second;
  if (ts.optimizer == Optimizer::varpro && c.learn_omega && t.varpro_iterations > 1 && !t.failed && !t.capped) {
    const physics::SpringConstants k = setup_ptr->model.resolve(t.x.data() + t.network_params);
    const double left = s.max_seconds > 0 ? s.max_seconds - seconds_since(started) : 1;  // s; 0: no budget
    if (std::isfinite(k.omega2) && std::sqrt(k.omega2) <= kMaxOmegaT && left > 0 &&
        varpro_features(pr.keys, k.omega2) > kRefitGrowth * ts.network.width) {
      second = std::make_unique<const SpringSetup>(problem, refit_settings(s, k, scaling));
      TrainSettings ts2 = ts;
      ts2.network = {1, varpro_features(pr.keys, k.omega2), 1, 3};
      ts2.varpro_starts = refit_starts(second->model, second->pr.constants);
      ts2.zero_output = second->pr.baseline != nullptr;
      if (s.max_seconds > 0) ts2.max_seconds = left;
      const nn::Mlp net2(ts2.network);
      const SpringSetup* was = setup_ptr;
      const nn::Mlp net1 = net;
      setup_ptr = second.get();  // the observer's curves are the refit's from here
      net = net2;
      Trained t2 = train(setup_ptr->problem, ts2, watch);
      if (t2.failed) {  // the first fit stands
        setup_ptr = was;
        net = net1;
      } else {
        t2.varpro_iterations += t.varpro_iterations;  // the report counts both fits' work
        t2.evaluations += t.evaluations;
        t = std::move(t2);
      }
    }
  }

  const physics::SpringConstants learned = setup_ptr->model.resolve(t.x.data() + t.network_params);
  const bool trained = t.adam_iterations + t.lbfgs_iterations + t.lm_iterations + t.varpro_iterations > 0;
  rep.solver = trained ? "trained" : "closed-form";
  rep.parameters = parameters(learned, pr, s, trained);
  rep.final_loss = std::move(t.final_loss);
  rep.rms_residual = t.rms_residual;
  rep.adam_iterations = t.adam_iterations;
  rep.lbfgs_iterations = t.lbfgs_iterations;
  rep.lm_iterations = t.lm_iterations;
  rep.varpro_iterations = t.varpro_iterations;
  if (trained) {
    rep.optimizer = to_string(t.optimizer);
    rep.stop = t.stop;
  }
  rep.evaluations = t.evaluations;
  rep.capped = t.capped;
  rep.converged = rep.converged || t.converged;
  rep.waterfall = std::move(t.waterfall);
  result.curve = std::make_shared<Curve>(Field(net, t.x.head(t.network_params), setup_ptr->constraint, true), scaling);
  finish_keys(*result.curve);

  std::string why;
  if (t.failed) why = "training produced a non-finite loss";
  else if (!(std::sqrt(learned.omega2) <= kMaxOmegaT)) why = "stiffness ran away (omega T = " + std::to_string(std::sqrt(learned.omega2)) + ")";
  else if (!std::isfinite(rep.final_loss.get("total")) || !std::isfinite(rep.rms_residual) || !std::isfinite(rep.max_key_miss) ||
           !std::isfinite(rep.max_velocity_miss))
    why = "the fitted curve is not finite";
  if (!why.empty()) {
    rep.status = FitStatus::diverged;
    rep.message = why;
    result.curve.reset();
  }
  rep.seconds = seconds_since(started);
  return result;
}

}  // namespace pinnbake::fit
