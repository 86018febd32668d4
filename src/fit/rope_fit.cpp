#include "fit/rope_fit.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <string>

#include "core/clock.h"
#include "core/error.h"
#include "core/text.h"
#include "fit/rope_continuous_fit.h"
#include "nn/optim.h"
#include "physics/spring.h"

namespace pinnbake::fit {

double chain_length(const RopeProblem& p) {
  double L = 0;
  for (double l : p.rest) L += l;
  return L;
}

physics::ChainSpec rope_chain_spec(const RopeProblem& p, const RopeSettings& s) {
  physics::ChainSpec spec;
  spec.rest = p.rest;
  spec.wave_speed = s.inextensible ? kInextensibleWaveSpeed : s.wave_speed;
  spec.damping = s.damping;
  spec.gravity = Eigen::Vector3d(s.gravity[0], s.gravity[1], s.gravity[2]);
  spec.follow = s.follow;
  spec.node_damping = s.node_damping;
  spec.external = p.external;
  return spec;
}

physics::RopeConstants rope_constants(const RopeProblem& p, const RopeSettings& s, double T, double S) {
  physics::ChainSpec spec;
  spec.rest = p.rest;
  spec.follow = s.follow;
  physics::RopeConstants c;
  for (int i = 0; i < spec.nodes(); ++i) c.mu.push_back(spec.mass(i) / S);
  c.follow = s.follow;
  for (double g : s.node_damping) c.node_gamma.push_back(g * T);
  c.forced = static_cast<bool>(p.external);
  if (p.colliders) {
    c.colliders = static_cast<int>(p.colliders->colliders.size());
    for (std::size_t j = 0; j < p.colliders->joints.size() && j < p.rest.size(); ++j)
      for (int k : p.colliders->joints[j].colliders)
        c.contacts.push_back({static_cast<int>(j) + 1, k, (p.colliders->colliders[static_cast<std::size_t>(k)].radius + p.colliders->joints[j].hit_radius - physics::kColliderSlack) / S});
  }
  for (double l : p.rest) c.rest.push_back(l / S);
  c.inextensible = s.inextensible;
  c.omega2 = std::pow(s.wave_speed * T / S, 2);
  c.gamma = s.damping * T;
  c.gravity = Eigen::Vector3d(s.gravity[0], s.gravity[1], s.gravity[2]) * (T * T / S);
  c.constitutive_scale = s.constitutive_scale;
  c.residual_scale = std::max(c.gravity.norm(), 1e-3);
  c.learn_omega = s.learn_wave_speed;
  c.learn_gamma = s.learn_damping;
  return c;
}

std::function<void(double, Eigen::Vector3d*, Eigen::Vector3d*)> window_top(const RopeProblem& p, double t0, double T, const Eigen::Vector3d& center,
                                                                            double S) {
  return [motion = p.top, t0, T, S, center](double tau, Eigen::Vector3d* y, Eigen::Vector3d* v) {
    Eigen::Vector3d x, xv;
    motion(t0 + tau * T, &x, &xv);
    *y = (x - center) / S;
    *v = xv * (T / S);
  };
}

namespace {

// shoot_parameters: the forward-difference step in log c and softplus^-1 gamma, and the iteration cap.
constexpr double kShootingStep = 1e-6;
constexpr int kShootingIterations = 50;
// shoot_clip: the first span, s (a fraction of a swing: the misses stay close to linear in the values).
constexpr double kShotFirstHorizon = 0.25;

// The curve under one window's network, in the window's units (physics/rope.h): with a trajectory, the
// integrator's chain from the window's start state (positions y, y', y'') and the tensions of its strains;
// without, positions 0 and the static tensions (the weight below each segment).
struct WindowBaseline {
  std::shared_ptr<const physics::ChainTrajectory> path;
  double t0 = 0, T = 1, S = 1;
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  double omega2 = 1;               // the integrator's (c T / S)^2: its tension per unit strain
  std::vector<double> rest;        // segment rest lengths / S
  Eigen::VectorXd static_tension;  // without a trajectory
  // The external accelerations (RopeProblem::external) and the integrator's chain they are taken on (the
  // baseline's path, or one of its own when the window has no baseline), or none.
  physics::ChainForce external;
  std::shared_ptr<const physics::ChainTrajectory> forcing_path;
  std::shared_ptr<const physics::SpringBoneChain> colliders;  // their shapes' rows (physics/rope.h), or none

  // Every node's external acceleration at tau, in window units (a T^2 / S).
  std::vector<Eigen::Vector3d> forcing(double tau, int nodes) const {
    physics::ChainState st;
    for (int i = 0; i < nodes; ++i) {
      const Eigen::Matrix3d m = forcing_path->at(t0 + tau * T, i);
      st.x.push_back(m.col(0));
      st.v.push_back(m.col(1));
    }
    std::vector<Eigen::Vector3d> a;
    external(t0 + tau * T, st, &a);
    for (auto& ai : a) ai *= T * T / S;
    return a;
  }

  // Free node i's y, y', y'' at tau (columns).
  Eigen::Matrix3d at(double tau, int node) const {
    if (!path) return Eigen::Matrix3d::Zero();
    Eigen::Matrix3d m = path->at(t0 + tau * T, node);
    m.col(0) = (m.col(0) - center) / S;
    m.col(1) *= T / S;
    m.col(2) *= T * T / S;
    return m;
  }
};

// The KeyConstraint of one window. Rows as physics/rope.h: node positions (top first), then tensions.
// Free node i is f_i = b_i + g_i + D_i N_i: b the baseline, g + D N the spring's Ansatz (fit/ansatz.h)
// on the keys' misses of b (the start state's miss is zero when b starts from it), so every key holds to
// rounding whatever N does; the tensions are the baseline's plus the network's. Soft: the node keys are
// not in the Ansatz (only the start state is) and key_loss is their penalty.
class RopeWindow final : public KeyConstraint {
 public:
  struct Tab : Table {
    std::vector<Ansatz::Tabulated> node;  // free nodes 1 .. N-1
    Eigen::MatrixXd base;                 // outputs x 3n: the top's motion, the baseline's positions and tensions
  };

  RopeWindow(int nodes, std::vector<Ansatz> ansatz, std::function<void(double, Eigen::Vector3d*, Eigen::Vector3d*)> top,
             WindowBaseline baseline, Eigen::MatrixXd key_points, std::vector<std::vector<UnitKey>> keys, bool soft)
      : N_(nodes), ansatz_(std::move(ansatz)), top_(std::move(top)), base_(std::move(baseline)),
        key_points_(std::move(key_points)), keys_(std::move(keys)), soft_(soft) {}

  int dims() const override { return 1; }
  int outputs() const override { return 4 * N_ - 1; }
  bool soft() const override { return soft_; }

  std::unique_ptr<Table> table(const Eigen::MatrixXd& points) const override {
    auto t = std::make_unique<Tab>();
    const int n = static_cast<int>(points.cols());
    t->n = n;
    for (const Ansatz& a : ansatz_) t->node.push_back(a.tabulate(points.row(0).transpose()));
    Eigen::MatrixXd& b = t->base;
    // The network's rows, then (forced) 3 prescribed rows per node: its external acceleration.
    const int A0 = outputs(), C0 = A0 + (base_.external ? 3 * N_ : 0);
    const int C = base_.colliders ? static_cast<int>(base_.colliders->colliders.size()) : 0;
    b.setZero(C0 + 6 * C, 3 * n);
    std::vector<Eigen::Vector3d> start, axis;
    for (int j = 0; j < n && C > 0; ++j) {
      base_.colliders->shapes(base_.t0 + points(0, j) * base_.T, &start, &axis);
      for (int k = 0; k < C; ++k) {
        b.block<3, 1>(C0 + 6 * k, j) = (start[static_cast<std::size_t>(k)] - base_.center) / base_.S;
        b.block<3, 1>(C0 + 6 * k + 3, j) = axis[static_cast<std::size_t>(k)] / base_.S;
      }
    }
    if (base_.external) {
      for (int j = 0; j < n; ++j) {
        const std::vector<Eigen::Vector3d> a = base_.forcing(points(0, j), N_);
        for (int i = 1; i < N_; ++i) b.block<3, 1>(A0 + 3 * i, j) = a[static_cast<std::size_t>(i)];
      }
    }
    for (int j = 0; j < n; ++j) {
      Eigen::Vector3d x, v;
      top_(points(0, j), &x, &v);
      b.block<3, 1>(0, j) = x;
      b.block<3, 1>(0, n + j) = v;
      for (int i = 1; i < N_; ++i) {
        const Eigen::Matrix3d m = base_.at(points(0, j), i);
        for (int d = 0; d < 3; ++d) b.block<3, 1>(3 * i, d * n + j) = m.col(d);
      }
    }
    const int P0 = 3 * N_;
    if (!base_.path) {
      b.block(P0, 0, N_ - 1, n).colwise() = base_.static_tension;
      return t;
    }
    // P = omega2 (|d| / l - 1) with |d|' = e.d' and |d|'' = (d'.d' - (e.d')^2) / |d| + e.d''.
    for (int j = 0; j < n; ++j)
      for (int sg = 0; sg + 1 < N_; ++sg) {
        Eigen::Vector3d d[3];
        for (int k = 0; k < 3; ++k) d[k] = b.block<3, 1>(3 * (sg + 1), k * n + j) - b.block<3, 1>(3 * sg, k * n + j);
        const double len = d[0].norm(), l = base_.rest[static_cast<std::size_t>(sg)];
        const Eigen::Vector3d e = d[0] / len;
        const double d1 = e.dot(d[1]);
        b(P0 + sg, j) = base_.omega2 * (len / l - 1);
        b(P0 + sg, n + j) = base_.omega2 * d1 / l;
        b(P0 + sg, 2 * n + j) = base_.omega2 * ((d[1].squaredNorm() - d1 * d1) / len + e.dot(d[2])) / l;
      }
    if (base_.external && model_) {
      // The external accelerations as the integrator's chain has them: what its (interpolated) motion
      // needs beyond the rope's own terms, so that it is a zero of the residual. A collider's stiff
      // contact taken on the interpolated state instead misses it by far more than the chain's physics.
      physics::Streams f;
      f.data = b;
      f.n = n;
      const std::vector<double> theta = model_->initial_params();
      b.middleRows(A0, 3 * N_).leftCols(n) += model_->momentum_residuals(f, theta.data());
    }
    return t;
  }

  std::shared_ptr<const physics::Rope> model_;  // the window's model (forced chains: the external accelerations' consistency); outlives the setup

  void wrap(const Table& tt, const Eigen::MatrixXd& N, int order, physics::Streams* f) const override {
    const Tab& t = static_cast<const Tab&>(tt);
    const int n = t.n, cols = (1 + order) * n;
    f->n = n;
    f->dims = 1;
    f->order = order;
    f->data = t.base.leftCols(cols);
    Eigen::MatrixXd Ni, fi;
    for (int i = 1; i < N_; ++i) {
      Ni.resize(3, cols);
      for (int b = 0; b <= order; ++b) Ni.middleCols(b * n, n) = N.block(3 * i, b * n, 3, n);
      Ansatz::wrap(t.node[static_cast<std::size_t>(i - 1)], Ni, order, &fi);
      f->data.middleRows(3 * i, 3) += fi;
    }
    for (int b = 0; b <= order; ++b) f->data.block(3 * N_, b * n, N_ - 1, n) += N.block(3 * N_, b * n, N_ - 1, n);
  }

  // Per output row block (constraint.h): the top's rows 0 (prescribed), a free node's its Ansatz's D N, a
  // tension's N itself.
  bool linear_wrap(const Table& tt, const Eigen::MatrixXd& N, int order, Eigen::MatrixXd* f) const override {
    const Tab& t = static_cast<const Tab&>(tt);
    const int n = t.n, cols = (1 + order) * n, O = outputs();
    if (N.rows() % O != 0 || N.cols() < cols) return false;
    const Eigen::Index R = N.rows() / O;
    f->setZero(N.rows(), cols);
    for (int o = 3; o < 3 * N_; ++o)
      Ansatz::linear_wrap(t.node[static_cast<std::size_t>(o / 3 - 1)], N.block(o * R, 0, R, cols), order, f->middleRows(o * R, R));
    f->bottomRows(R * (N_ - 1)) = N.bottomRows(R * (N_ - 1)).leftCols(cols);
    return true;
  }

  // Each node's Ansatz scales its streams point by point (D and its derivatives at that tau); the top's
  // rows ignore N and the tensions take it as it is.
  bool pointwise() const override { return true; }

  void adjoint(const Table& tt, const physics::Streams& df, Eigen::MatrixXd* dN) const override {
    const Tab& t = static_cast<const Tab&>(tt);
    const int n = t.n, order = df.order, cols = (1 + order) * n;
    dN->setZero(outputs(), cols);
    Eigen::MatrixXd dfi(3, cols), dNi;
    for (int i = 1; i < N_; ++i) {
      dfi = df.data.middleRows(3 * i, 3);
      Ansatz::adjoint(t.node[static_cast<std::size_t>(i - 1)], dfi, order, &dNi);
      dN->middleRows(3 * i, 3) = dNi;
    }
    // The tensions' rows, not the streams' last: forced chains and colliders put prescribed rows after them.
    dN->bottomRows(N_ - 1) = df.data.middleRows(3 * N_, N_ - 1);
  }

  const Eigen::MatrixXd& key_points() const override { return key_points_; }

  // Squared misses of the start state (key 0: every free node's position and velocity) and of the node keys.
  // Soft: the mean over the node keys alone (the start state is exact), the penalty's gradient theirs.
  double key_loss(const physics::Streams& f, double weight, physics::Streams* df, std::vector<double>* per_key) const override {
    const int K = static_cast<int>(key_points_.cols()), first = soft_ ? 1 : 0;
    if (per_key) per_key->assign(static_cast<std::size_t>(K), 0.0);
    if (K == first) return 0;
    const int counted_keys = K - first;
    double L = 0;
    for (int k = 0; k < K; ++k) {
      const bool counted = k >= first;
      double miss = 0;
      for (std::size_t m = 0; m < keys_[static_cast<std::size_t>(k)].size(); ++m) {
        const UnitKey& key = keys_[static_cast<std::size_t>(k)][m];
        const int i = key_node_[static_cast<std::size_t>(k)][m];
        const Eigen::Vector3d e = f.data.block<3, 1>(3 * i, k) - key.y;
        miss += e.squaredNorm();
        if (df && counted) df->data.block<3, 1>(3 * i, k) += weight * 2 * e / counted_keys;
        if (key.has_velocity) {
          const Eigen::Vector3d ev = f.data.block<3, 1>(3 * i, K + k) - key.v;
          miss += ev.squaredNorm();
          if (df && counted) df->data.block<3, 1>(3 * i, K + k) += weight * 2 * ev / counted_keys;
        }
      }
      if (counted) L += miss / counted_keys;
      if (per_key) (*per_key)[static_cast<std::size_t>(k)] = miss;
    }
    return L;
  }

  std::vector<std::vector<int>> key_node_;  // per key point, the node of each key

 private:
  int N_;
  std::vector<Ansatz> ansatz_;
  std::function<void(double, Eigen::Vector3d*, Eigen::Vector3d*)> top_;
  WindowBaseline base_;
  Eigen::MatrixXd key_points_;
  std::vector<std::vector<UnitKey>> keys_;
  bool soft_;
};

// Everything one window's training needs, owned together so the TrainProblem's pointers stay valid.
struct WindowSetup final : RopeWindowProblem {
  physics::Rope model;

  WindowSetup(const RopeProblem& p, const RopeSettings& s, const physics::ChainState& state, double start, double length,
              int first_column, std::vector<double>* column_times)
      : model(rope_constants(p, s, length, chain_length(p))) {
    t0 = start;
    T = length;
    S = chain_length(p);
    center = state.x[0];
    const int N = static_cast<int>(p.rest.size()) + 1;
    const physics::RopeConstants& c = model.constants();
    WindowBaseline base;
    base.t0 = t0;
    base.T = T;
    base.S = S;
    base.center = center;
    base.rest = c.rest;
    if (!c.contacts.empty()) base.colliders = p.colliders;
    baseline = s.baseline && (p.keys.empty() || s.learn_wave_speed || s.learn_damping || s.keyed_baseline);
    zero_output = baseline;
    if (baseline || p.external) {
      physics::ChainSpec spec = rope_chain_spec(p, s);
      if (s.inextensible) spec.wave_speed = kInextensibleBaselineSpeed;
      auto path = std::make_shared<physics::ChainTrajectory>(spec, state, p.top, t0, t0 + T);
      if (p.external) {
        base.external = p.external;
        base.forcing_path = path;
      }
      if (baseline) base.path = path;
      base.omega2 = std::pow(spec.wave_speed * T / S, 2);
    }
    if (!baseline) {
      // The static tension below each segment: the weight of the nodes under it.
      base.static_tension = Eigen::VectorXd::Zero(N - 1);
      const double g = c.gravity.norm();
      for (int seg = 0; seg + 1 < N; ++seg)
        for (int j = seg + 1; j < N; ++j) base.static_tension[seg] += c.mu[static_cast<std::size_t>(j)] * g;
    }
    // Per free node: the start key, then the keys in (t0, t0 + T].
    std::vector<std::vector<UnitKey>> node_keys(static_cast<std::size_t>(N));
    std::vector<std::pair<double, std::pair<int, Eigen::Vector3d>>> later;
    for (int i = 1; i < N; ++i) {
      UnitKey k;
      k.tau = 0;
      k.y = (state.x[static_cast<std::size_t>(i)] - center) / S;
      k.has_velocity = true;
      k.v = state.v[static_cast<std::size_t>(i)] * (T / S);
      node_keys[static_cast<std::size_t>(i)].push_back(k);
    }
    for (const NodeKey& nk : p.keys) {
      const double tau = (nk.time - t0) / T;
      if (tau <= kKeyTauEpsilon || tau > 1 + kKeyTauEpsilon) continue;
      UnitKey k;
      k.tau = std::min(tau, 1.0);
      k.y = (nk.position - center) / S;
      if (s.keys == KeyMode::exact) node_keys[static_cast<std::size_t>(nk.node)].push_back(k);
      later.push_back({k.tau, {nk.node, k.y}});
    }
    std::vector<Ansatz> ansatz;
    for (int i = 1; i < N; ++i) {
      auto& ks = node_keys[static_cast<std::size_t>(i)];
      std::sort(ks.begin(), ks.end(), [](const UnitKey& a, const UnitKey& b) { return a.tau < b.tau; });
      ansatz.emplace_back(misses_of(ks, [&](double tau) { return base.at(tau, i); }), KeyMode::exact);  // what the Ansatz interpolates
    }
    // Key points: tau = 0 (every node's start state), then each node key.
    Eigen::MatrixXd kp(1, 1 + static_cast<Eigen::Index>(later.size()));
    kp(0, 0) = 0;
    std::vector<std::vector<UnitKey>> keys(1 + later.size());
    std::vector<std::vector<int>> key_node(1 + later.size());
    for (int i = 1; i < N; ++i) {
      keys[0].push_back(node_keys[static_cast<std::size_t>(i)][0]);
      key_node[0].push_back(i);
    }
    for (std::size_t k = 0; k < later.size(); ++k) {
      kp(0, static_cast<Eigen::Index>(k + 1)) = later[k].first;
      UnitKey key;
      key.tau = later[k].first;
      key.y = later[k].second.second;
      keys[k + 1].push_back(key);
      key_node[k + 1].push_back(later[k].second.first);
    }
    auto window = std::make_shared<RopeWindow>(N, std::move(ansatz), window_top(p, t0, T, center, S), std::move(base), kp, keys,
                                               s.keys == KeyMode::soft);
    window->key_node_ = key_node;
    window->model_ = std::make_shared<const physics::Rope>(model);
    constraint = window;

    problem.model = &model;
    problem.constraint = constraint.get();
    std::mt19937_64 rng(s.seed * 7919 + static_cast<std::uint64_t>(first_column));
    problem.collocation.resize(1, s.points);
    for (int j = 0; j < s.points; ++j) problem.collocation(0, j) = (j + uniform01(rng)) / s.points;
    problem.grid = Eigen::VectorXd::LinSpaced(kWindowGrid, 0.0, 1.0).transpose();
    for (int j = 0; j < kWindowGrid; ++j) column_times->push_back(t0 + T * j / (kWindowGrid - 1.0));
    problem.column_times = *column_times;
    problem.grid_column.clear();
    for (int j = 0; j < kWindowGrid; ++j) problem.grid_column.push_back(first_column + j);
    problem.weights = {1, 1};
    if (!c.contacts.empty()) problem.weights.push_back(s.collider_weight);
    // Soft: the thesis's weights on physical terms, as the spring's (fit/spring_fit.cpp) at unit mass: the
    // momentum term is |a|^2 / (residual_scale S / T^2)^2 with a the acceleration miss, the key term the
    // squared miss / S^2, so w_m |a|^2 + w_b |miss|^2 is the unit terms' sum with the key one weighted by
    // w_b T^4 / (w_m residual_scale^2).
    problem.key_weight = s.keys == KeyMode::soft ? s.w_keys / s.w_momentum * std::pow(T * T / c.residual_scale, 2) : 0;
  }
  physics::RopeConstants resolve(const double* theta) const override { return model.resolve(theta); }
  Eigen::MatrixXd node_residuals(const Field& field, const double* theta, const Eigen::VectorXd& tau) const override {
    return model.node_residuals(field.evaluate(tau.transpose(), 2), theta);
  }
  WindowSetup(const WindowSetup&) = delete;
  WindowSetup& operator=(const WindowSetup&) = delete;
};

// Equal windows no longer than s.window between consecutive breaks, the breaks being the clip's ends and
// every key time: a key then ends its window, which gives the chain the whole window to reach it (a key in
// mid-window pulls the chain within a fraction of a window and stretches it far more).
std::vector<double> window_breaks(const RopeProblem& p) {
  std::vector<double> breaks = {p.start_time, p.end_time};
  for (const NodeKey& k : p.keys) breaks.push_back(k.time);
  std::sort(breaks.begin(), breaks.end());
  return breaks;
}

// Windows of break interval D: counted in double, so a window far shorter than the clip overflows no int.
double windows_in(double D, double eps, double window) { return D <= eps ? 0 : std::max(1.0, std::ceil(D / window - 1e-9)); }

std::vector<std::pair<double, double>> windows_of(const RopeProblem& p, const RopeSettings& s) {
  const double count = rope_window_count(p, s);
  if (!(count <= kMaxRopeWindows))
    fail(Exit::bad_input, "rope: " + format_number("%.12g", count) + " windows of " + format_number("%g", s.window) +
                              " s exceed " + format_number("%g", kMaxRopeWindows));
  const std::vector<double> breaks = window_breaks(p);
  const double eps = kKeyTauEpsilon * (p.end_time - p.start_time);
  std::vector<std::pair<double, double>> w;
  for (std::size_t b = 0; b + 1 < breaks.size(); ++b) {
    const double D = breaks[b + 1] - breaks[b];
    const int n = static_cast<int>(windows_in(D, eps, s.window));
    for (int i = 0; i < n; ++i) w.push_back({breaks[b] + D * i / n, D / n});
  }
  return w;
}

// Whether the keys in (t0, t1] cover every node below the top.
bool keys_cover_every_node(const RopeProblem& p, double t0, double t1) {
  const double eps = kKeyTauEpsilon * (t1 - t0);
  std::vector<bool> keyed(p.rest.size() + 1, false);
  for (const NodeKey& k : p.keys)
    if (k.time > t0 + eps && k.time <= t1 + eps) keyed[static_cast<std::size_t>(k.node)] = true;
  return std::find(keyed.begin() + 1, keyed.end(), false) == keyed.end();
}

// The learned wave speed and damping that best explain the keys in (t0, t1] (on whichever nodes carry
// them): Levenberg-Marquardt (nn/optim.h) on the misses of the integrator's chain (physics/chain.h
// ChainTrajectory, the baseline under the network) from `state` at t0, over the parameters learned
// (log c, softplus^-1 gamma), from `now`'s values, the Jacobian by forward differences. The baseline then
// starts on the keys (when some integrator reaches them), so the network has little to add and the window
// stops on its own: L-BFGS moving the parameters and the network together from the previous window's
// values crawls (bench/README.md). The step is held fixed over the solve (the trajectory's step count
// would jump with c and the differences with it).
RopeSettings shoot_parameters(const RopeProblem& p, const RopeSettings& now, const physics::ChainState& state, double t0, double t1) {
  std::vector<const NodeKey*> keys;
  const double eps = kKeyTauEpsilon * (t1 - t0);
  for (const NodeKey& k : p.keys)
    if (k.time > t0 + eps && k.time <= t1 + eps) keys.push_back(&k);
  const bool learn_c = now.learn_wave_speed && !now.inextensible, learn_g = now.learn_damping;
  if (!(learn_c || learn_g) || keys.empty()) return now;
  physics::ChainSpec base = rope_chain_spec(p, now);
  if (now.inextensible) base.wave_speed = kInextensibleBaselineSpeed;  // the baseline's (damping alone learned)
  const double lmin = *std::min_element(p.rest.begin(), p.rest.end());
  const double S = chain_length(p);
  // Fixed while c stays below twice its start (beyond, the step shrinks with it: still stable).
  const double step = std::min(physics::kMaxChainStep, physics::kTrajectoryStepFraction * lmin / (2 * base.wave_speed));
  Eigen::VectorXd x(static_cast<Eigen::Index>(learn_c) + static_cast<Eigen::Index>(learn_g));
  if (learn_c) x[0] = std::log(now.wave_speed);
  if (learn_g) x[x.size() - 1] = physics::softplus_inverse(std::max(now.damping, 1e-3));
  const auto spec_of = [&](const Eigen::VectorXd& v) {
    physics::ChainSpec sp = base;
    if (learn_c) sp.wave_speed = std::exp(v[0]);
    if (learn_g) sp.damping = physics::softplus(v[v.size() - 1]);
    return sp;
  };
  const auto misses = [&](const Eigen::VectorXd& v, Eigen::VectorXd& r) {
    const physics::ChainSpec sp = spec_of(v);
    if (!(sp.wave_speed > 0 && sp.wave_speed <= kMaxLearnedWaveSpeed) || !std::isfinite(sp.damping)) return false;
    const physics::ChainTrajectory path(sp, state, p.top, t0, t1, step);
    const auto K = 3 * static_cast<Eigen::Index>(keys.size());
    r.resize(K);
    for (std::size_t k = 0; k < keys.size(); ++k)
      r.segment<3>(3 * static_cast<Eigen::Index>(k)) = (path.at(keys[k]->time, keys[k]->node).col(0) - keys[k]->position) / S;
    return r.allFinite();
  };
  const nn::Residuals f = [&](const Eigen::VectorXd& v, Eigen::VectorXd& r, Eigen::MatrixXd* Jt) {
    if (!misses(v, r)) return false;
    if (!Jt) return true;
    Jt->resize(v.size(), r.size());
    Eigen::VectorXd rh;
    for (Eigen::Index i = 0; i < v.size(); ++i) {
      Eigen::VectorXd vh = v;
      vh[i] += kShootingStep;
      if (!misses(vh, rh)) return false;
      Jt->row(i) = ((rh - r) / kShootingStep).transpose();
    }
    return true;
  };
  nn::LmOptions o;
  o.max_iterations = kShootingIterations;
  o.tolerance = 1e-10;
  const nn::OptimResult res = nn::levenberg_marquardt(f, x, o);
  if (res.failed() || !x.allFinite()) return now;
  RopeSettings out = now;
  const physics::ChainSpec sp = spec_of(x);
  if (learn_c) out.wave_speed = sp.wave_speed;
  if (learn_g) out.damping = sp.damping;
  return out;
}

// The learned values that best explain every key of the clip: shoot_parameters from the clip's start state
// over the keys up to kShotFirstHorizon after the start, then over twice that span from the values found,
// and so on to the clip's end. Over a short span the misses are nearly linear in the values even far from
// them, and each longer span starts near its optimum, so the solve over the whole clip (the costly one)
// takes a few iterations (bench/README.md RopeLearn).
RopeSettings shoot_clip(const RopeProblem& p, RopeSettings now) {
  for (double span = kShotFirstHorizon;; span *= 2) {
    const double end = std::min(p.end_time, p.start_time + span);
    now = shoot_parameters(p, now, p.start, p.start_time, end);
    if (end >= p.end_time) return now;
  }
}

void check_problem(const RopeProblem& p) {
  const int N = static_cast<int>(p.rest.size()) + 1;
  if (N < 2) fail(Exit::bad_input, "rope: a chain needs at least two nodes");
  for (double l : p.rest)
    if (!(l > 0) || !std::isfinite(l)) fail(Exit::bad_input, "rope: a chain segment has zero length");
  if (!(p.end_time > p.start_time)) fail(Exit::bad_input, "rope: empty clip");
  if (!(p.end_time - p.start_time <= kMaxRopeClip))
    fail(Exit::bad_input, "rope: a clip of " + format_number("%g", p.end_time - p.start_time) + " s is longer than " +
                              format_number("%g", kMaxRopeClip) + " s");
  if (p.start.x.size() != static_cast<std::size_t>(N) || p.start.v.size() != p.start.x.size())
    fail(Exit::internal, "rope: the start state has the wrong node count");
  if (!p.top) fail(Exit::internal, "rope: no top motion");
  for (const NodeKey& k : p.keys)
    if (k.node < 1 || k.node >= N || !k.position.allFinite() || !(k.time >= p.start_time && k.time <= p.end_time))
      fail(Exit::bad_input, "rope: a key on chain node " + std::to_string(k.node) + " is outside the chain or the clip");
}

TrainSettings window_train_settings(const RopeSettings& s, const RopeWindowProblem& window) {
  TrainSettings t;
  t.network = s.network;
  t.seed = s.seed;
  t.lbfgs_iterations = s.lbfgs_iterations;
  // lm_output_layer: the segment model's windows on the integrator's chain; the others by L-BFGS
  // (fit/rope_fit.h RopeSettings::lm_output_layer).
  const bool random_features = s.optimizer == Optimizer::lm && s.lm_output_layer;
  t.optimizer = random_features && (s.model == RopeModel::continuous || !window.baseline) ? Optimizer::lbfgs : s.optimizer;
  t.lm_iterations = s.lm_iterations;
  t.lm_tolerance = s.lm_tolerance;
  // The continuous windows keep the exact normal equations (576 x 660, cheap enough): they do not start
  // near a minimum, and the trust-region steps stalled there far off (6-14 % of the length from the
  // integrator against 2.5 %, bench/README.md RopeModels).
  t.lm_cg_iterations = s.model == RopeModel::continuous ? 0 : s.lm_cg_iterations;
  t.lm_cg_tolerance = s.lm_cg_tolerance;
  t.lm_output_layer = s.lm_output_layer;
  t.convergence = s.convergence;
  t.diagnostics = s.diagnostics;
  t.zero_output = window.zero_output;  // the network starts on the window's baseline, where it has one
  return t;
}

// The window's columns of the (t, u) map: the final field's per-node residuals at the window's grid (the
// waterfall's columns), and each node key's squared miss (nondimensional, as the key term) in its column.
void add_chain_columns(const RopeProblem& p, const RopeWindowProblem& w, const RopeWindowFit& fit, const double* theta, ChainMap* map) {
  const int N = static_cast<int>(p.rest.size()) + 1;
  if (map->terms.empty()) {
    map->terms = {"momentum", "constitutive", "keys"};
    double along = 0;
    const double L = chain_length(p);
    map->u.push_back(0);
    for (double l : p.rest) map->u.push_back((along += l) / L);
  }
  const Eigen::VectorXd grid = Eigen::VectorXd::LinSpaced(kWindowGrid, 0.0, 1.0);
  const Eigen::MatrixXd r = w.node_residuals(fit.field, theta, grid);
  std::vector<std::vector<Eigen::Vector3d>> at_grid;
  window_nodes(fit, N, std::vector<double>(grid.data(), grid.data() + grid.size()), &at_grid, nullptr, nullptr);
  Eigen::MatrixXd keys = Eigen::MatrixXd::Zero(N, kWindowGrid);
  for (const NodeKey& k : p.keys) {
    const double at = (k.time - w.t0) / w.T * (kWindowGrid - 1);
    const long col = std::lround(at);
    if (k.time <= w.t0 || col < 0 || col >= kWindowGrid || std::abs(at - static_cast<double>(col)) > kKeyTauEpsilon * kWindowGrid) continue;
    keys(k.node, col) += ((at_grid[static_cast<std::size_t>(col)][static_cast<std::size_t>(k.node)] - k.position) / w.S).squaredNorm();
  }
  const int old_cols = map->columns();
  for (int j = 0; j < kWindowGrid; ++j) map->times.push_back(w.t0 + w.T * j / (kWindowGrid - 1.0));
  const int cols = map->columns();
  std::vector<std::vector<double>> planes(3, std::vector<double>(static_cast<std::size_t>(N * cols)));
  for (int i = 0; i < N; ++i) {
    for (int pl = 0; pl < 3 && old_cols > 0; ++pl)
      for (int c = 0; c < old_cols; ++c)
        planes[pl][static_cast<std::size_t>(i * cols + c)] = map->planes[pl][static_cast<std::size_t>(i * old_cols + c)];
    for (int j = 0; j < kWindowGrid; ++j) {
      const std::size_t at = static_cast<std::size_t>(i * cols + old_cols + j);
      planes[0][at] = r(i, j);
      planes[1][at] = r(N + i, j);
      planes[2][at] = keys(i, j);
    }
  }
  map->planes = std::move(planes);
}

// The windows' columns (16 per window) resampled to the shared kDiagnosticColumns, each output column a copy
// of the one nearest its time on an even grid (with that column's own time, so values and times still
// belong together): a file's EXR parts share one grid (diag/exr.h), and a spring's waterfall has that many.
template <class T>
void to_shared_columns(std::vector<double>* times, std::vector<std::vector<T>>* planes) {
  const int from = static_cast<int>(times->size()), to = kDiagnosticColumns;
  if (from == to || from < 2) return;
  std::vector<double> t(static_cast<std::size_t>(to));
  std::vector<int> pick(static_cast<std::size_t>(to));
  for (int c = 0, k = 0; c < to; ++c) {
    t[static_cast<std::size_t>(c)] = times->front() + (times->back() - times->front()) * c / (to - 1.0);
    while (k + 1 < from && std::abs((*times)[static_cast<std::size_t>(k + 1)] - t[static_cast<std::size_t>(c)]) <=
                               std::abs((*times)[static_cast<std::size_t>(k)] - t[static_cast<std::size_t>(c)]))
      ++k;
    pick[static_cast<std::size_t>(c)] = k;
  }
  for (int c = 0; c < to; ++c) t[static_cast<std::size_t>(c)] = (*times)[static_cast<std::size_t>(pick[static_cast<std::size_t>(c)])];
  for (auto& plane : *planes) {
    const std::size_t rows = plane.size() / static_cast<std::size_t>(from);
    std::vector<T> out(rows * static_cast<std::size_t>(to));
    for (std::size_t r = 0; r < rows; ++r)
      for (int c = 0; c < to; ++c) out[r * to + c] = plane[r * from + static_cast<std::size_t>(pick[static_cast<std::size_t>(c)])];
    plane = std::move(out);
  }
  *times = std::move(t);
}

// The report's damping: the set (or learned) one, or the mean of the per-node values over the free nodes.
double mean_damping(const RopeSettings& s) {
  if (s.node_damping.size() < 2) return s.damping;
  double sum = 0;
  for (std::size_t i = 1; i < s.node_damping.size(); ++i) sum += s.node_damping[i];
  return sum / static_cast<double>(s.node_damping.size() - 1);
}

}  // namespace

void check_rope_settings(const RopeSettings& s) {
  auto bad = [](const std::string& what) { fail(Exit::usage, "rope settings: " + what); };
  if (!(s.wave_speed > 0) || !std::isfinite(s.wave_speed)) bad("wave speed must be > 0");
  if (!(s.damping >= 0) || !std::isfinite(s.damping)) bad("damping must be >= 0");
  for (double g : s.gravity)
    if (!std::isfinite(g)) bad("gravity must be finite");
  if (!(s.window > 0) || !std::isfinite(s.window)) bad("window must be > 0");
  if (s.points < 4 || s.points > kMaxCollocation) bad("points must be in [4, " + std::to_string(kMaxCollocation) + "]");
  if (s.network.width < 1 || s.network.hidden_layers < 1) bad("the network needs at least one hidden layer");
  if (s.lbfgs_iterations < 1 || s.lm_iterations < 1) bad("iterations must be >= 1");
  if (s.optimizer == Optimizer::varpro) bad("variable projection is not for ropes (lm or lbfgs)");
  if (!(s.lm_tolerance >= 0) || !std::isfinite(s.lm_tolerance)) bad("the Levenberg-Marquardt tolerance must be >= 0");
  if (!(s.max_seconds >= 0) || !std::isfinite(s.max_seconds)) bad("the time budget must be >= 0 s");
  if (!(s.constitutive_scale > 0)) bad("constitutive scale must be > 0");
  if (!(s.keyed_loss_tolerance >= 0) || !std::isfinite(s.keyed_loss_tolerance)) bad("the keyed windows' loss tolerance must be >= 0");
  if (s.learn_wave_speed && s.inextensible) bad("the inextensible limit has no wave speed to learn");
  if (s.model == RopeModel::continuous && s.keys == KeyMode::soft) bad("the continuous rope model takes exact keys only");
  for (double g : s.node_damping)
    if (!(g >= 0) || !std::isfinite(g)) bad("damping must be >= 0");
  if (s.learn_damping && !s.node_damping.empty()) bad("per-node damping is not learned");
  if (s.keys == KeyMode::soft && (!(s.w_keys > 0) || !std::isfinite(s.w_keys) || !(s.w_momentum > 0) || !std::isfinite(s.w_momentum)))
    bad("soft keys need w_keys > 0 and w_momentum > 0");
}

RopeCurve::RopeCurve(std::vector<RopeWindowFit> windows, int nodes) : windows_(std::move(windows)), nodes_(nodes) {}

void RopeCurve::evaluate(const std::vector<double>& times, std::vector<std::vector<Eigen::Vector3d>>* pos,
                         std::vector<std::vector<Eigen::Vector3d>>* vel, std::vector<std::vector<double>>* tension) const {
  const std::size_t n = times.size();
  if (pos) pos->assign(n, {});
  if (vel) vel->assign(n, {});
  if (tension) tension->assign(n, {});
  // Group the times by window (each at its tau) and evaluate each window once.
  std::vector<std::vector<std::size_t>> of(windows_.size());
  for (std::size_t j = 0; j < n; ++j) {
    std::size_t w = 0;
    while (w + 1 < windows_.size() && times[j] > windows_[w].t0 + windows_[w].T) ++w;
    of[w].push_back(j);
  }
  std::vector<std::vector<Eigen::Vector3d>> wp, wv;
  std::vector<std::vector<double>> wt;
  for (std::size_t w = 0; w < windows_.size(); ++w) {
    if (of[w].empty()) continue;
    const RopeWindowFit& win = windows_[w];
    std::vector<double> tau;
    for (std::size_t j : of[w]) tau.push_back((times[j] - win.t0) / win.T);
    window_nodes(win, nodes_, tau, pos ? &wp : nullptr, vel ? &wv : nullptr, tension ? &wt : nullptr);
    for (std::size_t k = 0; k < of[w].size(); ++k) {
      if (pos) (*pos)[of[w][k]] = std::move(wp[k]);
      if (vel) (*vel)[of[w][k]] = std::move(wv[k]);
      if (tension) (*tension)[of[w][k]] = std::move(wt[k]);
    }
  }
}

void window_nodes(const RopeWindowFit& win, int nodes, const std::vector<double>& tau, std::vector<std::vector<Eigen::Vector3d>>* pos,
                  std::vector<std::vector<Eigen::Vector3d>>* vel, std::vector<std::vector<double>>* tension) {
  const std::size_t m = tau.size();
  if (pos) pos->assign(m, {});
  if (vel) vel->assign(m, {});
  if (tension) tension->assign(m, {});
  // P = T T_w^2 / (rho S^2) (physics/rope.h, rope_continuous.h): tension per line density P S^2 / T_w^2.
  const double to_tension = win.S * win.S / (win.T * win.T);
  if (win.u.empty()) {
    Eigen::MatrixXd pts(1, static_cast<Eigen::Index>(m));
    for (std::size_t k = 0; k < m; ++k) pts(0, static_cast<Eigen::Index>(k)) = tau[k];
    const physics::Streams f = win.field.evaluate(pts, 1);
    for (std::size_t k = 0; k < m; ++k) {
      const auto c = static_cast<Eigen::Index>(k);
      for (int i = 0; i < nodes; ++i) {
        if (pos) (*pos)[k].push_back(win.center + win.S * f.value().block<3, 1>(3 * i, c));
        if (vel) (*vel)[k].push_back(f.d(0).block<3, 1>(3 * i, c) * (win.S / win.T));
      }
      if (tension)
        for (int s = 0; s + 1 < nodes; ++s) (*tension)[k].push_back(f.value()(3 * nodes + s, c) * to_tension);
    }
    return;
  }
  // A (tau, u) field: per time the nodes at their u, then the segments' middles.
  const int per = 2 * nodes - 1;
  Eigen::MatrixXd pts(2, static_cast<Eigen::Index>(m) * per);
  for (std::size_t k = 0; k < m; ++k)
    for (int i = 0; i < per; ++i) {
      const auto c = static_cast<Eigen::Index>(k) * per + i;
      pts(0, c) = tau[k];
      pts(1, c) = i < nodes ? win.u[static_cast<std::size_t>(i)]
                            : (win.u[static_cast<std::size_t>(i - nodes)] + win.u[static_cast<std::size_t>(i - nodes + 1)]) / 2;
    }
  const physics::Streams f = win.field.evaluate(pts, 1);
  for (std::size_t k = 0; k < m; ++k) {
    const auto c0 = static_cast<Eigen::Index>(k) * per;
    for (int i = 0; i < nodes; ++i) {
      if (pos) (*pos)[k].push_back(win.center + win.S * f.value().block<3, 1>(0, c0 + i));
      if (vel) (*vel)[k].push_back(f.d(0).block<3, 1>(0, c0 + i) * (win.S / win.T));
    }
    if (tension)
      for (int s = 0; s + 1 < nodes; ++s) (*tension)[k].push_back(f.value()(3, c0 + nodes + s) * to_tension);
  }
}

std::vector<std::vector<Eigen::Vector3d>> integrate_rope(const RopeProblem& p, const RopeSettings& s,
                                                         const std::vector<double>& times) {
  std::vector<std::vector<Eigen::Vector3d>> out;
  for (const physics::ChainState& st : physics::simulate_chain(rope_chain_spec(p, s), p.start, p.top, p.start_time, times)) out.push_back(st.x);
  return out;
}

double rope_lag(const std::vector<std::vector<Eigen::Vector3d>>& pos, const std::vector<double>& times) {
  const std::size_t n = pos.size();
  if (n < 3) return 0;
  // The sideways direction: the top's largest displacement from its start.
  Eigen::Vector3d dir = Eigen::Vector3d::Zero();
  for (const auto& p : pos)
    if ((p.front() - pos[0].front()).norm() > dir.norm()) dir = p.front() - pos[0].front();
  if (dir.norm() == 0) return 0;
  dir.normalize();
  std::vector<double> top(n), bottom(n);
  for (std::size_t j = 0; j < n; ++j) {
    top[j] = dir.dot(pos[j].front() - pos[0].front());
    bottom[j] = dir.dot(pos[j].back() - pos[0].back());
  }
  const double dt = (times.back() - times.front()) / static_cast<double>(n - 1);
  // The shift of best (Pearson) correlation over the overlap, refined by a parabola through the best
  // sample and its neighbours.
  const std::size_t max_shift = n / 2;
  std::vector<double> score(max_shift + 1, 0);
  for (std::size_t k = 0; k <= max_shift; ++k) {
    const std::size_t m = n - k;
    double ma = 0, mb = 0;
    for (std::size_t j = 0; j < m; ++j) {
      ma += top[j];
      mb += bottom[j + k];
    }
    ma /= static_cast<double>(m);
    mb /= static_cast<double>(m);
    double ab = 0, aa = 0, bb = 0;
    for (std::size_t j = 0; j < m; ++j) {
      const double a = top[j] - ma, b = bottom[j + k] - mb;
      ab += a * b;
      aa += a * a;
      bb += b * b;
    }
    score[k] = aa > 0 && bb > 0 ? ab / std::sqrt(aa * bb) : 0;
  }
  const std::size_t best = static_cast<std::size_t>(std::max_element(score.begin(), score.end()) - score.begin());
  double shift = static_cast<double>(best);
  if (best > 0 && best < max_shift) {
    const double a = score[best - 1], b = score[best], c = score[best + 1];
    const double den = a - 2 * b + c;
    if (den < 0) shift += 0.5 * (a - c) / den;
  }
  return shift * dt;
}

namespace {

std::unique_ptr<RopeWindowProblem> window_problem(const RopeProblem& p, const RopeSettings& s, const physics::ChainState& state, double start,
                                                  double length, int first_column, std::vector<double>* column_times) {
  if (s.model == RopeModel::continuous) return continuous_window(p, s, state, start, length, first_column, column_times);
  return std::make_unique<WindowSetup>(p, s, state, start, length, first_column, column_times);
}

}  // namespace

const char* to_string(RopeModel m) { return m == RopeModel::continuous ? "continuous" : "segment"; }

ObjectiveProbe rope_objective(const RopeProblem& p, const RopeSettings& s) {
  check_problem(p);
  check_rope_settings(s);
  std::vector<double> columns;
  const auto w = windows_of(p, s);
  std::shared_ptr<RopeWindowProblem> setup = window_problem(p, s, p.start, w[0].first, w[0].second, 0, &columns);
  ObjectiveProbe probe = objective_probe(setup->problem, window_train_settings(s, *setup));
  auto f = std::move(probe.f);
  probe.f = [setup, f](const Eigen::VectorXd& x, Eigen::VectorXd* grad) { return f(x, grad); };
  return probe;
}

double rope_window_count(const RopeProblem& p, const RopeSettings& s) {
  const std::vector<double> breaks = window_breaks(p);
  const double eps = kKeyTauEpsilon * (p.end_time - p.start_time);
  double count = 0;
  for (std::size_t b = 0; b + 1 < breaks.size(); ++b) count += windows_in(breaks[b + 1] - breaks[b], eps, s.window);
  return count;
}

double rope_integration_steps(const RopeProblem& p, const RopeSettings& s) {
  const physics::ChainSpec spec = rope_chain_spec(p, s);
  const double lmin = *std::min_element(p.rest.begin(), p.rest.end());
  const double h = std::min(physics::kMaxChainStep, physics::kTrajectoryStepFraction * lmin / spec.wave_speed);
  return (p.end_time - p.start_time) / h * spec.nodes();
}

RopeFit fit_rope(const RopeProblem& p, const RopeSettings& s) {
  const auto started = Clock::now();
  check_problem(p);
  check_rope_settings(s);
  const double steps = rope_integration_steps(p, s);
  if (!(steps <= kMaxRopeStepNodes))
    fail(Exit::bad_input, "rope: " + format_number("%g", p.end_time - p.start_time) + " s at wave speed " +
                              format_number("%g", rope_chain_spec(p, s).wave_speed) + " m/s is " + format_number("%.3g", steps) +
                              " integration steps x nodes, more than " + format_number("%g", kMaxRopeStepNodes) +
                              " (the wave speed sets the step)");
  const int N = static_cast<int>(p.rest.size()) + 1;
  RopeFit result;
  FitReport& rep = result.report;
  rep.model = "rope";
  rep.solver = "trained";  // every window trains (from the integrator's chain where it has it)

  std::vector<RopeWindowFit> fits;
  std::vector<double> columns;
  physics::ChainState state = p.start;
  RopeSettings now = s;  // with the values learned so far, which start the next window
  Eigen::VectorXd loss_sum;
  double residual2 = 0;
  bool failed = false;
  std::string why;  // of a failure, when not the loss
  const auto windows = windows_of(p, s);
  // Windows whose keys leave some node free (one or two keyed nodes) do not pin the parameters: a window's
  // keys on one node are three numbers, which some wild pair of values meets exactly. Such a chain's values
  // start at the integrator's fit to every key of the clip from its start state (shoot_clip), and those
  // windows hold them (train the network alone, on the integrator at those values); windows whose keys
  // cover every node still shoot and train them.
  std::vector<bool> covered(windows.size());
  for (std::size_t w = 0; w < windows.size(); ++w) covered[w] = keys_cover_every_node(p, windows[w].first, windows[w].first + windows[w].second);
  const bool learning = (s.learn_wave_speed && !s.inextensible) || s.learn_damping;
  const bool some_partial = std::find(covered.begin(), covered.end(), false) != covered.end();
  const bool clip_shot = s.shoot_parameters && learning && !p.keys.empty() && some_partial;
  if (clip_shot) now = shoot_clip(p, now);
  for (std::size_t w = 0; w < windows.size() && !failed; ++w) {
    if (s.shoot_parameters && covered[w]) now = shoot_parameters(p, now, state, windows[w].first, windows[w].first + windows[w].second);
    const bool hold = clip_shot && !covered[w];
    RopeSettings window_settings = now;
    if (hold) {
      window_settings.learn_wave_speed = window_settings.learn_damping = false;
      window_settings.keyed_baseline = true;
    }
    const std::unique_ptr<RopeWindowProblem> made =
        window_problem(p, window_settings, state, windows[w].first, windows[w].second, static_cast<int>(columns.size()), &columns);
    const RopeWindowProblem& setup = *made;
    TrainSettings wts = window_train_settings(window_settings, setup);
    if (setup.baseline && (hold || (s.shoot_parameters && covered[w]))) wts.lbfgs_tolerance = s.keyed_loss_tolerance;
    if (s.max_seconds > 0)  // what is left, shared by the windows still to train (a spent budget: one iteration each)
      wts.max_seconds = std::max((s.max_seconds - seconds_since(started)) / static_cast<double>(windows.size() - w), 1e-9);
    Trained t = train(setup.problem, wts);
    failed = t.failed;
    rep.capped = rep.capped || t.capped;
    rep.windows.push_back({setup.t0, setup.t0 + setup.T, t.adam_iterations + t.lbfgs_iterations + t.lm_iterations, t.stop});
    rep.stop = least_converged(rep.stop, t.stop);
    rep.adam_iterations += t.adam_iterations;
    rep.lbfgs_iterations += t.lbfgs_iterations;
    rep.lm_iterations += t.lm_iterations;
    rep.evaluations += t.evaluations;
    rep.optimizer = to_string(t.optimizer);
    residual2 += t.rms_residual * t.rms_residual;
    const Eigen::Map<const Eigen::VectorXd> l(t.final_loss.values.data(), static_cast<Eigen::Index>(t.final_loss.values.size()));
    if (w == 0) {
      rep.final_loss.names = t.final_loss.names;
      loss_sum = l;
    } else {
      loss_sum += l;
    }
    nn::MlpShape shape = wts.network;
    shape.inputs = setup.problem.model->inputs();
    shape.outputs = setup.problem.model->outputs();
    RopeWindowFit fit{setup.t0, setup.T, setup.center, setup.S,
                      Field(nn::Mlp(shape), t.x.head(t.network_params), setup.constraint, true), setup.u};
    // The end state, carried over exactly into the next window.
    std::vector<std::vector<Eigen::Vector3d>> end_x, end_v;
    window_nodes(fit, N, {1.0}, &end_x, &end_v, nullptr);
    state.x = end_x[0];
    state.v = end_v[0];
    if (s.diagnostics) add_chain_columns(p, setup, fit, t.x.data() + t.network_params, &rep.chain);
    const physics::RopeConstants learned = setup.resolve(t.x.data() + t.network_params);
    if (s.learn_wave_speed && !hold) now.wave_speed = std::sqrt(learned.omega2) * setup.S / setup.T;
    if (s.learn_damping && !hold) now.damping = learned.gamma / setup.T;
    const bool ran_away = (s.learn_wave_speed && !(now.wave_speed > 0 && now.wave_speed <= kMaxLearnedWaveSpeed)) ||
                          (s.learn_damping && !(now.damping >= 0 && std::isfinite(now.damping)));
    if (!failed && ran_away) {
      failed = true;
      why = "the learned wave speed or damping ran away (c = " + format_number("%g", now.wave_speed) + " m/s, gamma = " +
            format_number("%g", now.damping) + "/s)";
      now = s;  // the integrator's reference below needs a chain it can step
    }
    if (s.diagnostics && !t.waterfall.planes.empty()) {
      // Windows side by side: each window's own columns, its rows resampled alike (kDiagnosticRows).
      Waterfall& wf = rep.waterfall;
      if (wf.planes.empty()) {
        wf.terms = t.waterfall.terms;
        wf.iterations = t.waterfall.iterations;
        wf.history = t.waterfall.history;
        wf.planes.resize(t.waterfall.planes.size());
      }
      const int cols = static_cast<int>(t.waterfall.times.size()), first = cols - kWindowGrid;
      std::vector<std::vector<float>> merged(wf.planes.size());
      const int old_cols = static_cast<int>(wf.times.size());
      for (std::size_t pl = 0; pl < wf.planes.size(); ++pl)
        for (int r = 0; r < t.waterfall.rows(); ++r) {
          for (int c = 0; c < old_cols; ++c) merged[pl].push_back(wf.planes[pl][static_cast<std::size_t>(r * old_cols + c)]);
          for (int c = first; c < cols; ++c) merged[pl].push_back(t.waterfall.planes[pl][static_cast<std::size_t>(r * cols + c)]);
        }
      wf.planes = std::move(merged);
      wf.times.insert(wf.times.end(), t.waterfall.times.begin() + first, t.waterfall.times.end());
      for (int r = 0; r < t.waterfall.rows(); ++r) {
        wf.iterations[static_cast<std::size_t>(r)] = std::max(wf.iterations[static_cast<std::size_t>(r)], t.waterfall.iterations[static_cast<std::size_t>(r)]);
        for (std::size_t k = 0; k < wf.history[static_cast<std::size_t>(r)].size(); ++k)
          wf.history[static_cast<std::size_t>(r)][k] += t.waterfall.history[static_cast<std::size_t>(r)][k];
      }
    }
    fits.push_back(std::move(fit));
  }
  if (s.diagnostics) {
    to_shared_columns(&rep.waterfall.times, &rep.waterfall.planes);
    to_shared_columns(&rep.chain.times, &rep.chain.planes);
  }
  const int W = static_cast<int>(fits.size());
  for (int k = 0; k < loss_sum.size(); ++k) rep.final_loss.values.push_back(loss_sum[k] / W);
  rep.rms_residual = std::sqrt(residual2 / W);
  result.curve = std::make_shared<RopeCurve>(std::move(fits), N);

  // Checks over the clip: stretch, keys, the integrator's solution and the lag.
  std::vector<double> times;
  const int frames = std::max(2, static_cast<int>(std::ceil((p.end_time - p.start_time) * kRopeCheckRate)) + 1);
  for (int j = 0; j < frames; ++j) times.push_back(p.start_time + (p.end_time - p.start_time) * j / (frames - 1.0));
  std::vector<std::vector<Eigen::Vector3d>> pos;
  result.curve->evaluate(times, &pos);
  const auto ref = integrate_rope(p, now, times);  // the physics learned, if any
  for (std::size_t j = 0; j < times.size(); ++j) {
    for (int seg = 0; seg + 1 < N; ++seg)
      result.max_stretch = std::max(result.max_stretch, (pos[j][static_cast<std::size_t>(seg + 1)] - pos[j][static_cast<std::size_t>(seg)]).norm() /
                                                            p.rest[static_cast<std::size_t>(seg)] - 1);
    for (int i = 0; i < N; ++i)
      result.integrator_distance = std::max(result.integrator_distance, (pos[j][static_cast<std::size_t>(i)] - ref[j][static_cast<std::size_t>(i)]).norm());
  }
  result.lag = rope_lag(pos, times);
  result.integrator_lag = rope_lag(ref, times);
  if (!p.keys.empty()) {
    std::vector<double> kt;
    for (const NodeKey& k : p.keys) kt.push_back(k.time);
    std::vector<std::vector<Eigen::Vector3d>> kp;
    result.curve->evaluate(kt, &kp);
    double sum = 0;
    for (std::size_t k = 0; k < p.keys.size(); ++k) {
      const double m = (kp[k][static_cast<std::size_t>(p.keys[k].node)] - p.keys[k].position).norm();
      rep.max_key_miss = std::max(rep.max_key_miss, m);
      sum += m * m;
    }
    rep.rms_key_miss = std::sqrt(sum / static_cast<double>(p.keys.size()));
  }
  const double L = chain_length(p);
  rep.parameters.clear();
  // The inextensible limit has no finite wave speed to report (and the report never holds a non-finite number).
  const auto source = [](bool learned) { return learned ? "learned" : "given"; };
  if (!s.inextensible)
    rep.parameters.push_back({"wave_speed", "c", "m/s", {now.wave_speed}, s.learn_wave_speed, source(s.learn_wave_speed)});
  // The last four are measured on the fitted chain, not physics the fit used.
  const std::vector<Parameter> rest_of = {
      {"damping", "gamma", "1/s", {mean_damping(now)}, s.learn_damping, source(s.learn_damping)},
      {"gravity", "g", "m/s^2", {s.gravity[0], s.gravity[1], s.gravity[2]}, false},
      {"window", "T_w", "s", {s.window}, false},
      {"max_stretch", "stretch", "%", {100 * result.max_stretch}, false, "measured"},
      {"integrator_distance", "d_ref", "% of length", {100 * result.integrator_distance / L}, false, "measured"},
      {"lag", "lag", "s", {result.lag}, false, "measured"},
      {"integrator_lag", "lag_ref", "s", {result.integrator_lag}, false, "measured"},
  };
  rep.parameters.insert(rep.parameters.end(), rest_of.begin(), rest_of.end());
  if (failed || !std::isfinite(rep.rms_residual) || !std::isfinite(result.integrator_distance)) {
    rep.status = FitStatus::diverged;
    rep.message = !why.empty() ? why : failed ? "training produced a non-finite loss" : "the fitted chain is not finite";
    result.curve.reset();
  }
  rep.seconds = seconds_since(started);
  return result;
}

}  // namespace pinnbake::fit
