#include "fit/oracle.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Sparse>
#include <Eigen/SparseLU>
#include <algorithm>
#include <cmath>

namespace pinnbake::fit {

namespace {

// One stretch between breakpoints: nodes first .. first + cells, spacing h.
struct Stretch {
  int first = 0, cells = 0;
  double h = 0;
};

struct Grid {
  std::vector<double> tau;
  std::vector<Stretch> stretches;
};

// Breakpoints 0, the key times, 1; each stretch between them gets equal cells.
Grid make_grid(const std::vector<UnitKey>& keys, const OracleOptions& o, int refine = 1) {
  std::vector<double> bp{0.0, 1.0};
  for (const UnitKey& k : keys) bp.push_back(std::clamp(k.tau, 0.0, 1.0));
  std::sort(bp.begin(), bp.end());
  bp.erase(std::unique(bp.begin(), bp.end(), [](double a, double b) { return b - a < 1e-12; }), bp.end());
  Grid g;
  g.tau.push_back(bp[0]);
  for (std::size_t s = 0; s + 1 < bp.size(); ++s) {
    const double L = bp[s + 1] - bp[s];
    Stretch st;
    st.first = static_cast<int>(g.tau.size()) - 1;
    st.cells = refine * std::max(o.min_stretch_cells, static_cast<int>(std::lround(L * o.cells)));
    st.h = L / st.cells;
    for (int i = 1; i <= st.cells; ++i) g.tau.push_back(i == st.cells ? bp[s + 1] : bp[s] + i * st.h);
    g.stretches.push_back(st);
  }
  return g;
}

// Difference stencils on a stretch: (offsets from the node, coefficients) for f' and f''.
struct Stencil {
  std::vector<int> at;
  std::vector<double> d1, d2;
};
Stencil stencil(const Stretch& st, int local) {
  const double h = st.h;
  Stencil s;
  if (local == 0) {
    s.at = {0, 1, 2, 3};
    s.d1 = {-1.5 / h, 2 / h, -0.5 / h, 0};
    s.d2 = {2 / (h * h), -5 / (h * h), 4 / (h * h), -1 / (h * h)};
  } else if (local == st.cells) {
    s.at = {0, -1, -2, -3};
    s.d1 = {1.5 / h, -2 / h, 0.5 / h, 0};
    s.d2 = {2 / (h * h), -5 / (h * h), 4 / (h * h), -1 / (h * h)};
  } else {
    s.at = {-1, 0, 1};
    s.d1 = {-0.5 / h, 0, 0.5 / h};
    s.d2 = {1 / (h * h), -2 / (h * h), 1 / (h * h)};
  }
  return s;
}

int node_of(const Grid& g, double tau) {
  const auto it = std::min_element(g.tau.begin(), g.tau.end(), [tau](double a, double b) { return std::abs(a - tau) < std::abs(b - tau); });
  return static_cast<int>(it - g.tau.begin());
}

using Triplets = std::vector<Eigen::Triplet<double>>;

// The KKT system of one grid (and anchor mode): the augmented system
//     [I A 0; A' 0 C'; 0 C 0] [s; x; mu] = [b; 0; d],   s = b - A x the weighted residual,
// A = A2 + gamma A1 + omega2 A0 affine in the parameters (A0 the nodes' own values), C the key and
// continuity constraints. A learned anchor is a level e added to the curve: with f = h + e and
// e = a + g / omega2 the residual is h'' + gamma h' + omega2 h, and e enters only the position keys'
// constraints h(tau_k) + e = y_k (a column of C, not a dense column of A); then a = e - g / omega2. Its sparsity pattern does not depend on (omega2, gamma), so the
// fill-reducing ordering is computed once per grid and each parameter value costs one numeric factorisation.
class Kkt {
 public:
  Kkt(const std::vector<UnitKey>& keys, const Grid& g, bool learn_anchor) : g_(g), learn_anchor_(learn_anchor) {
    n_ = static_cast<int>(g.tau.size());
    unknowns_ = n_ + (learn_anchor ? 1 : 0);
    for (const Stretch& st : g.stretches)
      for (int local = 0; local <= st.cells; ++local) {
        const double w = (local == 0 || local == st.cells ? 0.5 : 1.0) * st.h, sw = std::sqrt(w);
        const Stencil s = stencil(st, local);
        const int i = st.first + local;
        for (std::size_t j = 0; j < s.at.size(); ++j)
          entries_.push_back({rows_, i + s.at[j], sw * s.d2[j], sw * s.d1[j], s.at[j] == 0 ? sw : 0.0});
        row_weight_.push_back(sw);
        ++rows_;
      }
    auto derivative_row = [&](const Stretch& st, int local, double sign) {
      const Stencil s = stencil(st, local);
      for (std::size_t j = 0; j < s.at.size(); ++j)
        if (s.d1[j] != 0) C_.emplace_back(static_cast<int>(d_.size()), st.first + local + s.at[j], sign * s.d1[j]);
    };
    bool any_position = false;
    for (const UnitKey& k : keys) {
      if (!k.has_position) continue;
      C_.emplace_back(static_cast<int>(d_.size()), node_of(g, k.tau), 1.0);
      if (learn_anchor) C_.emplace_back(static_cast<int>(d_.size()), n_, 1.0);
      d_.push_back(k.y);
      any_position = true;
    }
    // Without a position key and with a learned anchor every level is as good as any other.
    ok_ = any_position || !learn_anchor;
    const int S = static_cast<int>(g.stretches.size());
    for (int b = 0; b <= S; ++b) {
      const int node = b == 0 ? 0 : g.stretches[static_cast<std::size_t>(b - 1)].first + g.stretches[static_cast<std::size_t>(b - 1)].cells;
      const UnitKey* vk = nullptr;
      for (const UnitKey& k : keys)
        if (k.has_velocity && node_of(g, k.tau) == node) vk = &k;
      if (vk) {
        if (b > 0) {
          derivative_row(g.stretches[static_cast<std::size_t>(b - 1)], g.stretches[static_cast<std::size_t>(b - 1)].cells, 1);
          d_.push_back(vk->v);
        }
        if (b < S) {
          derivative_row(g.stretches[static_cast<std::size_t>(b)], 0, 1);
          d_.push_back(vk->v);
        }
      } else if (b > 0 && b < S) {  // f' continuous across the breakpoint
        derivative_row(g.stretches[static_cast<std::size_t>(b - 1)], g.stretches[static_cast<std::size_t>(b - 1)].cells, 1);
        derivative_row(g.stretches[static_cast<std::size_t>(b)], 0, -1);
        d_.push_back(Eigen::Vector3d::Zero());
      }
    }
    m_ = static_cast<int>(d_.size());
  }

  // Factorises the system at (omega2, gamma) and solves it; the optimum on this grid into out.
  bool solve(const OracleSpring& sp, Optimum& out) {
    if (!ok_) return false;
    const int N = rows_ + unknowns_ + m_;
    Triplets K;
    K.reserve(static_cast<std::size_t>(rows_) + 2 * entries_.size() + 2 * C_.size());
    for (int r = 0; r < rows_; ++r) K.emplace_back(r, r, 1.0);
    // Every entry is written even where its value is 0 (gamma = 0), so the pattern stays the analysed one.
    for (const Entry& e : entries_) {
      const double v = e.a2 + sp.gamma * e.a1 + sp.omega2 * e.a0;
      K.emplace_back(e.row, rows_ + e.col, v);
      K.emplace_back(rows_ + e.col, e.row, v);
    }
    for (const auto& t : C_) {
      K.emplace_back(rows_ + unknowns_ + t.row(), rows_ + t.col(), t.value());
      K.emplace_back(rows_ + t.col(), rows_ + unknowns_ + t.row(), t.value());
    }
    Eigen::SparseMatrix<double> M(N, N);
    M.setFromTriplets(K.begin(), K.end());
    if (!analysed_) {
      lu_.analyzePattern(M);
      analysed_ = true;
    }
    lu_.factorize(M);
    ++out.solves;
    if (lu_.info() != Eigen::Success) return false;
    Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(N, 3);
    // r = f'' + gamma f' + omega2 (f - a) - g: the given anchor's term and gravity move to the right-hand
    // side (both are in the level e when the anchor is learned).
    const Eigen::Vector3d c = learn_anchor_ ? Eigen::Vector3d::Zero() : Eigen::Vector3d(sp.gravity + sp.omega2 * sp.anchor);
    for (int r = 0; r < rows_; ++r) rhs.row(r) = row_weight_[static_cast<std::size_t>(r)] * c.transpose();
    for (int k = 0; k < m_; ++k) rhs.row(rows_ + unknowns_ + k) = d_[static_cast<std::size_t>(k)].transpose();
    sol_ = lu_.solve(rhs);
    if (lu_.info() != Eigen::Success || !sol_.allFinite()) return false;
    const Eigen::Vector3d level = learn_anchor_ ? Eigen::Vector3d(sol_.row(rows_ + n_).transpose()) : Eigen::Vector3d::Zero();
    // At omega2 = 0 no anchor acts: reported as the level.
    anchor_ = learn_anchor_ ? Eigen::Vector3d(sp.omega2 > 0 ? level - sp.gravity / sp.omega2 : level) : sp.anchor;
    out.tau = g_.tau;
    out.y = sol_.middleRows(rows_, n_).transpose();
    out.y.colwise() += level;
    out.anchor = anchor_;
    out.omega2 = sp.omega2;
    out.gamma = sp.gamma;
    out.objective = sol_.topRows(rows_).squaredNorm();
    out.valid = true;
    return true;
  }

  // The gradient and Hessian of the profile objective J(omega2, gamma) = min over the curve (and a learned
  // anchor) at the point of the last solve(), with its factorisation: for each parameter p the derivative
  // of the optimum solves the same system, [I A 0; A' 0 C'; 0 C 0] [ds; dx; dmu] = [u_p; w_p; 0] with
  // u_p = db/dp - A_p x and w_p = -A_p' s; then dJ/dp = 2 s.u_p and, A and b being affine in the
  // parameters, d2J/dp dq = 2 (ds_q.u_p + w_p.dx_q). Exact (no finite differences): Newton converges
  // quadratically.
  void derivatives(Eigen::Vector2d& grad, Eigen::Matrix2d& hess) {
    const Eigen::MatrixXd s = sol_.topRows(rows_), x = sol_.middleRows(rows_, unknowns_);
    Eigen::MatrixXd u[2], w[2], ds[2], dx[2];
    for (int p = 0; p < 2; ++p) {
      u[p] = Eigen::MatrixXd::Zero(rows_, 3);
      w[p] = Eigen::MatrixXd::Zero(unknowns_, 3);
      for (const Entry& e : entries_) {
        const double a = p == 0 ? e.a0 : e.a1;  // A_omega2 = A0, A_gamma = A1
        if (a == 0) continue;
        u[p].row(e.row) -= a * x.row(e.col);
        w[p].row(e.col) -= a * s.row(e.row);
      }
      // b's omega2 term (a given anchor): db/domega2 = sqrt(w) anchor.
      if (p == 0 && !learn_anchor_)
        for (int r = 0; r < rows_; ++r) u[p].row(r) += row_weight_[static_cast<std::size_t>(r)] * anchor_.transpose();
      Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(rows_ + unknowns_ + m_, 3);
      rhs.topRows(rows_) = u[p];
      rhs.middleRows(rows_, unknowns_) = w[p];
      const Eigen::MatrixXd d = lu_.solve(rhs);
      ds[p] = d.topRows(rows_);
      dx[p] = d.middleRows(rows_, unknowns_);
    }
    for (int p = 0; p < 2; ++p) {
      grad[p] = 2 * (s.array() * u[p].array()).sum();
      for (int q = 0; q < 2; ++q) hess(p, q) = 2 * ((ds[q].array() * u[p].array()).sum() + (w[p].array() * dx[q].array()).sum());
    }
    hess = 0.5 * (hess + hess.transpose()).eval();
  }

 private:
  struct Entry {
    int row, col;
    double a2, a1, a0;  // sqrt(w) x (the f'' stencil, the f' stencil, the node's own value)
  };
  const Grid& g_;
  bool learn_anchor_ = false, ok_ = true, analysed_ = false;
  int n_ = 0, unknowns_ = 0, rows_ = 0, m_ = 0;
  std::vector<Entry> entries_;
  std::vector<double> row_weight_;  // sqrt(w) per row
  Triplets C_;
  std::vector<Eigen::Vector3d> d_;
  Eigen::SparseLU<Eigen::SparseMatrix<double>> lu_;
  Eigen::MatrixXd sol_;
  Eigen::Vector3d anchor_ = Eigen::Vector3d::Zero();
};

// The optimal curve at fixed omega2, gamma on grid g.
bool solve_fixed(const std::vector<UnitKey>& keys, const OracleSpring& sp, const Grid& g, Optimum& out) {
  Kkt kkt(keys, g, sp.learn_anchor);
  return kkt.solve(sp, out);
}

}  // namespace

Eigen::Vector3d Optimum::at(double t) const {
  const int n = static_cast<int>(tau.size());
  const auto it = std::upper_bound(tau.begin(), tau.end(), t);
  const int i = std::clamp(static_cast<int>(it - tau.begin()) - 1, 0, n - 2);
  auto slope = [&](int j) -> Eigen::Vector3d {
    // One-sided second-order slopes at the ends of the grid, central (possibly uneven) inside.
    if (j == 0) return (-3 * y.col(0) + 4 * y.col(1) - y.col(2)) / (tau[2] - tau[0]);
    if (j == n - 1) return (3 * y.col(n - 1) - 4 * y.col(n - 2) + y.col(n - 3)) / (tau[static_cast<std::size_t>(n - 1)] - tau[static_cast<std::size_t>(n - 3)]);
    const double h1 = tau[static_cast<std::size_t>(j)] - tau[static_cast<std::size_t>(j - 1)], h2 = tau[static_cast<std::size_t>(j + 1)] - tau[static_cast<std::size_t>(j)];
    return (-h2 / (h1 * (h1 + h2))) * y.col(j - 1) + ((h2 - h1) / (h1 * h2)) * y.col(j) + (h1 / (h2 * (h1 + h2))) * y.col(j + 1);
  };
  const double t0 = tau[static_cast<std::size_t>(i)], h = tau[static_cast<std::size_t>(i + 1)] - t0, s = (t - t0) / h;
  const double h00 = (1 + 2 * s) * (1 - s) * (1 - s), h10 = s * (1 - s) * (1 - s), h01 = s * s * (3 - 2 * s), h11 = s * s * (s - 1);
  return h00 * y.col(i) + h10 * h * slope(i) + h01 * y.col(i + 1) + h11 * h * slope(i + 1);
}

namespace {

// Richardson extrapolation of the grid's first- and second-order errors from grids of N, 2N and 4N cells:
// (y(N) - 6 y(2N) + 8 y(4N)) / 3 at the coarse grid's nodes (which the finer grids hold as every second and
// fourth node of each stretch), and the same for the objective and the anchor.
double extrapolate(double a, double b, double c) { return (a - 6 * b + 8 * c) / 3; }

Optimum richardson(const Optimum& g1, const Optimum& g2, const Optimum& g4) {
  Optimum out = g1;
  if (!g1.valid || !g2.valid || !g4.valid) {
    out.valid = false;
    return out;
  }
  auto at = [](const Optimum& o, double tau, std::size_t& f) {
    while (f + 1 < o.tau.size() && o.tau[f] < tau - 1e-13) ++f;
    return o.y.col(static_cast<Eigen::Index>(f));
  };
  std::size_t f2 = 0, f4 = 0;
  for (std::size_t i = 0; i < g1.tau.size(); ++i) {
    const auto c = static_cast<Eigen::Index>(i);
    out.y.col(c) = (g1.y.col(c) - 6 * at(g2, g1.tau[i], f2) + 8 * at(g4, g1.tau[i], f4)) / 3;
  }
  out.objective = extrapolate(g1.objective, g2.objective, g4.objective);
  out.anchor = (g1.anchor - 6 * g2.anchor + 8 * g4.anchor) / 3;
  out.solves = g1.solves + g2.solves + g4.solves;
  return out;
}

}  // namespace

Optimum spring_curve(const std::vector<UnitKey>& keys, const OracleSpring& spring, const OracleOptions& options) {
  Optimum o[3];
  for (int r = 0; r < 3; ++r)
    if (!solve_fixed(keys, spring, make_grid(keys, options, 1 << r), o[r])) o[r].valid = false;
  return richardson(o[0], o[1], o[2]);
}

namespace {

// The spring at p = (omega2, gamma).
OracleSpring with(const OracleSpring& spring, const Eigen::Vector2d& p) {
  OracleSpring s = spring;
  s.omega2 = p[0], s.gamma = p[1];
  return s;
}

// The profile objective's minimiser on one grid from p = (omega2, gamma): Newton's method with the exact
// gradient and Hessian (Kkt::derivatives), only the learned components moving, omega2 >= 0 and gamma >= 0
// as bounds (each held at 0 while the gradient pushes below it), a backtracking line search on J. Stops when a step moves the parameters by less than options.tolerance relative.
Eigen::Vector2d search(const std::vector<UnitKey>& keys, const OracleSpring& spring, const Grid& g, Eigen::Vector2d p,
                       const OracleOptions& options, int& solves) {
  Kkt kkt(keys, g, spring.learn_anchor);
  const auto at = [&](const Eigen::Vector2d& q) { return with(spring, q); };
  Optimum o;
  if (!kkt.solve(at(p), o)) {
    solves += o.solves;
    return p;
  }
  double J = o.objective;
  Eigen::Vector2d grad;
  Eigen::Matrix2d hess;
  for (int it = 0; it < options.max_iterations; ++it) {
    kkt.derivatives(grad, hess);
    bool free[2] = {spring.learn_omega && !(p[0] <= 0 && grad[0] > 0), spring.learn_gamma && !(p[1] <= 0 && grad[1] > 0)};
    for (int i = 0; i < 2; ++i)
      if (!free[i]) hess.row(i).setZero(), hess.col(i).setZero(), hess(i, i) = 1, grad[i] = 0;
    if (grad.squaredNorm() == 0) break;
    // Where the Hessian is not positive definite, shifted until it is (a step toward lower J either way).
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(hess);
    const double lo = eig.eigenvalues().minCoeff(), hi = eig.eigenvalues().maxCoeff();
    if (lo <= 1e-12 * std::abs(hi)) hess += Eigen::Matrix2d::Identity() * (1e-6 * std::abs(hi) - lo + 1e-300);
    Eigen::Vector2d step = -hess.ldlt().solve(grad);
    // A step raises omega2 by at most a factor 4 and changes gamma by at most 3 max(gamma, 1); below 0
    // both are projected onto the bound.
    double scale = 1;
    if (step[0] > 3 * std::max(p[0], 1e-3)) scale = 3 * std::max(p[0], 1e-3) / step[0];
    if (std::abs(step[1]) > 3 * std::max(p[1], 1.0)) scale = std::min(scale, 3 * std::max(p[1], 1.0) / std::abs(step[1]));
    step *= scale;
    const double predicted = -grad.dot(step);  // first-order decrease of a full step
    bool accepted = false;
    Eigen::Vector2d q = p;
    for (double t = 1; t > 1e-8; t *= 0.5) {
      q = p + t * step;
      q = q.cwiseMax(0.0);
      Optimum trial;
      const bool ok = kkt.solve(at(q), trial);
      solves += trial.solves;
      // Within round-off of J the decrease cannot be seen: the full Newton step is taken on trust there.
      if (ok && (trial.objective <= J - 1e-4 * t * predicted || (t == 1 && predicted <= 1e-13 * J))) {
        J = trial.objective;
        accepted = true;
        break;
      }
    }
    if (!accepted) break;  // no lower J along the step: p is the minimum to round-off
    const bool small = std::abs(q[0] - p[0]) <= options.tolerance * std::max(p[0], 1e-3) && std::abs(q[1] - p[1]) <= options.tolerance * std::max(p[1], 1e-3);
    p = q;
    if (small) break;
  }
  solves += o.solves;
  return p;
}

}  // namespace

Optimum spring_optimum(const std::vector<UnitKey>& keys, const OracleSpring& spring, const OracleOptions& options) {
  if (!spring.learn_omega && !spring.learn_gamma) return spring_curve(keys, spring, options);
  int solves = 0;
  // The basin on a coarse grid from the given start and multiples of it, then each grid of the
  // extrapolation from there; the parameters are extrapolated like the curve.
  OracleOptions rough = options;
  rough.cells = std::max(64, options.cells / 8);
  const Grid gr = make_grid(keys, rough);
  Eigen::Vector2d best(0, 0);
  double best_v = HUGE_VAL;
  std::vector<Eigen::Vector2d> starts;
  for (double scale : {1.0, 0.5, 2.0, 0.25, 4.0}) {
    Eigen::Vector2d p(std::max(spring.omega2, 1e-6), std::max(spring.gamma, 0.0));
    if (spring.learn_omega) p[0] *= scale;
    if (spring.learn_gamma) p[1] = p[1] * scale + (scale > 1 ? 0.1 * (scale - 1) : 0);  // a start off gamma = 0 too
    starts.push_back(p);
  }
  // The profile objective has other minima (a different number of swings between keys): the lowest points
  // of a scan over the learned parameters start searches too, so the answer is the global minimum, not
  // the one nearest the given start.
  if (options.scan) {
    Kkt kkt(keys, gr, spring.learn_anchor);
    std::vector<std::pair<double, Eigen::Vector2d>> scan;
    for (int i = 0; i < (spring.learn_omega ? options.scan_points : 1); ++i)
      for (double gamma : spring.learn_gamma ? std::vector<double>{0.0, 1.0, 4.0} : std::vector<double>{spring.gamma}) {
        const Eigen::Vector2d p(spring.learn_omega ? 0.1 * std::pow(1e5, i / (options.scan_points - 1.0)) : spring.omega2, gamma);
        Optimum o;
        if (kkt.solve(with(spring, p), o)) scan.emplace_back(o.objective, p);
        solves += o.solves;
      }
    std::sort(scan.begin(), scan.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    for (std::size_t i = 0; i < std::min<std::size_t>(3, scan.size()); ++i) starts.push_back(scan[i].second);
  }
  for (Eigen::Vector2d p : starts) {
    p = search(keys, spring, gr, p, options, solves);
    Optimum o;
    solve_fixed(keys, with(spring, p), gr, o);
    ++solves;
    if (o.valid && o.objective < best_v) best_v = o.objective, best = p;
  }
  if (best_v == HUGE_VAL) return Optimum{};
  // Each grid's minimum from the coarser one's; omega2 and gamma extrapolated like the curve.
  Eigen::Vector2d p[3];
  for (int r = 0; r < 3; ++r) p[r] = search(keys, spring, make_grid(keys, options, 1 << r), r == 0 ? best : p[r - 1], options, solves);
  OracleSpring r = spring;
  r.omega2 = extrapolate(p[0][0], p[1][0], p[2][0]);
  r.gamma = std::max(0.0, extrapolate(p[0][1], p[1][1], p[2][1]));
  // A minimum at the bound omega2 = 0 (the least-bending limit) stays there.
  r.omega2 = std::max(0.0, r.omega2);
  Optimum out = spring_curve(keys, r, options);
  out.solves += solves;
  return out;
}

Optimum spring_curve_at(const std::vector<UnitKey>& keys, const OracleSpring& spring, const Optimum& optimum, const OracleOptions& options) {
  OracleSpring at = spring;
  at.omega2 = optimum.omega2, at.gamma = optimum.gamma, at.anchor = optimum.anchor;
  at.learn_omega = at.learn_gamma = at.learn_anchor = false;
  return spring_curve(keys, at, options);
}

}  // namespace pinnbake::fit
