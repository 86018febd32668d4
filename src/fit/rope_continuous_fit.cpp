#include "fit/rope_continuous_fit.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <random>

#include "core/error.h"
#include "core/text.h"
#include "physics/rope_continuous.h"

namespace pinnbake::fit {

namespace {

// Streams of a field of (tau, u) at one point (physics/model.h order, dims 2).
enum Stream { kV = 0, kT = 1, kU = 2, kTT = 3, kUU = 4, kStreams = 5 };

// The natural cubic spline through knots u_0 < ... < u_{K-1} as weights on the knot values: value, first
// and second derivative at any u (outside the knots the end pieces continue).
class SplineBasis {
 public:
  explicit SplineBasis(std::vector<double> knots) : u_(std::move(knots)) {
    const int K = static_cast<int>(u_.size());
    // Second derivatives m = A^-1 B y, natural ends (m_0 = m_{K-1} = 0).
    Eigen::MatrixXd A = Eigen::MatrixXd::Identity(K, K), B = Eigen::MatrixXd::Zero(K, K);
    for (int i = 1; i + 1 < K; ++i) {
      const double h0 = u_[static_cast<std::size_t>(i)] - u_[static_cast<std::size_t>(i - 1)];
      const double h1 = u_[static_cast<std::size_t>(i + 1)] - u_[static_cast<std::size_t>(i)];
      A(i, i - 1) = h0;
      A(i, i) = 2 * (h0 + h1);
      A(i, i + 1) = h1;
      B(i, i - 1) = 6 / h0;
      B(i, i) = -6 / h0 - 6 / h1;
      B(i, i + 1) = 6 / h1;
    }
    M_ = A.partialPivLu().solve(B);
  }
  int size() const { return static_cast<int>(u_.size()); }
  // w.row(d): the weights of derivative d at u.
  Eigen::Matrix<double, 3, Eigen::Dynamic> weights(double u) const {
    const int K = size();
    Eigen::Matrix<double, 3, Eigen::Dynamic> w = Eigen::Matrix<double, 3, Eigen::Dynamic>::Zero(3, K);
    int k = 0;
    while (k + 2 < K && u > u_[static_cast<std::size_t>(k + 1)]) ++k;
    const double h = u_[static_cast<std::size_t>(k + 1)] - u_[static_cast<std::size_t>(k)];
    const double a = (u_[static_cast<std::size_t>(k + 1)] - u) / h, b = 1 - a;
    w(0, k) += a;
    w(0, k + 1) += b;
    w(1, k) -= 1 / h;
    w(1, k + 1) += 1 / h;
    // The curvature part through m = M y.
    const double c0 = (a * a * a - a) * h * h / 6, c1 = (b * b * b - b) * h * h / 6;
    const double d0 = -(3 * a * a - 1) * h / 6, d1 = (3 * b * b - 1) * h / 6;
    w.row(0) += c0 * M_.row(k) + c1 * M_.row(k + 1);
    w.row(1) += d0 * M_.row(k) + d1 * M_.row(k + 1);
    w.row(2) += a * M_.row(k) + b * M_.row(k + 1);
    return w;
  }

 private:
  std::vector<double> u_;
  Eigen::MatrixXd M_;
};

// B(u) = beta prod_k (u - u_k)^2 with beta making its largest value on [0, 1] one: value and two derivatives.
struct KeyedNodesBump {
  std::vector<double> coef;  // ascending powers
  Eigen::Vector3d at(double u) const {
    Eigen::Vector3d v = Eigen::Vector3d::Zero();
    double p = 1;
    for (std::size_t i = 0; i < coef.size(); ++i, p *= u) v[0] += coef[i] * p;
    p = 1;
    for (std::size_t i = 1; i < coef.size(); ++i, p *= u) v[1] += static_cast<double>(i) * coef[i] * p;
    p = 1;
    for (std::size_t i = 2; i < coef.size(); ++i, p *= u) v[2] += static_cast<double>(i * (i - 1)) * coef[i] * p;
    return v;
  }
  static KeyedNodesBump of(const std::vector<double>& roots) {
    KeyedNodesBump b;
    b.coef = {1};
    for (double r : roots) {
      std::vector<double> next(b.coef.size() + 2, 0);
      for (std::size_t i = 0; i < b.coef.size(); ++i) {
        next[i] += r * r * b.coef[i];
        next[i + 1] += -2 * r * b.coef[i];
        next[i + 2] += b.coef[i];
      }
      b.coef = std::move(next);
    }
    double top = 0;
    for (int j = 0; j <= 400; ++j) top = std::max(top, b.at(j / 400.0)[0]);
    for (double& c : b.coef) c /= top;
    return b;
  }
};

// The key constraint of one continuous window (fit/rope_continuous_fit.h): per point the base streams
// (b + g, P_b) and the multipliers' streams (D for the position rows, 1 - u for the tension).
class ContinuousWindow final : public KeyConstraint {
 public:
  struct Tab : Table {
    Eigen::MatrixXd base;  // 4 x 5n
    Eigen::MatrixXd D, E;  // 5 x n: multiplier streams of the positions and of the tension
  };
  // Everything per point is a function of (tau, u) the window set up.
  using PointStreams = std::function<void(double tau, double u, Eigen::Matrix<double, 4, kStreams>* base, Eigen::Matrix<double, kStreams, 1>* D)>;

  // The colliders' shapes at tau in window units (starts, axes; physics/rope_continuous.h), when the window has contacts.
  using Shapes = std::function<void(double tau, std::vector<Eigen::Vector3d>* start, std::vector<Eigen::Vector3d>* axis)>;

  ContinuousWindow(PointStreams at, Eigen::MatrixXd key_points, std::vector<Eigen::Vector3d> key_y, std::vector<Eigen::Vector3d> key_v,
                   Shapes shapes = {}, int colliders = 0)
      : at_(std::move(at)), key_points_(std::move(key_points)), key_y_(std::move(key_y)), key_v_(std::move(key_v)),
        shapes_(std::move(shapes)), colliders_(colliders) {}

  int dims() const override { return 2; }
  int outputs() const override { return 4; }
  bool soft() const override { return false; }

  std::unique_ptr<Table> table(const Eigen::MatrixXd& points) const override {
    auto t = std::make_unique<Tab>();
    const int n = static_cast<int>(points.cols());
    t->n = n;
    // With contacts, the prescribed rows after the network's: u, then each collider's shape.
    const int C0 = physics::ContinuousRope::collider_row();
    t->base.setZero(shapes_ ? C0 + 6 * colliders_ : 4, kStreams * n);
    t->D.setZero(kStreams, n);
    t->E.setZero(kStreams, n);
    Eigen::Matrix<double, 4, kStreams> b;
    Eigen::Matrix<double, kStreams, 1> d;
    std::vector<Eigen::Vector3d> start, axis;
    for (int j = 0; j < n; ++j) {
      if (shapes_) {
        t->base(physics::ContinuousRope::kPlaceRow, j) = points(1, j);
        shapes_(points(0, j), &start, &axis);
        for (int c = 0; c < colliders_; ++c) {
          t->base.block<3, 1>(C0 + 6 * c, j) = start[static_cast<std::size_t>(c)];
          t->base.block<3, 1>(C0 + 6 * c + 3, j) = axis[static_cast<std::size_t>(c)];
        }
      }
      at_(points(0, j), points(1, j), &b, &d);
      for (int s = 0; s < kStreams; ++s) t->base.block<4, 1>(0, static_cast<Eigen::Index>(s) * n + j) = b.col(s);
      t->D.col(j) = d;
      t->E(kV, j) = 1 - points(1, j);
      t->E(kU, j) = -1;
    }
    return t;
  }

  void wrap(const Table& tt, const Eigen::MatrixXd& N, int order, physics::Streams* f) const override {
    const Tab& t = static_cast<const Tab&>(tt);
    const int n = t.n, S = 1 + 2 * order;
    f->n = n;
    f->dims = 2;
    f->order = order;
    f->data = t.base.leftCols(static_cast<Eigen::Index>(S) * n);
    for (int r = 0; r < 4; ++r) {
      const Eigen::MatrixXd& M = r < 3 ? t.D : t.E;
      for (int j = 0; j < n; ++j) {
        const auto nv = [&](int s) { return N(r, static_cast<Eigen::Index>(s) * n + j); };
        const auto m = [&](int s) { return M(s, j); };
        auto fv = [&](int s) -> double& { return f->data(r, static_cast<Eigen::Index>(s) * n + j); };
        fv(kV) += m(kV) * nv(kV);
        fv(kT) += m(kT) * nv(kV) + m(kV) * nv(kT);
        fv(kU) += m(kU) * nv(kV) + m(kV) * nv(kU);
        if (order < 2) continue;
        fv(kTT) += m(kTT) * nv(kV) + 2 * m(kT) * nv(kT) + m(kV) * nv(kTT);
        fv(kUU) += m(kUU) * nv(kV) + 2 * m(kU) * nv(kU) + m(kV) * nv(kUU);
      }
    }
  }

  // wrap's part linear in N, per output row block (fit/constraint.h): the position rows' multiplier D, the tension's E.
  bool linear_wrap(const Table& tt, const Eigen::MatrixXd& N, int order, Eigen::MatrixXd* f) const override {
    const Tab& t = static_cast<const Tab&>(tt);
    const int n = t.n, S = 1 + 2 * order;
    if (N.rows() % 4 != 0 || N.cols() < static_cast<Eigen::Index>(S) * n) return false;
    const Eigen::Index R = N.rows() / 4;
    f->resize(N.rows(), static_cast<Eigen::Index>(S) * n);
    for (int r = 0; r < 4; ++r) {
      const Eigen::MatrixXd& M = r < 3 ? t.D : t.E;
      const auto Nb = N.middleRows(r * R, R);
      auto Fb = f->middleRows(r * R, R);
      const auto m = [&](int s) { return M.row(s).transpose().asDiagonal(); };
      const auto nv = [&](int s) { return Nb.middleCols(static_cast<Eigen::Index>(s) * n, n); };
      auto fv = [&](int s) { return Fb.middleCols(static_cast<Eigen::Index>(s) * n, n); };
      fv(kV) = nv(kV) * m(kV);
      fv(kT) = nv(kV) * m(kT) + nv(kT) * m(kV);
      fv(kU) = nv(kV) * m(kU) + nv(kU) * m(kV);
      if (order < 2) continue;
      fv(kTT) = nv(kV) * m(kTT) + 2 * (nv(kT) * m(kT)) + nv(kTT) * m(kV);
      fv(kUU) = nv(kV) * m(kUU) + 2 * (nv(kU) * m(kU)) + nv(kUU) * m(kV);
    }
    return true;
  }

  void adjoint(const Table& tt, const physics::Streams& df, Eigen::MatrixXd* dN) const override {
    const Tab& t = static_cast<const Tab&>(tt);
    const int n = t.n, order = df.order, S = 1 + 2 * order;
    dN->setZero(4, static_cast<Eigen::Index>(S) * n);
    for (int r = 0; r < 4; ++r) {
      const Eigen::MatrixXd& M = r < 3 ? t.D : t.E;
      for (int j = 0; j < n; ++j) {
        const auto g = [&](int s) { return df.data(r, static_cast<Eigen::Index>(s) * n + j); };
        const auto m = [&](int s) { return M(s, j); };
        auto out = [&](int s) -> double& { return (*dN)(r, static_cast<Eigen::Index>(s) * n + j); };
        out(kV) += m(kV) * g(kV) + m(kT) * g(kT) + m(kU) * g(kU);
        out(kT) += m(kV) * g(kT);
        out(kU) += m(kV) * g(kU);
        if (order < 2) continue;
        out(kV) += m(kTT) * g(kTT) + m(kUU) * g(kUU);
        out(kT) += 2 * m(kT) * g(kTT);
        out(kU) += 2 * m(kU) * g(kUU);
        out(kTT) += m(kV) * g(kTT);
        out(kUU) += m(kV) * g(kUU);
      }
    }
  }

  const Eigen::MatrixXd& key_points() const override { return key_points_; }

  // Exact keys: the squared misses of every key point's position (and, at tau = 0, velocity) measure round-off.
  double key_loss(const physics::Streams& f, double, physics::Streams*, std::vector<double>* per_key) const override {
    const int K = static_cast<int>(key_points_.cols());
    if (per_key) per_key->assign(static_cast<std::size_t>(K), 0.0);
    double L = 0;
    for (int k = 0; k < K; ++k) {
      double miss = (f.data.block<3, 1>(0, k) - key_y_[static_cast<std::size_t>(k)]).squaredNorm();
      if (key_points_(0, k) == 0) miss += (f.data.block<3, 1>(0, K + k) - key_v_[static_cast<std::size_t>(k)]).squaredNorm();
      if (per_key) (*per_key)[static_cast<std::size_t>(k)] = miss;
      L += miss / K;
    }
    return L;
  }

 private:
  PointStreams at_;
  Eigen::MatrixXd key_points_;
  std::vector<Eigen::Vector3d> key_y_, key_v_;
  Shapes shapes_;
  int colliders_ = 0;
};

// The power of (1 - u) that fades the top's motion beyond its cubic within a window into the chain.
// (Measured on the test chain and testdata/rope_chain.gltf's LINEAR-keyed top: 2 and 4 fit worse.)
constexpr double kRoughFade = 16;

struct ContinuousSetup final : RopeWindowProblem {
  physics::ContinuousRope model;
  int N = 0;

  ContinuousSetup(const RopeProblem& p, const RopeSettings& s, const physics::ChainState& state, double start, double length,
                  int first_column, std::vector<double>* column_times)
      : model(rope_constants(p, s, length, chain_length(p))) {
    N = static_cast<int>(p.rest.size()) + 1;
    t0 = start;
    T = length;
    S = chain_length(p);
    center = state.x[0];
    double along = 0;
    u.push_back(0);
    for (double l : p.rest) u.push_back((along += l) / S);
    u.back() = 1;
    const physics::RopeConstants& c = model.constants();
    // The constraint outlives this setup (the fitted window's Field holds it): its functions copy what they use.
    const int NN = N;
    const std::vector<double> uk = u;
    zero_output = true;  // the network starts on b + g
    const auto top = window_top(p, t0, T, center, S);
    const auto top_streams = [top](double tau) {
      Eigen::Matrix<double, 3, 2> m;  // y, y'
      Eigen::Vector3d y, v;
      top(tau, &y, &v);
      m << y, v;
      return m;
    };
    const Eigen::Matrix<double, 3, 2> top0 = top_streams(0), top1 = top_streams(1);
    const SplineBasis nodes(u);
    // The start state in window units, per node.
    Eigen::MatrixXd X0(3, N), V0(3, N);
    for (int i = 0; i < N; ++i) {
      X0.col(i) = (state.x[static_cast<std::size_t>(i)] - center) / S;
      V0.col(i) = state.v[static_cast<std::size_t>(i)] * (T / S);
    }
    const double g = c.gravity.norm();
    // b's node values at tau: 3 x N each for y, y', y''.
    const auto node_values = [=](double tau, Eigen::MatrixXd* y, Eigen::MatrixXd* y1, Eigen::MatrixXd* y2) {
      y->resize(3, NN);
      y1->resize(3, NN);
      y2->resize(3, NN);
      const Eigen::Matrix<double, 3, 2> tm = top_streams(tau);
      // The top's move beyond its start velocity: its smooth part (the cubic through the top's state at the
      // window's ends) faded by (1 - u), the rest (a LINEAR-keyed top's velocity jumps at every key) by
      // (1 - u)^kRoughFade, its acceleration unseen by the residual.
      const double t2 = tau * tau, t3 = t2 * tau;
      const Eigen::Vector3d h = (2 * t3 - 3 * t2 + 1) * top0.col(0) + (t3 - 2 * t2 + tau) * top0.col(1) + (-2 * t3 + 3 * t2) * top1.col(0) +
                                (t3 - t2) * top1.col(1);
      const Eigen::Vector3d h1 = (6 * t2 - 6 * tau) * top0.col(0) + (3 * t2 - 4 * tau + 1) * top0.col(1) + (-6 * t2 + 6 * tau) * top1.col(0) +
                                 (3 * t2 - 2 * tau) * top1.col(1);
      const Eigen::Vector3d h2 = (12 * tau - 6) * top0.col(0) + (6 * tau - 4) * top0.col(1) + (-12 * tau + 6) * top1.col(0) +
                                 (6 * tau - 2) * top1.col(1);
      const Eigen::Vector3d shift = h - top0.col(0) - tau * top0.col(1), shift1 = h1 - top0.col(1);
      const Eigen::Vector3d rough = tm.col(0) - h, rough1 = tm.col(1) - h1;
      for (int i = 1; i < NN; ++i) {
        const double fade = 1 - uk[static_cast<std::size_t>(i)], sharp = std::pow(fade, kRoughFade);
        y->col(i) = X0.col(i) + tau * V0.col(i) + fade * shift + sharp * rough;
        y1->col(i) = V0.col(i) + fade * shift1 + sharp * rough1;
        y2->col(i) = fade * h2;
      }
      y->col(0) = tm.col(0);
      y1->col(0) = tm.col(1);
      y2->col(0) = h2;
    };
    // The keys in the window (at its end), per node the last.
    std::vector<std::pair<int, Eigen::Vector3d>> keyed;
    for (const NodeKey& nk : p.keys) {
      const double tau = (nk.time - t0) / T;
      if (tau <= kKeyTauEpsilon || tau > 1 + kKeyTauEpsilon) continue;
      if (tau < 1 - 1e-6) fail(Exit::internal, "rope: a key inside a continuous window");
      const Eigen::Vector3d y = (nk.position - center) / S;
      auto it = std::find_if(keyed.begin(), keyed.end(), [&](const auto& k) { return k.first == nk.node; });
      if (it != keyed.end()) it->second = y;
      else keyed.push_back({nk.node, y});
    }
    std::sort(keyed.begin(), keyed.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    // The keys' misses of b at tau = 1, joined by m(u) through 0 at the top.
    std::vector<double> miss_knots = {0};
    Eigen::MatrixXd misses = Eigen::MatrixXd::Zero(3, 1 + static_cast<Eigen::Index>(keyed.size()));
    std::vector<double> roots;
    {
      Eigen::MatrixXd y, y1, y2;
      node_values(1, &y, &y1, &y2);
      for (std::size_t k = 0; k < keyed.size(); ++k) {
        miss_knots.push_back(u[static_cast<std::size_t>(keyed[k].first)]);
        roots.push_back(miss_knots.back());
        misses.col(static_cast<Eigen::Index>(k + 1)) = keyed[k].second - y.col(keyed[k].first);
      }
    }
    const SplineBasis miss_spline(miss_knots);
    const KeyedNodesBump bump = KeyedNodesBump::of(roots);
    const bool has_keys = !keyed.empty();
    const Eigen::MatrixXd mw = misses;
    ContinuousWindow::PointStreams at = [=](double tau, double uu, Eigen::Matrix<double, 4, kStreams>* b,
                                                  Eigen::Matrix<double, kStreams, 1>* D) {
      Eigen::MatrixXd y, y1, y2;
      node_values(tau, &y, &y1, &y2);
      const auto w = nodes.weights(uu);
      b->setZero();
      b->block<3, 1>(0, kV) = y * w.row(0).transpose();
      b->block<3, 1>(0, kT) = y1 * w.row(0).transpose();
      b->block<3, 1>(0, kTT) = y2 * w.row(0).transpose();
      b->block<3, 1>(0, kU) = y * w.row(1).transpose();
      b->block<3, 1>(0, kUU) = y * w.row(2).transpose();
      // The tension's base: the static tension, zero at the free end.
      (*b)(3, kV) = g * (1 - uu);
      (*b)(3, kU) = -g;
      const double t2 = tau * tau;
      if (has_keys) {
        const auto mwt = miss_spline.weights(uu);
        const Eigen::Vector3d m0 = mw * mwt.row(0).transpose(), m1 = mw * mwt.row(1).transpose(), m2 = mw * mwt.row(2).transpose();
        b->block<3, 1>(0, kV) += t2 * m0;
        b->block<3, 1>(0, kT) += 2 * tau * m0;
        b->block<3, 1>(0, kTT) += 2 * m0;
        b->block<3, 1>(0, kU) += t2 * m1;
        b->block<3, 1>(0, kUU) += t2 * m2;
        const Eigen::Vector3d B = bump.at(uu);
        (*D)[kV] = uu * t2 * (1 - tau + B[0]);
        (*D)[kT] = uu * (2 * tau * (1 + B[0]) - 3 * t2);
        (*D)[kTT] = uu * (2 * (1 + B[0]) - 6 * tau);
        (*D)[kU] = t2 * ((1 - tau + B[0]) + uu * B[1]);
        (*D)[kUU] = t2 * (2 * B[1] + uu * B[2]);
      } else {
        (*D)[kV] = uu * t2;
        (*D)[kT] = 2 * uu * tau;
        (*D)[kTT] = 2 * uu;
        (*D)[kU] = t2;
        (*D)[kUU] = 0;
      }
    };
    // Key points: the start state at every node below the top, then the keys.
    Eigen::MatrixXd kp(2, N - 1 + static_cast<Eigen::Index>(keyed.size()));
    std::vector<Eigen::Vector3d> ky, kv;
    for (int i = 1; i < N; ++i) {
      kp.col(i - 1) << 0, u[static_cast<std::size_t>(i)];
      ky.push_back(X0.col(i));
      kv.push_back(V0.col(i));
    }
    for (std::size_t k = 0; k < keyed.size(); ++k) {
      kp.col(N - 1 + static_cast<Eigen::Index>(k)) << 1, u[static_cast<std::size_t>(keyed[k].first)];
      ky.push_back(keyed[k].second);
      kv.push_back(Eigen::Vector3d::Zero());
    }
    ContinuousWindow::Shapes shapes;
    if (!c.contacts.empty()) {
      shapes = [bones = p.colliders, t0 = t0, T = T, S = S, center = center](double tau, std::vector<Eigen::Vector3d>* origin,
                                                                              std::vector<Eigen::Vector3d>* axis) {
        bones->shapes(t0 + tau * T, origin, axis);
        for (auto& x : *origin) x = (x - center) / S;
        for (auto& a : *axis) a /= S;
      };
    }
    constraint = std::make_shared<ContinuousWindow>(std::move(at), kp, ky, kv, std::move(shapes), c.colliders);

    problem.model = &model;
    problem.constraint = constraint.get();
    std::mt19937_64 rng(s.seed * 7919 + static_cast<std::uint64_t>(first_column));
    problem.collocation.resize(2, kContinuousTimes * kContinuousPlaces);
    for (int a = 0; a < kContinuousTimes; ++a)
      for (int b = 0; b < kContinuousPlaces; ++b) {
        const double ta = (a + uniform01(rng)) / kContinuousTimes, ub = (b + uniform01(rng)) / kContinuousPlaces;
        problem.collocation.col(a * kContinuousPlaces + b) << ta, ub;
      }
    problem.grid.resize(2, kWindowGrid * N);
    for (int j = 0; j < kWindowGrid; ++j) {
      for (int i = 0; i < N; ++i) problem.grid.col(j * N + i) << j / (kWindowGrid - 1.0), u[static_cast<std::size_t>(i)];
      column_times->push_back(t0 + T * j / (kWindowGrid - 1.0));
      for (int i = 0; i < N; ++i) problem.grid_column.push_back(first_column + j);
    }
    problem.column_times = *column_times;
    problem.weights = {1, 1};
    if (!c.contacts.empty()) problem.weights.push_back(s.collider_weight);
  }

  physics::RopeConstants resolve(const double* theta) const override { return model.resolve(theta); }

  Eigen::MatrixXd node_residuals(const Field& field, const double* theta, const Eigen::VectorXd& tau) const override {
    const auto m = static_cast<int>(tau.size());
    Eigen::MatrixXd pts(2, static_cast<Eigen::Index>(m) * N);
    for (int j = 0; j < m; ++j)
      for (int i = 0; i < N; ++i) pts.col(j * N + i) << tau[j], u[static_cast<std::size_t>(i)];
    const physics::Evaluation ev = model.evaluate(field.evaluate(pts, 2), theta, {1, 1}, nullptr, nullptr);
    Eigen::MatrixXd r = Eigen::MatrixXd::Zero(2 * N, m);
    for (int j = 0; j < m; ++j)
      for (int i = 1; i < N; ++i) {
        r(i, j) = ev.pointwise(0, j * N + i);
        r(N + i, j) = ev.pointwise(1, j * N + i);
      }
    return r;
  }
};

}  // namespace

std::unique_ptr<RopeWindowProblem> continuous_window(const RopeProblem& p, const RopeSettings& s, const physics::ChainState& state,
                                                     double start, double length, int first_column, std::vector<double>* column_times) {
  return std::make_unique<ContinuousSetup>(p, s, state, start, length, first_column, column_times);
}

}  // namespace pinnbake::fit
