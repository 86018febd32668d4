#include "fit/train.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <string>

#include "core/error.h"
#include "fit/estimate.h"
#include "fit/input.h"
#include "nn/optim.h"
#include "physics/spring.h"

namespace pinnbake::fit {

const char* to_string(KeyMode m) { return m == KeyMode::exact ? "exact" : "soft"; }

// d xi / d tau for the network input xi = 2 tau - 1 (fit/input.h); const, so local to this file.
constexpr double kInputScale = 2;

Eigen::MatrixXd net_input(const Eigen::VectorXd& tau) {
  return (kInputScale * tau.array() - 1).matrix().transpose();
}

void to_tau_derivatives(Eigen::MatrixXd& streams, int n, int order) {
  if (order >= 1) streams.middleCols(n, n) *= kInputScale;
  if (order >= 2) streams.middleCols(2 * n, n) *= kInputScale * kInputScale;
}

const char* to_string(FitStatus s) {
  switch (s) {
    case FitStatus::ok: return "ok";
    case FitStatus::diverged: return "diverged";
    case FitStatus::dense_keys: return "dense-keys";
  }
  return "?";
}

namespace {

// Snapshots for the waterfall: every iteration up to here, then geometrically spaced.
constexpr int kDenseSnapshotIterations = 16;
// Convergence: the unit curve moved less than FitSettings::convergence over kConvergenceWindows
// consecutive windows of kConvergenceWindow iterations.
constexpr int kConvergenceWindow = 20;
constexpr int kConvergenceWindows = 2;
constexpr double kSnapshotGrowth = 1.05;

Eigen::VectorXd linspace(int n) {
  if (n == 1) return Eigen::VectorXd::Constant(1, 0.5);
  return Eigen::VectorXd::LinSpaced(n, 0.0, 1.0);
}


// Everything a fit needs before training: the unit problem and the spring's constants in unit terms.
struct Prepared {
  Scaling scaling;
  std::vector<UnitKey> keys;
  physics::SpringConstants constants;
  int collocation = 0;
  std::string message;  // a note for the report, e.g. an unidentifiable stiffness
};

class Trainer {
 public:
  Trainer(const FitSettings& s, const Prepared& pr)
      : s_(s), keys_(pr.keys), ansatz_(keys_, s.keys), model_(pr.constants), net_(s.network),
        P_(net_.num_params()), Q_(model_.num_params()) {
    tau_c_ = linspace(pr.collocation);
    in_c_ = net_input(tau_c_);
    tab_c_ = ansatz_.table(tau_c_);
    Eigen::VectorXd tk(keys_.size());
    for (std::size_t i = 0; i < keys_.size(); ++i) tk[static_cast<Eigen::Index>(i)] = keys_[i].tau;
    in_k_ = net_input(tk);
    tab_k_ = ansatz_.table(tk);
    for (const UnitKey& k : keys_) velocity_keys_ += k.has_velocity ? 1 : 0;
    const Eigen::VectorXd tau_g = Eigen::VectorXd::LinSpaced(kDiagnosticColumns, 0.0, 1.0);
    in_g_ = net_input(tau_g);
    tab_g_ = ansatz_.table(tau_g);
    // The weights are the thesis's, which weigh terms in physical units (N^2, J^2, m^2): converted to the
    // unit terms here so that the thesis's appendix-A balance (physics ~100x the keys at m = k = 100,
    // T = 3 s) is what its weights give, then normalised so the largest is 1.
    const double rs = pr.constants.residual_scale, T2 = pr.scaling.T * pr.scaling.T;
    w_m_ = s.w_momentum * std::pow(s.mass * rs / T2, 2);
    w_e_ = s.w_energy * std::pow(s.mass * pr.scaling.S * rs / T2, 2);
    w_b_ = s.keys == KeyMode::soft ? s.w_keys : 0;
    const double largest = std::max({w_m_, w_e_, w_b_});
    w_m_ /= largest;
    w_e_ /= largest;
    w_b_ /= largest;
  }

  int P() const { return P_; }
  int Q() const { return Q_; }
  const nn::Mlp& net() const { return net_; }
  const physics::Spring& model() const { return model_; }
  const Ansatz& ansatz() const { return ansatz_; }

  Eigen::VectorXd initial_point() const {
    Eigen::VectorXd x(P_ + Q_);
    net_.init_params(s_.seed, x.head(P_));
    const auto th = model_.initial_params();
    for (int i = 0; i < Q_; ++i) x[P_ + i] = th[static_cast<std::size_t>(i)];
    return x;
  }

  double objective(const Eigen::VectorXd& x, Eigen::VectorXd& grad) {
    grad.setZero();
    const auto p = x.head(P_);
    const double* theta = x.data() + P_;
    const int n = static_cast<int>(tau_c_.size());
    physics_forward(p, in_c_, tab_c_, ws_c_, f_c_);
    df_c_.setZero(3, 3 * n);
    Eigen::VectorXd dth = Eigen::VectorXd::Zero(Q_);
    const physics::Terms t = model_.evaluate(f_c_, n, theta, w_m_, w_e_, &df_c_, dth.data());
    physics_backward(p, tab_c_, df_c_, ws_c_, grad.head(P_));
    double Lb = 0;
    if (w_b_ > 0) Lb = key_loss(p, &grad);
    grad.tail(Q_) += dth;
    return w_m_ * t.momentum + w_e_ * t.energy + w_b_ * Lb;
  }

  LossTerms terms_at(const Eigen::VectorXd& x) {
    const auto p = x.head(P_);
    const int n = static_cast<int>(tau_c_.size());
    physics_forward(p, in_c_, tab_c_, ws_c_, f_c_);
    const physics::Terms t = model_.evaluate(f_c_, n, x.data() + P_, w_m_, w_e_ > 0 ? w_e_ : 1, nullptr, nullptr);
    const double Lb = key_loss(p, nullptr);
    const double energy = w_e_ > 0 ? t.energy : 0;
    return LossTerms{t.momentum, energy, Lb, w_m_ * t.momentum + w_e_ * energy + w_b_ * Lb};
  }

  // One waterfall row at x.
  void snapshot(const Eigen::VectorXd& x, int iteration, Waterfall& wf) {
    const auto p = x.head(P_);
    const int n = kDiagnosticColumns;
    physics_forward(p, in_g_, tab_g_, ws_g_, f_g_);
    const physics::Terms t = model_.evaluate(f_g_, n, x.data() + P_, 1, w_e_ > 0 ? 1 : 0, nullptr, nullptr);
    std::vector<double> key_sq(static_cast<std::size_t>(n), 0.0);
    const std::vector<double> misses = key_misses(p);
    for (std::size_t k = 0; k < keys_.size(); ++k) {
      const auto c = static_cast<std::size_t>(std::lround(std::clamp(keys_[k].tau, 0.0, 1.0) * (n - 1)));
      key_sq[c] += misses[k];
    }
    for (int c = 0; c < n; ++c) {
      const double m = t.residual.col(c).squaredNorm();
      const double e = w_e_ > 0 ? t.energy_residual[c] * t.energy_residual[c] : 0;
      const double kk = key_sq[static_cast<std::size_t>(c)];
      wf.momentum.push_back(static_cast<float>(m));
      wf.energy.push_back(static_cast<float>(e));
      wf.keys.push_back(static_cast<float>(kk));
      wf.total.push_back(static_cast<float>(w_m_ * m + w_e_ * e + w_b_ * kk));
    }
    wf.iterations.push_back(iteration);
    wf.history.push_back(terms_at(x));
  }

  // The unit curve on the diagnostic grid (3 x columns), for the convergence test.
  Eigen::MatrixXd grid_curve(const Eigen::VectorXd& x) {
    physics_forward(x.head(P_), in_g_, tab_g_, ws_g_, f_g_);
    return f_g_.leftCols(kDiagnosticColumns);
  }

  double grid_rms_residual(const Eigen::VectorXd& x) {
    physics_forward(x.head(P_), in_g_, tab_g_, ws_g_, f_g_);
    const physics::Terms t = model_.evaluate(f_g_, kDiagnosticColumns, x.data() + P_, 1, 0, nullptr, nullptr);
    return std::sqrt(t.residual.squaredNorm() / kDiagnosticColumns);
  }

 private:
  void physics_forward(const Eigen::Ref<const Eigen::VectorXd>& p, const Eigen::MatrixXd& in, const Ansatz::Table& tab,
                       nn::Workspace& ws, Eigen::MatrixXd& f) const {
    net_.forward(p, in, 2, ws);
    to_tau_derivatives(ws.out, tab.n, 2);
    Ansatz::wrap(tab, ws.out, 2, &f);
  }

  void physics_backward(const Eigen::Ref<const Eigen::VectorXd>& p, const Ansatz::Table& tab, const Eigen::MatrixXd& df,
                        nn::Workspace& ws, Eigen::Ref<Eigen::VectorXd> grad) const {
    Ansatz::adjoint(tab, df, 2, &ws.d_out);
    to_tau_derivatives(ws.d_out, tab.n, 2);
    net_.backward(p, ws, grad);
  }

  // Per key: squared position miss + squared velocity miss (unit problem).
  std::vector<double> key_misses(const Eigen::Ref<const Eigen::VectorXd>& p) {
    const int K = static_cast<int>(keys_.size());
    net_.forward(p, in_k_, 1, ws_k_);
    to_tau_derivatives(ws_k_.out, K, 1);
    Ansatz::wrap(tab_k_, ws_k_.out, 1, &f_k_);
    std::vector<double> out(static_cast<std::size_t>(K));
    for (int k = 0; k < K; ++k) {
      double m = (f_k_.col(k) - keys_[static_cast<std::size_t>(k)].y).squaredNorm();
      if (keys_[static_cast<std::size_t>(k)].has_velocity) m += (f_k_.col(K + k) - keys_[static_cast<std::size_t>(k)].v).squaredNorm();
      out[static_cast<std::size_t>(k)] = m;
    }
    return out;
  }

  // L_b = mean position-key miss^2 + mean velocity-key miss^2 (thesis eq. 13); adds w_b dL_b/dp to grad.
  double key_loss(const Eigen::Ref<const Eigen::VectorXd>& p, Eigen::VectorXd* grad) {
    const int K = static_cast<int>(keys_.size());
    net_.forward(p, in_k_, 1, ws_k_);
    to_tau_derivatives(ws_k_.out, K, 1);
    Ansatz::wrap(tab_k_, ws_k_.out, 1, &f_k_);
    df_k_.setZero(3, 2 * K);
    double Lp = 0, Lv = 0;
    for (int k = 0; k < K; ++k) {
      const UnitKey& key = keys_[static_cast<std::size_t>(k)];
      const Eigen::Vector3d e = f_k_.col(k) - key.y;
      Lp += e.squaredNorm() / K;
      df_k_.col(k) = w_b_ * 2 * e / K;
      if (key.has_velocity) {
        const Eigen::Vector3d ev = f_k_.col(K + k) - key.v;
        Lv += ev.squaredNorm() / velocity_keys_;
        df_k_.col(K + k) = w_b_ * 2 * ev / velocity_keys_;
      }
    }
    if (grad) {
      Ansatz::adjoint(tab_k_, df_k_, 1, &ws_k_.d_out);
      to_tau_derivatives(ws_k_.d_out, K, 1);
      net_.backward(p, ws_k_, grad->head(P_));
    }
    return Lp + Lv;
  }

  const FitSettings& s_;
  std::vector<UnitKey> keys_;
  Ansatz ansatz_;
  physics::Spring model_;
  nn::Mlp net_;
  int P_, Q_;
  int velocity_keys_ = 0;
  double w_m_ = 0, w_e_ = 0, w_b_ = 0;
  Eigen::VectorXd tau_c_;
  Eigen::MatrixXd in_c_, in_k_, in_g_;
  Ansatz::Table tab_c_, tab_k_, tab_g_;
  nn::Workspace ws_c_, ws_k_, ws_g_;
  Eigen::MatrixXd f_c_, df_c_, f_k_, df_k_, f_g_;
};

// Rows of the final waterfall: log-spaced over the iterations run, each the latest snapshot at or before
// its target iteration (a short training repeats rows; their iteration labels say so).
Waterfall resample_rows(const Waterfall& snaps, int total_iterations, const std::vector<double>& times) {
  Waterfall out;
  out.times = times;
  const int cols = static_cast<int>(times.size());
  for (int r = 0; r < kDiagnosticRows; ++r) {
    const double target = std::pow(total_iterations + 1.0, static_cast<double>(r) / (kDiagnosticRows - 1)) - 1;
    int pick = 0;
    for (int i = 0; i < snaps.rows(); ++i)
      if (snaps.iterations[static_cast<std::size_t>(i)] <= target + 1e-9) pick = i;
    if (r == kDiagnosticRows - 1) pick = snaps.rows() - 1;
    out.iterations.push_back(snaps.iterations[static_cast<std::size_t>(pick)]);
    out.history.push_back(snaps.history[static_cast<std::size_t>(pick)]);
    const auto from = static_cast<std::ptrdiff_t>(pick) * cols;
    out.momentum.insert(out.momentum.end(), snaps.momentum.begin() + from, snaps.momentum.begin() + from + cols);
    out.energy.insert(out.energy.end(), snaps.energy.begin() + from, snaps.energy.begin() + from + cols);
    out.keys.insert(out.keys.end(), snaps.keys.begin() + from, snaps.keys.begin() + from + cols);
    out.total.insert(out.total.end(), snaps.total.begin() + from, snaps.total.begin() + from + cols);
  }
  return out;
}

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
  if (s.adam_iterations < 0 || s.lbfgs_iterations < 0) bad("iteration counts must be >= 0");
  if (!(s.convergence >= 0 && s.convergence <= 1)) bad("convergence must be in [0, 1]");
}

Curve::Curve(nn::Mlp net, Eigen::VectorXd params, Ansatz ansatz, Scaling scaling, bool use_network)
    : net_(std::move(net)), params_(std::move(params)), ansatz_(std::move(ansatz)), scaling_(scaling),
      use_network_(use_network) {}

void Curve::evaluate(const std::vector<double>& times, std::vector<Eigen::Vector3d>* pos,
                     std::vector<Eigen::Vector3d>* vel) const {
  const int n = static_cast<int>(times.size());
  Eigen::VectorXd tau(n);
  for (int j = 0; j < n; ++j) tau[j] = scaling_.tau(times[static_cast<std::size_t>(j)]);
  const Ansatz::Table tab = ansatz_.table(tau);
  Eigen::MatrixXd N = Eigen::MatrixXd::Zero(3, 2 * n), f;
  if (use_network_) {
    // Reused per thread: a fresh workspace of a few hundred KB is mmap'ed and page-faulted in on every
    // call (3.3 ms per 300 times, measured; 0.17 ms reused), and the bake evaluates curves many times.
    thread_local nn::Workspace ws;
    net_.forward(params_, net_input(tau), 1, ws);
    to_tau_derivatives(ws.out, n, 1);
    N = ws.out;
  }
  Ansatz::wrap(tab, N, 1, &f);
  if (pos) pos->resize(static_cast<std::size_t>(n));
  if (vel) vel->resize(static_cast<std::size_t>(n));
  for (int j = 0; j < n; ++j) {
    if (pos) (*pos)[static_cast<std::size_t>(j)] = scaling_.x(f.col(j));
    if (vel) (*vel)[static_cast<std::size_t>(j)] = f.col(n + j) * (scaling_.S / scaling_.T);
  }
}

namespace {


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
  c.learn_gamma = s.learn_damping;
  c.learn_anchor = s.anchor_mode == AnchorMode::learned;
  c.learn_omega = s.learn_stiffness;
  if (s.stiffness) {
    c.omega2 = *s.stiffness / s.mass * T * T;
  } else {
    EstimateOptions eo;
    eo.anchor = c.anchor;
    eo.anchor_free = c.learn_anchor;
    eo.gravity = c.gravity;
    eo.scan_damping = s.learn_damping;
    eo.gamma = c.gamma;
    eo.fallback_omega2 = 4 * M_PI * M_PI;  // one period per clip
    const SpringEstimate est = estimate_spring(pr.keys, eo);
    c.omega2 = est.omega2;
    if (s.learn_damping) c.gamma = est.gamma;
    if (!est.identifiable)
      pr.message = "stiffness not identifiable from " + std::to_string(K) + " key(s): started at one period per clip";
  }
  if (s.energy) c.energy = *s.energy / s.mass * T * T / (S * S);
  for (const UnitKey& k : pr.keys)
    if (k.has_velocity) {
      c.energy_key_position = k.y;
      c.energy_key_velocity = k.v;
      break;
    }
  c.residual_scale = std::max(1.0, c.omega2);
  pr.collocation = std::min(kMaxCollocation, std::max(s.collocation, kCollocationPerInterval * (K - 1) + 1));
  return pr;
}

}  // namespace

ObjectiveProbe spring_objective(const Problem& problem, const FitSettings& settings) {
  const Prepared pr = prepare(problem, settings);
  auto held = std::make_shared<const FitSettings>(settings);  // the Trainer keeps a reference to it
  auto trainer = std::make_shared<Trainer>(*held, pr);
  ObjectiveProbe probe;
  probe.x0 = trainer->initial_point();
  probe.network_params = trainer->P();
  probe.f = [held, trainer](const Eigen::VectorXd& x, Eigen::VectorXd* grad) {
    Eigen::VectorXd g(x.size());
    const double v = trainer->objective(x, g);
    if (grad) *grad = g;
    return v;
  };
  return probe;
}

Fit fit_spring(const Problem& problem, const FitSettings& s, const FitObserver& observer) {
  const auto started = std::chrono::steady_clock::now();
  const Prepared pr = prepare(problem, s);
  const Scaling& scaling = pr.scaling;
  const std::vector<UnitKey>& keys = pr.keys;
  const physics::SpringConstants& c = pr.constants;
  const int K = static_cast<int>(keys.size());
  const double T = scaling.T;

  Fit result;
  FitReport& rep = result.report;
  rep.mass = s.mass;
  rep.rest_length = s.rest_length;
  rep.message = pr.message;

  auto physical = [&](const physics::SpringConstants& k) {
    rep.omega = std::sqrt(k.omega2) / T;
    rep.stiffness = s.mass * rep.omega * rep.omega;
    rep.damping = k.gamma / T * s.mass;
    const Eigen::Vector3d a = scaling.x(k.anchor);
    rep.anchor = {a[0], a[1], a[2]};
  };

  // A stiffness no clip can show (omega T beyond kMaxOmegaT) would only be found out after training.
  if (!(std::sqrt(c.omega2) <= kMaxOmegaT)) {
    physical(c);
    rep.status = FitStatus::diverged;
    rep.message = "stiffness out of reach (omega T = " + std::to_string(std::sqrt(c.omega2)) + " > " +
                  std::to_string(static_cast<int>(kMaxOmegaT)) + ")";
    rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    return result;
  }

  Trainer trainer(s, pr);
  Eigen::VectorXd x = trainer.initial_point();

  auto finish_keys = [&](const Curve& curve) {
    std::vector<double> times;
    for (const Key& k : problem.keys) times.push_back(k.time);
    std::vector<Eigen::Vector3d> pos, vel;
    curve.evaluate(times, &pos, &vel);
    double sum = 0;
    rep.max_key_miss = rep.max_velocity_miss = 0;
    for (int k = 0; k < K; ++k) {
      const Key& key = problem.keys[static_cast<std::size_t>(k)];
      const double m = (pos[static_cast<std::size_t>(k)] - key.position).norm();
      rep.max_key_miss = std::max(rep.max_key_miss, m);
      sum += m * m;
      if (key.velocity) rep.max_velocity_miss = std::max(rep.max_velocity_miss, (vel[static_cast<std::size_t>(k)] - *key.velocity).norm());
    }
    rep.rms_key_miss = std::sqrt(sum / K);
  };

  // Keys this dense already are the curve: the network would only add noise between them.
  if (K - 1 > kDenseKeyIntervals) {
    rep.status = FitStatus::dense_keys;
    rep.message = std::to_string(K) + " keys: denser than " + std::to_string(kDenseKeyIntervals) +
                  " intervals per clip, the key interpolant is used as is";
    physical(c);
    result.curve = std::make_shared<Curve>(trainer.net(), x.head(trainer.P()), trainer.ansatz(), scaling, false);
    finish_keys(*result.curve);
    rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    return result;
  }

  Waterfall snaps;
  int iteration = 0, last_snapshot = -1;
  auto maybe_snapshot = [&](bool force) {
    if (!s.diagnostics || iteration == last_snapshot) return;
    if (force || iteration <= kDenseSnapshotIterations || iteration >= last_snapshot * kSnapshotGrowth) {
      trainer.snapshot(x, iteration, snaps);
      last_snapshot = iteration;
    }
  };
  maybe_snapshot(true);

  nn::Objective objective = [&](const Eigen::VectorXd& xx, Eigen::VectorXd& g) { return trainer.objective(xx, g); };
  bool stopped = false;  // by the convergence test or the observer: no further optimiser runs
  // Converged when the curve itself stops moving: a criterion in the units the output is judged in,
  // where a relative loss change would keep polishing a residual far below anything visible.
  Eigen::MatrixXd last_curve = trainer.grid_curve(x);
  int quiet_windows = 0;
  nn::IterationCallback callback = [&](int, double) {
    ++iteration;
    maybe_snapshot(false);
    if (s.convergence > 0 && iteration % kConvergenceWindow == 0) {
      Eigen::MatrixXd now = trainer.grid_curve(x);
      const double moved = (now - last_curve).cwiseAbs().maxCoeff();
      last_curve = std::move(now);
      quiet_windows = moved < s.convergence ? quiet_windows + 1 : 0;
      if (quiet_windows >= kConvergenceWindows) {
        stopped = true;
        return false;
      }
    }
    if (observer) {
      const Curve now(trainer.net(), x.head(trainer.P()), trainer.ansatz(), scaling, true);
      if (!observer(iteration, now)) {
        stopped = true;
        return false;
      }
    }
    return true;
  };

  bool failed = false;
  if (s.adam_iterations > 0) {
    nn::AdamOptions ao;
    ao.iterations = s.adam_iterations;
    ao.learning_rate = s.adam_learning_rate;
    const nn::OptimResult r = nn::adam(objective, x, ao, callback);
    rep.adam_iterations = r.iterations;
    rep.evaluations += r.evaluations;
    failed = r.failed();
  }
  if (!failed && !stopped && s.lbfgs_iterations > 0) {
    nn::LbfgsOptions lo;
    lo.max_iterations = s.lbfgs_iterations;
    lo.history = s.lbfgs_history;
    lo.relative_tolerance = s.lbfgs_tolerance;
    const nn::OptimResult r = nn::lbfgs(objective, x, lo, callback);
    rep.lbfgs_iterations = r.iterations;
    rep.evaluations += r.evaluations;
    failed = r.failed();
  }
  maybe_snapshot(true);

  const physics::SpringConstants learned = trainer.model().resolve(x.data() + trainer.P());
  physical(learned);
  rep.final_loss = trainer.terms_at(x);
  rep.rms_residual = trainer.grid_rms_residual(x);
  result.curve = std::make_shared<Curve>(trainer.net(), x.head(trainer.P()), trainer.ansatz(), scaling, true);
  finish_keys(*result.curve);

  std::string why;
  if (failed) why = "training produced a non-finite loss";
  else if (!(std::sqrt(learned.omega2) <= kMaxOmegaT)) why = "stiffness ran away (omega T = " + std::to_string(std::sqrt(learned.omega2)) + ")";
  else if (!std::isfinite(rep.final_loss.total) || !std::isfinite(rep.rms_residual) || !std::isfinite(rep.max_key_miss))
    why = "the fitted curve is not finite";
  if (!why.empty()) {
    rep.status = FitStatus::diverged;
    rep.message = why;
    result.curve.reset();
  }
  if (s.diagnostics && snaps.rows() > 0) {
    std::vector<double> times(kDiagnosticColumns);
    for (int cidx = 0; cidx < kDiagnosticColumns; ++cidx)
      times[static_cast<std::size_t>(cidx)] = scaling.t0 + T * cidx / (kDiagnosticColumns - 1.0);
    rep.waterfall = resample_rows(snaps, iteration, times);
  }
  rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  return result;
}

}  // namespace pinnbake::fit
