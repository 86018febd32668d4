#include "fit/oracle.h"

#include <Eigen/Sparse>
#include <Eigen/SparseLU>
#include <algorithm>
#include <cmath>
#include <functional>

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

// The optimal curve at fixed omega2, gamma on grid g; J and the solution into out.
bool solve_fixed(const std::vector<UnitKey>& keys, const OracleSpring& sp, const Grid& g, Optimum& out) {
  const int n = static_cast<int>(g.tau.size());
  const int unknowns = n + (sp.learn_anchor ? 1 : 0);
  // Residual rows: A x - b per axis (b differs by axis only in gravity: b = sqrt(w) g_axis).
  Triplets A;
  std::vector<double> row_weight;  // sqrt(w) per row
  int rows = 0;
  for (const Stretch& st : g.stretches)
    for (int local = 0; local <= st.cells; ++local) {
      const double w = (local == 0 || local == st.cells ? 0.5 : 1.0) * st.h, sw = std::sqrt(w);
      const Stencil s = stencil(st, local);
      const int i = st.first + local;
      for (std::size_t j = 0; j < s.at.size(); ++j) {
        double c = s.d2[j] + sp.gamma * s.d1[j];
        if (s.at[j] == 0) c += sp.omega2;
        if (c != 0) A.emplace_back(rows, i + s.at[j], sw * c);
      }
      if (sp.learn_anchor) A.emplace_back(rows, n, -sw * sp.omega2);
      row_weight.push_back(sw);
      ++rows;
    }
  // Constraints C x = d (per axis right-hand sides).
  Triplets C;
  std::vector<Eigen::Vector3d> d;
  auto derivative_row = [&](const Stretch& st, int local, double sign) {
    const Stencil s = stencil(st, local);
    for (std::size_t j = 0; j < s.at.size(); ++j)
      if (s.d1[j] != 0) C.emplace_back(static_cast<int>(d.size()), st.first + local + s.at[j], sign * s.d1[j]);
  };
  bool any_position = false;
  for (const UnitKey& k : keys) {
    if (!k.has_position) continue;
    C.emplace_back(static_cast<int>(d.size()), node_of(g, k.tau), 1.0);
    d.push_back(k.y);
    any_position = true;
  }
  // Without a position key and with a learned anchor every level is as good as any other.
  if (!any_position && sp.learn_anchor) return false;
  const int S = static_cast<int>(g.stretches.size());
  for (int b = 0; b <= S; ++b) {
    const int node = b == 0 ? 0 : g.stretches[static_cast<std::size_t>(b - 1)].first + g.stretches[static_cast<std::size_t>(b - 1)].cells;
    const UnitKey* vk = nullptr;
    for (const UnitKey& k : keys)
      if (k.has_velocity && node_of(g, k.tau) == node) vk = &k;
    if (vk) {
      if (b > 0) {
        derivative_row(g.stretches[static_cast<std::size_t>(b - 1)], g.stretches[static_cast<std::size_t>(b - 1)].cells, 1);
        d.push_back(vk->v);
      }
      if (b < S) {
        derivative_row(g.stretches[static_cast<std::size_t>(b)], 0, 1);
        d.push_back(vk->v);
      }
    } else if (b > 0 && b < S) {  // f' continuous across the breakpoint
      derivative_row(g.stretches[static_cast<std::size_t>(b - 1)], g.stretches[static_cast<std::size_t>(b - 1)].cells, 1);
      derivative_row(g.stretches[static_cast<std::size_t>(b)], 0, -1);
      d.push_back(Eigen::Vector3d::Zero());
    }
  }
  const int m = static_cast<int>(d.size());
  // The augmented system [I A 0; A' 0 C'; 0 C 0] [s; x; mu] = [b; 0; d], s = b - A x the residual.
  const int N = rows + unknowns + m;
  Triplets K;
  K.reserve(rows + 2 * A.size() + 2 * C.size());
  for (int r = 0; r < rows; ++r) K.emplace_back(r, r, 1.0);
  for (const auto& t : A) {
    K.emplace_back(t.row(), rows + t.col(), t.value());
    K.emplace_back(rows + t.col(), t.row(), t.value());
  }
  for (const auto& t : C) {
    K.emplace_back(rows + unknowns + t.row(), rows + t.col(), t.value());
    K.emplace_back(rows + t.col(), rows + unknowns + t.row(), t.value());
  }
  Eigen::SparseMatrix<double> M(N, N);
  M.setFromTriplets(K.begin(), K.end());
  Eigen::SparseLU<Eigen::SparseMatrix<double>> lu;
  lu.compute(M);
  ++out.solves;
  if (lu.info() != Eigen::Success) return false;
  Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(N, 3);
  // r = f'' + gamma f' + omega2 (f - a) - g: the given anchor's term moves to the right-hand side.
  const Eigen::Vector3d c = sp.gravity + (sp.learn_anchor ? Eigen::Vector3d::Zero() : Eigen::Vector3d(sp.omega2 * sp.anchor));
  for (int r = 0; r < rows; ++r) rhs.row(r) = row_weight[static_cast<std::size_t>(r)] * c.transpose();
  for (int k = 0; k < m; ++k) rhs.row(rows + unknowns + k) = d[static_cast<std::size_t>(k)].transpose();
  const Eigen::MatrixXd sol = lu.solve(rhs);
  if (lu.info() != Eigen::Success || !sol.allFinite()) return false;
  out.tau = g.tau;
  out.y = sol.middleRows(rows, n).transpose();
  out.anchor = sp.learn_anchor ? Eigen::Vector3d(sol.row(rows + n).transpose()) : sp.anchor;
  out.omega2 = sp.omega2;
  out.gamma = sp.gamma;
  out.objective = sol.topRows(rows).squaredNorm();
  out.valid = true;
  return true;
}

// Nelder-Mead over p (dimension 1 or 2) from p0 with initial steps; returns the best point's value.
double nelder_mead(const std::function<double(const Eigen::VectorXd&)>& f, Eigen::VectorXd& p, const Eigen::VectorXd& step,
                   double tol, int max_evaluations) {
  const int D = static_cast<int>(p.size());
  std::vector<Eigen::VectorXd> x(static_cast<std::size_t>(D + 1), p);
  std::vector<double> v(static_cast<std::size_t>(D + 1));
  for (int i = 0; i < D; ++i) x[static_cast<std::size_t>(i + 1)][i] += step[i];
  int evals = 0;
  for (std::size_t i = 0; i < x.size(); ++i, ++evals) v[i] = f(x[i]);
  std::vector<int> order(static_cast<std::size_t>(D + 1));
  while (evals < max_evaluations) {
    for (int i = 0; i <= D; ++i) order[static_cast<std::size_t>(i)] = i;
    std::sort(order.begin(), order.end(), [&](int a, int b) { return v[static_cast<std::size_t>(a)] < v[static_cast<std::size_t>(b)]; });
    const auto best = static_cast<std::size_t>(order.front()), worst = static_cast<std::size_t>(order.back());
    const auto second = static_cast<std::size_t>(order[static_cast<std::size_t>(D - 1)]);
    double size = 0;
    for (int i = 0; i <= D; ++i) size = std::max(size, (x[static_cast<std::size_t>(i)] - x[best]).cwiseAbs().maxCoeff());
    if (v[worst] - v[best] <= tol * std::abs(v[best]) + 1e-300 && size < 1e-7) break;
    if (size < 1e-11) break;
    Eigen::VectorXd centroid = Eigen::VectorXd::Zero(D);
    for (int i = 0; i <= D; ++i)
      if (static_cast<std::size_t>(i) != worst) centroid += x[static_cast<std::size_t>(i)] / D;
    const Eigen::VectorXd xr = centroid + (centroid - x[worst]);
    const double vr = f(xr);
    ++evals;
    if (vr < v[best]) {
      const Eigen::VectorXd xe = centroid + 2 * (centroid - x[worst]);
      const double ve = f(xe);
      ++evals;
      if (ve < vr) x[worst] = xe, v[worst] = ve;
      else x[worst] = xr, v[worst] = vr;
    } else if (vr < v[second]) {
      x[worst] = xr, v[worst] = vr;
    } else {
      const Eigen::VectorXd xc = vr < v[worst] ? Eigen::VectorXd(centroid + 0.5 * (xr - centroid)) : Eigen::VectorXd(centroid + 0.5 * (x[worst] - centroid));
      const double vc = f(xc);
      ++evals;
      if (vc < std::min(vr, v[worst])) {
        x[worst] = xc, v[worst] = vc;
      } else {
        for (int i = 0; i <= D; ++i) {
          const auto ii = static_cast<std::size_t>(i);
          if (ii == best) continue;
          x[ii] = x[best] + 0.5 * (x[ii] - x[best]);
          v[ii] = f(x[ii]);
          ++evals;
        }
      }
    }
  }
  const auto best = static_cast<std::size_t>(std::min_element(v.begin(), v.end()) - v.begin());
  p = x[best];
  return v[best];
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

// Richardson extrapolation of the grid's first-order error: 2 y(2N) - y(N) at the coarse grid's nodes (which
// the fine grid holds as every other node of each stretch), and the same for the objective and parameters.
Optimum richardson(const Optimum& coarse, const Optimum& fine) {
  Optimum out = coarse;
  if (!coarse.valid || !fine.valid) {
    out.valid = false;
    return out;
  }
  std::size_t f = 0;
  for (std::size_t i = 0; i < coarse.tau.size(); ++i) {
    while (f + 1 < fine.tau.size() && fine.tau[f] < coarse.tau[i] - 1e-13) ++f;
    out.y.col(static_cast<Eigen::Index>(i)) = 2 * fine.y.col(static_cast<Eigen::Index>(f)) - coarse.y.col(static_cast<Eigen::Index>(i));
  }
  out.objective = 2 * fine.objective - coarse.objective;
  out.anchor = 2 * fine.anchor - coarse.anchor;
  out.solves = coarse.solves + fine.solves;
  return out;
}

}  // namespace

Optimum spring_curve(const std::vector<UnitKey>& keys, const OracleSpring& spring, const OracleOptions& options) {
  Optimum coarse, fine;
  if (!solve_fixed(keys, spring, make_grid(keys, options), coarse)) coarse.valid = false;
  if (!solve_fixed(keys, spring, make_grid(keys, options, 2), fine)) fine.valid = false;
  return richardson(coarse, fine);
}

namespace {

// The profile objective's minimiser on one grid, from p (log omega2, sqrt gamma as learned).
Eigen::VectorXd search(const std::vector<UnitKey>& keys, const OracleSpring& spring, const Grid& g, Eigen::VectorXd p,
                       const Eigen::VectorXd& step, const OracleOptions& options, int& solves) {
  auto J = [&](const Eigen::VectorXd& q) {
    OracleSpring s = spring;
    int i = 0;
    if (spring.learn_omega) s.omega2 = std::exp(q[i++]);
    if (spring.learn_gamma) s.gamma = q[i] * q[i];
    Optimum o;
    const bool ok = solve_fixed(keys, s, g, o);
    solves += o.solves;
    return ok ? o.objective : HUGE_VAL;
  };
  nelder_mead(J, p, step, options.tolerance, options.max_evaluations);
  // A restart from the point found: Nelder-Mead's simplex can collapse before the minimum.
  nelder_mead(J, p, step * 0.02, options.tolerance, options.max_evaluations);
  return p;
}

OracleSpring with(const OracleSpring& spring, const Eigen::VectorXd& p) {
  OracleSpring s = spring;
  int i = 0;
  if (spring.learn_omega) s.omega2 = std::exp(p[i++]);
  if (spring.learn_gamma) s.gamma = p[i] * p[i];
  return s;
}

}  // namespace

Optimum spring_optimum(const std::vector<UnitKey>& keys, const OracleSpring& spring, const OracleOptions& options) {
  if (!spring.learn_omega && !spring.learn_gamma) return spring_curve(keys, spring, options);
  const int D = (spring.learn_omega ? 1 : 0) + (spring.learn_gamma ? 1 : 0);
  Eigen::VectorXd step(D);
  int i = 0;
  if (spring.learn_omega) step[i++] = 0.3;
  if (spring.learn_gamma) step[i] = std::max(0.3, 0.3 * std::sqrt(spring.gamma));
  int solves = 0;
  // The basin on a coarse grid from the given start and two multiples of it, then each grid of the
  // extrapolation from there; the parameters are extrapolated like the curve.
  OracleOptions rough = options;
  rough.cells = std::max(64, options.cells / 8);
  const Grid gr = make_grid(keys, rough);
  Eigen::VectorXd best;
  double best_v = HUGE_VAL;
  for (double scale : {1.0, 0.5, 2.0}) {
    Eigen::VectorXd p(D);
    int j = 0;
    if (spring.learn_omega) p[j++] = std::log(std::max(spring.omega2, 1e-6) * scale);
    if (spring.learn_gamma) p[j] = std::sqrt(std::max(spring.gamma, 0.0)) * scale;
    p = search(keys, spring, gr, p, step, options, solves);
    Optimum o;
    solve_fixed(keys, with(spring, p), gr, o);
    if (o.valid && o.objective < best_v) best_v = o.objective, best = p;
  }
  if (best.size() == 0) return Optimum{};
  const Eigen::VectorXd pc = search(keys, spring, make_grid(keys, options), best, step * 0.1, options, solves);
  const Eigen::VectorXd pf = search(keys, spring, make_grid(keys, options, 2), pc, step * 0.02, options, solves);
  // Extrapolated in omega2 and gamma themselves (the grid's error is first order in those).
  const OracleSpring c = with(spring, pc), f = with(spring, pf);
  OracleSpring r = spring;
  r.omega2 = 2 * f.omega2 - c.omega2;
  r.gamma = std::max(0.0, 2 * f.gamma - c.gamma);
  Optimum out = spring_curve(keys, r, options);
  out.solves += solves;
  return out;
}

}  // namespace pinnbake::fit
