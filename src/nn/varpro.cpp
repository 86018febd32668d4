// GCC 12's AVX-512 intrinsics trip -Wmaybe-uninitialized (see nn/optim.cpp); before the first Eigen include.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"

#include "nn/varpro.h"

#include <Eigen/Cholesky>
#include <Eigen/QR>
#include <algorithm>
#include <cmath>

namespace pinnbake::nn {

namespace {

constexpr double kMinColumn = 1e-8;
constexpr Eigen::Index kPanel = 8;  // columns of A^T per panel when forming it from the affine form
// A predicted reduction below this of |Y|^2 is round-off, whatever the loss (exact data: the loss -> 0).
constexpr double kRoundOff = 1e-28;
// A reduction below this of L + |Y|^2 is one the loss's own evaluation cannot resolve (a sum of squares of
// a few hundred residuals, each the difference of A W and Y, which cancel): where no step down the model
// realises a predicted reduction that small, the fit is at its optimum to round-off, not stuck. Where the
// loss is nearly all of |Y|^2 (gravity's forcing, which no curve through the keys meets) the tolerance's
// share of the loss lies below that resolution.
constexpr double kEvaluationFloor = 1e-12;
// The structured secant term is left out of a step's model where it outweighs J^T J along the last step
// by more than this (VarproOptions::secant).
constexpr double kSecantDominance = 10;

// The linear part solved at one theta, with the factorisation Kaufman's Jacobian projects with: the QR of
// the scaled A with the ridge's rows, or (gram) the Cholesky factor of their normal matrix.
struct Point {
  Eigen::VectorXd theta;
  Eigen::MatrixXd A, As, Y, W, R;  // As: A column-scaled, with the ridge's rows (QR only)
  Eigen::VectorXd scale;  // column scaling of A
  Eigen::HouseholderQR<Eigen::MatrixXd> qr;
  bool gram = false;
  Eigen::VectorXd coef, rho, norms;  // gram: the affine coefficients; the ridge's diagonal in the scaled variables; A's column norms
  Eigen::MatrixXd At, G, B, Ws;  // gram: A^T (p x m), the scaled normal matrix (lower triangle), scratch, the scaled weights
  Eigen::LLT<Eigen::MatrixXd> llt;
  double L = 0;
};

// B_s^T of the affine form (p x m).
auto part(const Separable& sep, int s) {
  const Eigen::Index m = sep.basis.cols() / sep.terms;
  return sep.basis.middleCols(s * m, m);
}

// The affine form's Gram blocks B_s^T B_t: block[s][s], and block[s][t] + its transpose for s < t.
struct Gram {
  int S = 0;
  Eigen::Index m = 0;
  std::vector<std::vector<Eigen::MatrixXd>> block;
  explicit Gram(const Separable& sep) : S(sep.terms) {
    if (S <= 0) return;
    m = sep.basis.cols() / S;
    block.assign(static_cast<std::size_t>(S), std::vector<Eigen::MatrixXd>(static_cast<std::size_t>(S)));
    for (int s = 0; s < S; ++s)
      for (int t = s; t < S; ++t) {
        Eigen::MatrixXd& b = block[static_cast<std::size_t>(s)][static_cast<std::size_t>(t)];
        b.noalias() = part(sep, s) * part(sep, t).transpose();
        if (s != t) b += b.transpose().eval();
      }
  }
};

// A^T at theta from the affine form (coef and Y into `at`).
bool affine(const Separable& p, const Eigen::VectorXd& theta, Point& at) {
  if (!p.affine(theta, at.coef, at.Y) || at.coef.size() != p.terms || !at.coef.allFinite() || !at.Y.allFinite() ||
      at.Y.rows() != p.basis.cols() / p.terms)
    return false;
  // By column panels, so a panel of A^T stays in L1 across the terms (each element's operations as in
  // whole-matrix passes, so the same bits).
  const Eigen::Index m = p.basis.cols() / p.terms, rows = p.basis.rows();
  at.At.resize(rows, m);
  for (Eigen::Index j = 0; j < m; j += kPanel) {
    const Eigen::Index w = std::min(kPanel, m - j);
    auto panel = at.At.middleCols(j, w);
    panel = at.coef[0] * part(p, 0).middleCols(j, w);
    for (int s = 1; s < p.terms; ++s) panel += at.coef[s] * part(p, s).middleCols(j, w);
  }
  return true;
}

// The linear part at theta by the normal equations of the scaled A with the ridge's rows (the objective of
// evaluate's QR), from the Gram blocks; with `refine`, one refinement step on the explicit residual (the
// loss without it is as good for ranking starts, and the step is a third of the work). False where the
// normal matrix is not positive definite in floating point (the caller then takes the QR).
bool evaluate_gram(const Separable& p, const Gram& gram, const Eigen::VectorXd& theta, double ridge, Point& at, bool refine = true) {
  at.theta = theta;
  at.gram = true;
  if (!affine(p, theta, at)) return false;
  const int S = gram.S;
  // Only the lower triangle: the Cholesky factorisation reads no other part of G. Column by column, each
  // element's operations those of whole-matrix passes (the same bits), the column in L1 across the terms.
  const Eigen::Index cols = p.basis.rows();
  if (at.G.rows() != cols || at.G.cols() != cols) at.G.setZero(cols, cols);  // the upper triangle stays 0
  for (Eigen::Index j = 0; j < cols; ++j) {
    auto g = at.G.col(j).tail(cols - j);
    g = (at.coef[0] * at.coef[0]) * gram.block[0][0].col(j).tail(cols - j);
    for (int s = 0; s < S; ++s)
      for (int t = s; t < S; ++t)
        if (s || t) g += (at.coef[s] * at.coef[t]) * gram.block[static_cast<std::size_t>(s)][static_cast<std::size_t>(t)].col(j).tail(cols - j);
  }
  at.norms = at.G.diagonal().cwiseMax(0).cwiseSqrt();
  const Eigen::VectorXd& norms = at.norms;
  const double largest = norms.size() ? norms.maxCoeff() : 0;
  at.scale.resize(norms.size());
  for (Eigen::Index i = 0; i < norms.size(); ++i) at.scale[i] = largest > 0 ? 1 / std::max(norms[i], kMinColumn * largest) : 1;
  at.rho = ridge * largest * at.scale;
  for (Eigen::Index j = 0; j < cols; ++j) {
    auto g = at.G.col(j).tail(cols - j).array();
    g = (at.scale.tail(cols - j).array() * g) * at.scale[j];
  }
  at.G.diagonal() += at.rho.cwiseAbs2();
  at.llt.compute(at.G);
  if (at.llt.info() != Eigen::Success) return false;
  // Ws = (S A^T A S + rho^2)^-1 S A^T Y, then once more on the explicit residual's gradient. The products
  // a right-hand side at a time: for the few of them (the outputs) Eigen's matrix-vector kernel is
  // faster than its packed matrix product.
  at.B.resize(at.At.rows(), at.Y.cols());
  for (Eigen::Index o = 0; o < at.Y.cols(); ++o) at.B.col(o).noalias() = at.At * at.Y.col(o);
  at.Ws = at.scale.asDiagonal() * at.B;
  at.llt.solveInPlace(at.Ws);
  const Eigen::Index m = at.At.cols();
  at.R.resize(m + (ridge > 0 ? cols : 0), at.Y.cols());
  for (int pass = 0; pass < 2; ++pass) {
    at.W = at.scale.asDiagonal() * at.Ws;
    for (Eigen::Index o = 0; o < at.W.cols(); ++o) at.R.col(o).head(m).noalias() = at.At.transpose() * at.W.col(o);
    at.R.topRows(m) -= at.Y;
    if (pass == 1 || !refine) break;
    for (Eigen::Index o = 0; o < at.W.cols(); ++o) at.B.col(o).noalias() = at.At * at.R.col(o).head(m);
    at.B = at.scale.asDiagonal() * at.B;
    at.B += at.rho.cwiseAbs2().asDiagonal() * at.Ws;
    at.llt.solveInPlace(at.B);
    at.Ws -= at.B;
  }
  if (ridge > 0) at.R.bottomRows(cols) = at.rho.asDiagonal() * at.Ws;
  at.L = at.R.squaredNorm();
  return at.W.allFinite() && std::isfinite(at.L);
}

bool evaluate(const Separable& p, const Eigen::VectorXd& theta, double ridge, Point& at) {
  at.theta = theta;
  at.gram = false;
  if (p.terms > 0) {
    if (!affine(p, theta, at)) return false;
    at.A = at.At.transpose();
  } else if (!p.linear(theta, at.A, at.Y)) {
    return false;
  }
  if (!at.A.allFinite() || !at.Y.allFinite() || at.A.rows() != at.Y.rows()) return false;
  // Unit columns: the ridge then weighs the basis, not its units.
  // A column that A maps to (nearly) nothing keeps the scale of kMinColumn of the largest column.
  at.scale = at.A.colwise().norm().transpose();
  const double largest = at.scale.size() ? at.scale.maxCoeff() : 0;
  for (Eigen::Index i = 0; i < at.scale.size(); ++i) at.scale[i] = largest > 0 ? 1 / std::max(at.scale[i], kMinColumn * largest) : 1;
  // A ridge on the weights (rows under A, zeros under Y): a basis that holds near-null directions of A
  // (combinations of features that A maps to ~0) would otherwise solve them with huge cancelling weights,
  // which the curve's evaluation elsewhere cannot reproduce.
  const Eigen::Index m = at.A.rows(), cols = at.A.cols(), R = at.Y.cols();
  Eigen::MatrixXd& As = at.As;
  As.resize(m + (ridge > 0 ? cols : 0), cols);
  As.topRows(m) = at.A * at.scale.asDiagonal();
  Eigen::MatrixXd Ys = Eigen::MatrixXd::Zero(As.rows(), R);
  Ys.topRows(m) = at.Y;
  // The ridge weighs the unscaled weights (ridge x the largest column of A): in the scaled variables
  // ridge largest S.
  if (ridge > 0) As.bottomRows(cols) = (ridge * largest * at.scale).asDiagonal();
  at.qr.compute(As);
  const Eigen::MatrixXd Ws = at.qr.solve(Ys);
  at.W = at.scale.asDiagonal() * Ws;
  at.R.noalias() = As * Ws;
  at.R -= Ys;
  at.L = at.R.squaredNorm();
  return at.W.allFinite() && std::isfinite(at.L);
}

// Kaufman's Jacobian P_perp dr/dtheta|_W at `at`, (M R) x q (M: A's rows and the ridge's). With As = Q R
// (thin), P_perp D = D - As X, X = R^-1 R^-T As^T D: two triangular solves instead of applying Q twice.
bool jacobian(const Separable& p, const Point& at, Eigen::MatrixXd& J) {
  Eigen::MatrixXd D;
  const Eigen::Index m = at.Y.rows(), R = at.Y.cols(), M = at.R.rows(), cols = at.W.rows();
  if (!p.derivative(at.theta, at.W, D) || D.rows() != m * R || D.cols() != p.q || !D.allFinite()) return false;
  // The ridge's rows (below A) do not depend on theta: D is zero there.
  Eigen::MatrixXd side(m, R * p.q);
  for (Eigen::Index r = 0; r < R; ++r) side.middleCols(r * p.q, p.q) = D.middleRows(r * m, m);
  Eigen::MatrixXd proj;
  if (at.gram) {
    // The same projection with As = [A S; diag(rho)] and As^T As = G = L L^T.
    // A column at a time, as evaluate_gram's products.
    Eigen::MatrixXd X(at.At.rows(), side.cols());
    for (Eigen::Index c = 0; c < side.cols(); ++c) X.col(c).noalias() = at.At * side.col(c);
    X = at.scale.asDiagonal() * X;
    at.llt.solveInPlace(X);
    proj.resize(M, side.cols());
    const Eigen::MatrixXd SX = at.scale.asDiagonal() * X;
    for (Eigen::Index c = 0; c < side.cols(); ++c) proj.col(c).head(m).noalias() = -(at.At.transpose() * SX.col(c));
    if (M > m) proj.bottomRows(M - m) = -(at.rho.asDiagonal() * X);
  } else {
    Eigen::MatrixXd X = at.As.topRows(m).transpose() * side;
    const auto Rt = at.qr.matrixQR().topRows(cols).template triangularView<Eigen::Upper>();
    Rt.transpose().solveInPlace(X);
    Rt.solveInPlace(X);
    proj = -(at.As * X);
  }
  proj.topRows(m) += side;
  J.resize(M * R, p.q);
  for (Eigen::Index r = 0; r < R; ++r) J.middleRows(r * M, M) = proj.middleCols(r * p.q, p.q);
  return true;
}

}  // namespace

bool solve_linear(const Separable& problem, const Eigen::VectorXd& theta, double ridge, Eigen::MatrixXd& W,
                  Eigen::MatrixXd* residual) {
  Point at;
  if (!evaluate(problem, theta, ridge, at)) return false;
  W = at.W;
  if (residual) *residual = at.R;
  return true;
}

VarproResult variable_projection(const Separable& p, Eigen::VectorXd& theta, const VarproOptions& o,
                                 const VarproCallback& callback) {
  VarproResult res;
  Point at, trial;
  const Gram gram(p);
  // The normal equations where the affine form allows, the QR where they fail (or without the form);
  // `rough`: without the normal equations' refinement step.
  auto eval = [&](const Eigen::VectorXd& th, Point& to, bool rough = false) {
    ++res.evaluations;
    return (p.terms > 0 && evaluate_gram(p, gram, th, o.ridge, to, !rough)) || evaluate(p, th, o.ridge, to);
  };
  // The start: theta or the start of o.starts with the least loss, ranked roughly, then evaluated in full.
  const Eigen::VectorXd* start = &theta;
  if (p.q > 0 && !o.starts.empty()) {
    if (!eval(theta, at, true)) {
      res.reason = StopReason::non_finite;
      return res;
    }
    for (std::size_t i = 0; i < o.starts.size(); ++i)
      if (o.starts[i].size() == p.q && eval(o.starts[i], trial, true) && trial.L < at.L) {
        std::swap(at, trial);
        start = &o.starts[i];
        res.start = static_cast<int>(i);
      }
  }
  if (!eval(*start, at)) {
    res.reason = StopReason::non_finite;
    return res;
  }
  auto finish = [&](StopReason why) {
    theta = at.theta;
    res.W = at.W;
    res.loss = at.L;
    res.reason = why;
    return res;
  };
  if (p.q == 0) return finish(StopReason::converged_gradient);
  double lambda = o.initial_damping, nu = 2;
  Eigen::MatrixXd J, J_last;
  // The second-order part of the projected loss's Hessian, sum_i r_i d2r_i, by a structured secant (see
  // the header): 0 until the first accepted step, used while it predicts the steps better than J^T J.
  Eigen::MatrixXd Sm = Eigen::MatrixXd::Zero(p.q, p.q);
  bool augmented = false;
  Eigen::VectorXd g_last, step_last;
  double pred_gn_last = 0, pred_aug_last = 0, actual_last = 0;
  while (res.iterations < o.max_iterations) {
    if (!jacobian(p, at, J)) return finish(StopReason::non_finite);
    const Eigen::Map<const Eigen::VectorXd> r(at.R.data(), at.R.size());
    const Eigen::VectorXd g = J.transpose() * r;
    const Eigen::MatrixXd JtJ = J.transpose() * J;
    if (o.secant && g_last.size() == p.q) {
      // Dennis, Gay and Welsch's update (NL2SOL): S s = y# with y# = (J - J_last)^T r, symmetric, the least
      // change in the metric of the gradient's change y, S first sized down where it overshoots y#.
      const Eigen::VectorXd y = g - g_last, ys = (J - J_last).transpose() * r;
      const double sy = step_last.dot(y), sSs = step_last.dot(Sm * step_last);
      if (sy > 0) {
        const double tau = sSs != 0 ? std::min(1.0, std::abs(step_last.dot(ys)) / std::abs(sSs)) : 1.0;
        Sm *= tau;
        const Eigen::VectorXd v = ys - Sm * step_last;
        Sm += (v * y.transpose() + y * v.transpose()) / sy - (step_last.dot(v) / (sy * sy)) * (y * y.transpose());
      }
      // The model that predicted the last step's reduction better makes the next step.
      // Not where the secant term outweighs J^T J by kSecantDominance along the step: a parameter whose
      // influence vanishes (the damping running into the softplus's flat tail, optimum at 0) has curvature
      // there that shortens the steps to constant ones in the parameter, where Gauss-Newton's long step
      // reaches the flat tail at once (gravity-27 of tools/corpus.h took three times the iterations).
      augmented = std::abs(actual_last - pred_aug_last) < std::abs(actual_last - pred_gn_last) &&
                  step_last.dot(Sm * step_last) <= kSecantDominance * step_last.dot(JtJ * step_last);
    }
    Eigen::MatrixXd H = augmented ? Eigen::MatrixXd(JtJ + Sm) : JtJ;
    Eigen::VectorXd d = JtJ.diagonal().cwiseSqrt();
    const double dmax = std::max(d.maxCoeff(), 1e-300);
    d = d.cwiseMax(1e-10 * dmax);
    // Converged when the residual is (numerically) orthogonal to every column of the Jacobian.
    if ((g.cwiseQuotient(d)).cwiseAbs().maxCoeff() <= o.gradient_tolerance * std::sqrt(at.L)) return finish(StopReason::converged_gradient);
    bool accepted = false;
    while (!accepted) {
      Eigen::MatrixXd Hd = H;
      Hd.diagonal() += lambda * d.cwiseProduct(d);
      const Eigen::LDLT<Eigen::MatrixXd> ldlt(Hd);
      if (augmented && (ldlt.info() != Eigen::Success || !ldlt.isPositive())) {
        // The secant term made the damped model indefinite (after a long step its update can): this
        // iteration is Gauss-Newton's, whose model is positive definite, at the same damping.
        augmented = false;
        H = JtJ;
        continue;
      }
      const Eigen::VectorXd step = -ldlt.solve(g);
      const double pred = -2 * g.dot(step) - step.dot(H * step);
      const bool ok = ldlt.info() == Eigen::Success && ldlt.isPositive() && step.allFinite() && eval(at.theta + step, trial);
      const double rho = ok && pred > 0 ? (at.L - trial.L) / pred : -1;
      if (ok && rho > 1e-4) {
        if (o.secant) {
          g_last = g;
          J_last = J;
          step_last = step;
          actual_last = at.L - trial.L;
          pred_gn_last = -2 * g.dot(step) - step.dot(JtJ * step);
          pred_aug_last = pred_gn_last - step.dot(Sm * step);
        }
        std::swap(at, trial);
        lambda *= std::max(1.0 / 3, 1 - std::pow(2 * rho - 1, 3));
        nu = 2;
        accepted = true;
        ++res.iterations;
        if (callback && !callback(res.iterations - 1, at.L, at.theta, at.W)) return finish(StopReason::callback);
        if (pred <= o.tolerance * at.L + kRoundOff * at.Y.squaredNorm()) return finish(StopReason::optimality);
      } else {
        // A step the model predicts to gain nothing measurable: at the optimum to round-off.
        if (ok && pred >= 0 && pred <= o.tolerance * at.L + kRoundOff * at.Y.squaredNorm()) return finish(StopReason::optimality);
        lambda *= nu;
        nu *= 2;
        if (lambda > o.max_damping)
          return finish(pred >= 0 && pred <= kEvaluationFloor * (at.L + at.Y.squaredNorm()) ? StopReason::optimality : StopReason::line_search);
      }
    }
  }
  return finish(StopReason::iterations);
}

}  // namespace pinnbake::nn
