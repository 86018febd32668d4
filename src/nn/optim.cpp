// GCC 12's AVX-512 intrinsics trip -Wmaybe-uninitialized on their own `__Y = __Y` idiom once Eigen's
// kernels are inlined (GCC bug 105593, fixed in 12.3); the pragma must precede the first Eigen include.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"

#include "nn/optim.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Cholesky>

namespace pinnbake::nn {

namespace {

// Strong-Wolfe constants (Nocedal & Wright, p. 142): sufficient decrease and curvature.
constexpr double kC1 = 1e-4;
constexpr double kC2 = 0.9;
// A curvature pair is kept only if s'y > kMinCurvature * y'y: the gamma = s'y/y'y scaling it feeds must not
// collapse to round-off (strong Wolfe gives s'y > 0 in exact arithmetic).
constexpr double kMinCurvature = std::numeric_limits<double>::epsilon();
// Interpolated trial steps keep this fraction of the bracket away from its ends (else bisect), so the
// bracket shrinks geometrically.
constexpr double kBracketMargin = 0.1;
// Extrapolation while the loss still falls: the next step lies this many previous increments ahead.
constexpr double kExtrapolateMin = 1.1;
constexpr double kExtrapolateMax = 4.0;
// A non-finite trial point halves the step back toward the last finite one.
constexpr double kBacktrack = 0.5;
// A bracket narrower than this many ulps of the step is exhausted.
constexpr double kMinBracket = 1e-14;

bool finite(double f, const Eigen::VectorXd& g) { return std::isfinite(f) && g.allFinite(); }
// Whether every entry is finite: x * 0 is 0 for finite x and NaN otherwise, and the sum vectorises where
// Eigen's allFinite (a comparison per entry) took ~15 % of a rope window's Gauss-Newton steps.
bool all_finite(const Eigen::MatrixXd& m) { return (m.array() * 0.0).sum() == 0; }

struct Trial {
  double a = 0, f = 0, d = 0;  // step, loss, directional derivative
  bool ok = true;              // finite loss and gradient
};

// Minimiser of the cubic through (a1, f1, d1), (a2, f2, d2) (N&W eq. 3.59); NaN if there is none.
double cubic_min(const Trial& p, const Trial& q) {
  const double d1 = p.d + q.d - 3 * (p.f - q.f) / (p.a - q.a);
  const double disc = d1 * d1 - p.d * q.d;
  if (!(disc >= 0)) return std::numeric_limits<double>::quiet_NaN();
  const double d2 = std::copysign(std::sqrt(disc), q.a - p.a);
  return q.a - (q.a - p.a) * (q.d + d2 - d1) / (q.d - p.d + 2 * d2);
}

// Minimiser of the quadratic through (a1, f1) with slope d1 and (a2, f2); NaN if it opens downward.
double quadratic_min(const Trial& p, const Trial& q) {
  const double h = q.a - p.a;
  const double curv = q.f - p.f - p.d * h;
  if (!(curv > 0)) return std::numeric_limits<double>::quiet_NaN();
  return p.a - p.d * h * h / (2 * curv);
}

enum class SearchStatus { wolfe, decrease_only, failed, non_finite };

// Strong-Wolfe line search (N&W algorithms 3.5 and 3.6) along d from (x, f0, dphi0 < 0). On success
// x_out/f_out/g_out hold the accepted point.
class LineSearch {
 public:
  LineSearch(const Objective& fun, const Eigen::VectorXd& x, double f0, const Eigen::VectorXd& d, double dphi0,
             int max_evals, int& evaluations)
      : fun_(fun), x_(x), f0_(f0), d_(d), dphi0_(dphi0), max_evals_(max_evals), evaluations_(evaluations),
        xt_(x.size()), gt_(x.size()) {}

  // Whether some trial point had a non-finite loss or gradient.
  bool saw_non_finite() const { return any_non_finite_; }

  SearchStatus run(double a0, Eigen::VectorXd& x_out, double& f_out, Eigen::VectorXd& g_out) {
    x_lo_ = &x_out;
    g_lo_ = &g_out;
    Trial prev{0, f0_, dphi0_, true};
    double a = a0;
    double a_bad = std::numeric_limits<double>::infinity();  // smallest step known to be non-finite
    while (used_ < max_evals_) {
      const Trial cur = eval(a);
      if (!cur.ok) {
        a_bad = a;
        a = prev.a + kBacktrack * (a - prev.a);
        if (a - prev.a <= kMinBracket * a) break;
        continue;
      }
      if (cur.f > f0_ + kC1 * cur.a * dphi0_ || (prev.a > 0 && cur.f >= prev.f)) return zoom(prev, cur, f_out);
      if (std::abs(cur.d) <= -kC2 * dphi0_) return accept(cur, f_out);
      keep_lo();
      if (cur.d >= 0) return zoom(cur, prev, f_out);
      const double lo = cur.a + kExtrapolateMin * (cur.a - prev.a), hi = cur.a + kExtrapolateMax * (cur.a - prev.a);
      double next = cubic_min(prev, cur);
      next = std::isfinite(next) ? std::clamp(next, lo, hi) : hi;
      if (next >= a_bad) next = cur.a + kBacktrack * (a_bad - cur.a);
      prev = cur;
      a = next;
    }
    return give_up(prev, f_out);
  }

 private:
  Trial eval(double a) {
    xt_ = x_ + a * d_;
    Trial t;
    t.a = a;
    t.f = fun_(xt_, gt_);
    ++evaluations_;
    ++used_;
    t.ok = finite(t.f, gt_);
    if (t.ok) {
      t.d = gt_.dot(d_);
      any_finite_ = true;
    } else {
      any_non_finite_ = true;
    }
    return t;
  }

  // The last evaluated point becomes the best point of the bracket. Every Trial that becomes the bracket's
  // low end with a > 0 is kept here first, so lo.a > 0 says x_lo_/g_lo_ hold lo.
  void keep_lo() {
    x_lo_->swap(xt_);
    g_lo_->swap(gt_);
  }

  SearchStatus accept(const Trial& t, double& f_out) {
    keep_lo();
    f_out = t.f;
    return SearchStatus::wolfe;
  }

  SearchStatus give_up(const Trial& lo, double& f_out) {
    if (lo.a > 0) {
      f_out = lo.f;
      return SearchStatus::decrease_only;
    }
    return any_finite_ ? SearchStatus::failed : SearchStatus::non_finite;
  }

  // lo: lowest point so far satisfying sufficient decrease (its x/g are in x_lo_/g_lo_ when lo.a > 0);
  // hi: the other end of a bracket holding a strong-Wolfe step.
  SearchStatus zoom(Trial lo, Trial hi, double& f_out) {
    while (used_ < max_evals_) {
      const double left = std::min(lo.a, hi.a), right = std::max(lo.a, hi.a), width = right - left;
      if (width <= kMinBracket * right) break;
      double a = std::numeric_limits<double>::quiet_NaN();
      if (hi.ok) {
        a = cubic_min(lo, hi);
        if (!(a >= left + kBracketMargin * width && a <= right - kBracketMargin * width)) a = quadratic_min(lo, hi);
      }
      if (!(a >= left + kBracketMargin * width && a <= right - kBracketMargin * width)) a = 0.5 * (left + right);
      const Trial t = eval(a);
      if (!t.ok || t.f > f0_ + kC1 * t.a * dphi0_ || t.f >= lo.f) {
        hi = t;
        continue;
      }
      if (std::abs(t.d) <= -kC2 * dphi0_) return accept(t, f_out);
      if (t.d * (hi.a - lo.a) >= 0) hi = lo;
      lo = t;
      keep_lo();
    }
    return give_up(lo, f_out);
  }

  const Objective& fun_;
  const Eigen::VectorXd& x_;
  const double f0_;
  const Eigen::VectorXd& d_;
  const double dphi0_;
  const int max_evals_;
  int& evaluations_;
  int used_ = 0;
  bool any_finite_ = false;
  bool any_non_finite_ = false;
  Eigen::VectorXd xt_, gt_;
  Eigen::VectorXd* x_lo_ = nullptr;
  Eigen::VectorXd* g_lo_ = nullptr;
};

}  // namespace

const char* to_string(StopReason r) {
  switch (r) {
    case StopReason::iterations: return "iterations";
    case StopReason::plateau: return "plateau";
    case StopReason::optimality: return "optimality";
    case StopReason::converged_gradient: return "converged_gradient";
    case StopReason::line_search: return "line_search";
    case StopReason::non_finite: return "non_finite";
    case StopReason::callback: return "callback";
  }
  return "unknown";
}

OptimResult adam(const Objective& f, Eigen::VectorXd& x, const AdamOptions& o, const IterationCallback& callback) {
  OptimResult r;
  const Eigen::Index n = x.size();
  Eigen::VectorXd g(n), m = Eigen::VectorXd::Zero(n), v = Eigen::VectorXd::Zero(n), best = x;
  double best_loss = std::numeric_limits<double>::infinity();
  bool have_best = false;
  double b1t = 1, b2t = 1;  // beta^t for the bias corrections
  auto fail_non_finite = [&](double loss) {
    if (have_best) x = best;
    r.loss = have_best ? best_loss : loss;
    r.reason = StopReason::non_finite;
    return r;
  };
  for (int it = 0; it < o.iterations; ++it) {
    const double loss = f(x, g);
    ++r.evaluations;
    if (!finite(loss, g)) return fail_non_finite(loss);
    if (loss < best_loss) {
      best_loss = loss;
      best = x;
      have_best = true;
    }
    b1t *= o.beta1;
    b2t *= o.beta2;
    m = o.beta1 * m + (1 - o.beta1) * g;
    v = o.beta2 * v + (1 - o.beta2) * g.cwiseAbs2();
    x.array() -= o.learning_rate * (m.array() / (1 - b1t)) / ((v.array() / (1 - b2t)).sqrt() + o.epsilon);
    r.iterations = it + 1;
    r.loss = loss;
    if (callback && !callback(it, loss)) {
      r.reason = StopReason::callback;
      break;
    }
  }
  // One more evaluation so the reported loss is that of the returned x.
  const double loss = f(x, g);
  ++r.evaluations;
  if (!finite(loss, g)) return fail_non_finite(loss);
  r.loss = loss;
  return r;
}

OptimResult lbfgs(const Objective& fun, Eigen::VectorXd& x, const LbfgsOptions& o, const IterationCallback& callback) {
  OptimResult r;
  const Eigen::Index n = x.size();
  Eigen::VectorXd g(n);
  double f = fun(x, g);
  r.evaluations = 1;
  r.loss = f;
  if (!finite(f, g)) {
    r.reason = StopReason::non_finite;
    return r;
  }
  if (g.lpNorm<Eigen::Infinity>() <= o.gradient_tolerance) {
    r.reason = StopReason::converged_gradient;
    return r;
  }

  const int m = std::max(1, o.history);
  Eigen::MatrixXd S(n, m), Y(n, m);
  std::vector<double> rho(m), alpha(m);
  int count = 0, newest = -1;  // stored pairs; column of the newest
  Eigen::VectorXd d(n), x_new(n), g_new(n), s_new(n), y_new(n);
  int quiet = 0;
  r.reason = StopReason::iterations;
  // The last line search was cut short by non-finite trials (no strong-Wolfe step): the iterates are
  // pressed against a region where the objective is not finite, so a stop that follows is that failure
  // and not convergence.
  bool blocked = false;

  for (int k = 0; k < o.max_iterations; ++k) {
    SearchStatus status = SearchStatus::failed;
    double f_new = f;
    for (bool retried = false;; retried = true) {
      double a0 = 1;
      double dphi0 = 0;  // not a descent slope: no history means steepest descent below
      if (count > 0) {
        // Two-loop recursion, H0 = gamma I with gamma = s'y / y'y of the newest pair.
        d = g;
        for (int j = 0, c = newest; j < count; ++j, c = (c + m - 1) % m) {
          alpha[c] = rho[c] * S.col(c).dot(d);
          d -= alpha[c] * Y.col(c);
        }
        d *= S.col(newest).dot(Y.col(newest)) / Y.col(newest).squaredNorm();
        for (int j = 0, c = (newest + m - count + 1) % m; j < count; ++j, c = (c + 1) % m) {
          const double beta = rho[c] * Y.col(c).dot(d);
          d += (alpha[c] - beta) * S.col(c);
        }
        d = -d;
        dphi0 = g.dot(d);
      }
      if (!(dphi0 < 0)) {  // no history, or round-off in it: start over from steepest descent
        count = 0;
        d = -g;
        dphi0 = -g.squaredNorm();
        a0 = 1 / g.norm();
      }
      LineSearch ls(fun, x, f, d, dphi0, o.max_line_search_evaluations, r.evaluations);
      status = ls.run(a0, x_new, f_new, g_new);
      blocked = status != SearchStatus::wolfe && ls.saw_non_finite();
      if (status == SearchStatus::wolfe || status == SearchStatus::decrease_only) break;
      if (count == 0 || retried) break;
      count = 0;  // a stale history can point nowhere useful: retry once along -g
    }
    if (status == SearchStatus::failed || status == SearchStatus::non_finite) {
      r.reason = StopReason::line_search;
      break;  // x is still the best finite point
    }

    // The pair is tested before it is stored: with a full history its column holds the oldest kept pair,
    // which a rejected pair must not overwrite.
    s_new = x_new - x;
    y_new = g_new - g;
    const double sy = s_new.dot(y_new);
    if (sy > kMinCurvature * y_new.squaredNorm()) {
      newest = (newest + 1) % m;
      S.col(newest) = s_new;
      Y.col(newest) = y_new;
      rho[newest] = 1 / sy;
      count = std::min(count + 1, m);
    }
    const double f_old = f;
    x.swap(x_new);
    g.swap(g_new);
    f = f_new;
    r.iterations = k + 1;
    r.loss = f;

    if (callback && !callback(k, f)) {
      r.reason = StopReason::callback;
      break;
    }
    if (g.lpNorm<Eigen::Infinity>() <= o.gradient_tolerance) {
      r.reason = StopReason::converged_gradient;
      break;
    }
    quiet = std::abs(f_old - f) <= o.relative_tolerance * std::max({std::abs(f_old), std::abs(f), 1e-300}) ? quiet + 1
                                                                                                           : 0;
    if (quiet >= o.patience) {
      r.reason = StopReason::plateau;
      break;
    }
  }
  if (blocked && r.reason != StopReason::callback && r.reason != StopReason::converged_gradient)
    r.reason = StopReason::non_finite;
  return r;
}

namespace {

// The block-Jacobi preconditioner of J^T J (LmOptions::blocks): per block the Cholesky factor of its
// diagonal block, with a ridge of kPreconditionRidge of the block's largest diagonal entry, so a block no
// residual sees (a hidden layer behind a zero output layer) stays invertible and its directions get no
// weight in the trust region's norm.
constexpr double kPreconditionRidge = 1e-10;
// Trust-region constants (Nocedal & Wright, algorithm 4.1): a step is accepted when the loss falls by more
// than kAcceptRatio of the model's prediction; the radius shrinks to kShrink of the step below
// kShrinkRatio and doubles (to kMaxGrowth of the step) above kGrowRatio when the step reached it.
constexpr double kAcceptRatio = 1e-4;
// The exact form's optimality test counts a step only where the model predicted it this well (actual over
// predicted reduction): a small prediction the loss did not follow is no evidence of a minimum.
constexpr double kWellPredicted = 0.25;
constexpr double kShrinkRatio = 0.25;
constexpr double kShrink = 0.25;
constexpr double kGrowRatio = 0.75;
constexpr double kGrow = 2;
// Columns of Jt per chunk of the preconditioner's and the conjugate gradients' passes: 64 columns of a
// thousand weights are ~0.5 MB, within the L2 cache.
constexpr Eigen::Index kChunk = 64;
// The optimality test's path: at most this many times LmOptions::cg_iterations products (see the solver).
constexpr int kConfirmProducts = 5;
// A trust radius this far below the full Gauss-Newton path's length admits no step (StopReason::line_search).
constexpr double kMinRadius = 1e-16;

struct BlockPreconditioner {
  std::vector<std::vector<int>> blocks;
  std::vector<Eigen::MatrixXd> grams;  // each block's rows of J J^T, with the ridge
  std::vector<Eigen::LLT<Eigen::MatrixXd>> factors;
  Eigen::VectorXd diagonal;  // J J^T's diagonal (with the ridge) for the parameters in no block, else 0

  void build(const Eigen::MatrixXd& Jt, const std::vector<std::vector<int>>& given) {
    blocks = given;
    const Eigen::VectorXd d = Jt.rowwise().squaredNorm();
    const double ridge = kPreconditionRidge * std::max(d.maxCoeff(), 1e-300);
    diagonal = d.array() + ridge;
    grams.clear(), factors.clear();
    for (const auto& b : blocks) {
      grams.emplace_back(Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(b.size()), static_cast<Eigen::Index>(b.size())));
      for (int i : b) diagonal[i] = 0;
    }
    // A block's rows of Jt are strided in memory: gathered from a cache-sized chunk of columns at a time.
    Eigen::MatrixXd rows;
    for (Eigen::Index c0 = 0; c0 < Jt.cols(); c0 += kChunk) {
      const auto chunk = Jt.middleCols(c0, std::min<Eigen::Index>(kChunk, Jt.cols() - c0));
      for (std::size_t k = 0; k < blocks.size(); ++k) {
        const auto& b = blocks[k];
        rows.resize(static_cast<Eigen::Index>(b.size()), chunk.cols());
        for (std::size_t i = 0; i < b.size(); ++i) rows.row(static_cast<Eigen::Index>(i)) = chunk.row(b[i]);
        grams[k].noalias() += rows * rows.transpose();
      }
    }
    for (auto& G : grams) {
      G.diagonal().array() += ridge;
      factors.emplace_back(G);
    }
  }
  // y = M^-1 v.
  void solve(const Eigen::VectorXd& v, Eigen::VectorXd& y) const {
    y = (diagonal.array() > 0).select(v.cwiseQuotient(diagonal), 0.0);
    Eigen::VectorXd part;
    for (std::size_t k = 0; k < blocks.size(); ++k) {
      gather(blocks[k], v, part);
      part = factors[k].solve(part);
      for (std::size_t i = 0; i < blocks[k].size(); ++i) y[blocks[k][i]] = part[static_cast<Eigen::Index>(i)];
    }
  }
  // v' M v: the square of the trust region's norm.
  double norm2(const Eigen::VectorXd& v) const {
    double sum = v.cwiseAbs2().dot(diagonal);
    Eigen::VectorXd part;
    for (std::size_t k = 0; k < blocks.size(); ++k) {
      gather(blocks[k], v, part);
      sum += part.dot(grams[k] * part);
    }
    return std::max(sum, 0.0);
  }
  double norm(const Eigen::VectorXd& v) const { return std::sqrt(norm2(v)); }
  static void gather(const std::vector<int>& b, const Eigen::VectorXd& v, Eigen::VectorXd& part) {
    part.resize(static_cast<Eigen::Index>(b.size()));
    for (std::size_t i = 0; i < b.size(); ++i) part[static_cast<Eigen::Index>(i)] = v[b[i]];
  }
};

// Steihaug's conjugate gradients on the Gauss-Newton model m(p) = g'p + p'Bp/2 (g = J r, B = J J^T for
// Jt = J), preconditioned by M: the iterates z_0 = 0, z_1, ... have growing M-norms (Steihaug 1983), so the
// step for any trust radius is where that one path leaves the ball, or its end: a rejected step costs one
// residual evaluation, not another solve. The path ends at the relative residual `tolerance` (interior: the
// model's minimiser to that tolerance), at `cap` iterations, or on a direction without curvature.
struct SteihaugPath {
  std::vector<Eigen::VectorXd> z;  // the iterates, z[0] = 0
  std::vector<double> norm;        // their M-norms
  bool interior = false;
  int products = 0;  // CG iterations run

  void run(const Eigen::MatrixXd& Jt, const Eigen::VectorXd& g, const BlockPreconditioner& M, int cap, double tolerance) {
    const Eigen::Index P = Jt.rows();
    Eigen::VectorXd zz = Eigen::VectorXd::Zero(P), res = g, y, dir, u, Bd;
    z.assign(1, zz);
    norm.assign(1, 0.0);
    interior = false;
    products = 0;
    M.solve(res, y);
    dir = -y;
    double ry = res.dot(y);
    const double stop = tolerance * g.norm();
    while (!(interior = res.norm() <= stop) && products < cap) {
      // Bd = Jt Jt^T dir in one pass over Jt, a cache-sized chunk of columns at a time: the products
      // are bound by reading Jt, and two whole passes read it twice.
      Bd.setZero(P);
      double dBd = 0;
      for (Eigen::Index c0 = 0; c0 < Jt.cols(); c0 += kChunk) {
        const auto chunk = Jt.middleCols(c0, std::min<Eigen::Index>(kChunk, Jt.cols() - c0));
        u.noalias() = chunk.transpose() * dir;
        dBd += u.squaredNorm();
        Bd.noalias() += chunk * u;
      }
      if (!(dBd > 0) || !(ry > 0)) break;
      ++products;
      const double alpha = ry / dBd;
      zz += alpha * dir;
      res += alpha * Bd;
      z.push_back(zz);
      norm.push_back(M.norm(zz));
      M.solve(res, y);
      const double ry_next = res.dot(y);
      dir = -y + (ry_next / ry) * dir;
      ry = ry_next;
    }
  }

  // The step for trust radius `radius`: the path's end if inside, else the point on the segment that
  // leaves the ball with M-norm `radius`; *boundary says which.
  Eigen::VectorXd step(double radius, const BlockPreconditioner& M, bool* boundary) const {
    *boundary = false;
    std::size_t k = 1;
    while (k < z.size() && norm[k] <= radius) ++k;
    if (k == z.size()) return z.back();
    *boundary = true;
    // ||a + t e||_M^2 = q0 + q1 t + q2 t^2 on the segment, from its values at t = 0, 1/2, 1; the crossing
    // of radius^2 in [0, 1] (q is convex and below it at 0, above at 1).
    const Eigen::VectorXd a = z[k - 1], e = z[k] - z[k - 1];
    const double q0 = norm[k - 1] * norm[k - 1], q_half = M.norm2(a + 0.5 * e), q_one = norm[k] * norm[k];
    const double q2 = 2 * (q_one - 2 * q_half + q0), q1 = q_one - q0 - q2, c = q0 - radius * radius;
    const double disc = std::max(q1 * q1 - 4 * q2 * c, 0.0);
    // The root of q2 t^2 + q1 t + c = 0 in [0, 1] with c <= 0, in the form without cancellation.
    double t = q1 >= 0 ? -2 * c / (q1 + std::sqrt(disc)) : (std::sqrt(disc) - q1) / (2 * q2);
    if (!std::isfinite(t)) t = 0;
    return a + std::clamp(t, 0.0, 1.0) * e;
  }
};

// LmOptions::zero_loss at the start, from the residuals alone: a start there needs no Jacobian (a window
// on its integrator's chain). An evaluation that fails is left to the one with the Jacobian to report.
bool starts_at_zero(const Residuals& f, const Eigen::VectorXd& x, const LmOptions& o, OptimResult& res) {
  if (!(o.zero_loss > 0)) return false;
  Eigen::VectorXd r;
  ++res.evaluations;
  if (!f(x, r, nullptr) || !r.allFinite() || !(r.squaredNorm() <= o.zero_loss)) return false;
  res.loss = r.squaredNorm();
  res.reason = StopReason::optimality;
  return true;
}

// Both forms' end of an accepted step: the callback, the optimality test the step passed (`optimal`: no
// Jacobian is needed after it), the residuals and Jacobian at the new point, the patience rule. True: stop,
// with res.reason set.
bool next_iteration(const Residuals& f, const Eigen::VectorXd& x, double L, int quiet, bool optimal, const LmOptions& o,
                    const IterationCallback& callback, Eigen::VectorXd& r, Eigen::MatrixXd& Jt, OptimResult& res) {
  ++res.iterations;
  res.loss = L;
  if (callback && !callback(res.iterations - 1, L)) {
    res.reason = StopReason::callback;
    return true;
  }
  if (optimal) {
    res.reason = StopReason::optimality;
    return true;
  }
  ++res.evaluations;
  if (!f(x, r, &Jt) || !r.allFinite() || !all_finite(Jt)) {
    res.reason = StopReason::non_finite;
    return true;
  }
  if (quiet >= o.patience) {
    res.reason = StopReason::plateau;
    return true;
  }
  return false;
}

// LmOptions::cg_iterations > 0: the trust-region form of Levenberg-Marquardt with Steihaug's truncated
// conjugate gradients for the step (Nocedal & Wright, algorithms 4.1 and 7.2).
OptimResult steihaug_gauss_newton(const Residuals& f, Eigen::VectorXd& x, const LmOptions& o, const IterationCallback& callback) {
  OptimResult res;
  if (starts_at_zero(f, x, o, res)) return res;
  Eigen::VectorXd r, r_trial, g, Jstep, trial, step;
  Eigen::MatrixXd Jt;
  ++res.evaluations;
  if (!f(x, r, &Jt) || !r.allFinite() || !all_finite(Jt)) {
    res.reason = StopReason::non_finite;
    return res;
  }
  double L = r.squaredNorm();
  // No radius at first: the windows this trains start near a minimum, where the Gauss-Newton step itself
  // is the step to take; the first rejection or partial success sets one from the step's length.
  double radius = HUGE_VAL;
  int quiet = 0;
  BlockPreconditioner M;
  SteihaugPath path;
  while (res.iterations < o.max_iterations) {
    g.noalias() = Jt * r;
    M.build(Jt, o.blocks);
    path.run(Jt, g, M, o.cg_iterations, o.cg_tolerance);
    const double full = path.norm.back();
    // The optimality test, at x itself: the model's minimiser along the path (the Gauss-Newton step to
    // cg_tolerance, or as far as cg_iterations took it) predicts less than `tolerance` of the loss. The
    // step is still taken if it lowers the loss, then the solver stops.
    Jstep.noalias() = Jt.transpose() * path.z.back();
    bool optimal = L - (r + Jstep).squaredNorm() <= o.tolerance * L;
    if (optimal && !path.interior) {
      // A path cut by its cap predicts less than the Gauss-Newton step would: before it may stop the
      // solver, it is run on (kConfirmProducts times the cap) to the model's minimiser and tested again.
      path.run(Jt, g, M, kConfirmProducts * o.cg_iterations, o.cg_tolerance);
      Jstep.noalias() = Jt.transpose() * path.z.back();
      optimal = L - (r + Jstep).squaredNorm() <= o.tolerance * L;
    }
    optimal = optimal && path.interior;
    if (optimal) radius = HUGE_VAL;
    for (bool accepted = false; !accepted;) {
      bool boundary = false;
      step = path.step(radius, M, &boundary);
      const double length = boundary ? radius : M.norm(step);
      Jstep.noalias() = Jt.transpose() * step;
      const double pred = L - (r + Jstep).squaredNorm();
      if (!(pred > 0)) {  // no step down the path predicts a reduction: the gradient vanishes to round-off
        res.loss = L;
        res.reason = StopReason::converged_gradient;
        return res;
      }
      trial = x + step;
      ++res.evaluations;
      const bool ok = step.allFinite() && f(trial, r_trial, nullptr) && r_trial.allFinite();
      const double L_trial = ok ? r_trial.squaredNorm() : HUGE_VAL;
      const double rho = (L - L_trial) / pred;
      if (optimal) {
        if (ok && rho > kAcceptRatio) {
          x = trial;
          L = L_trial;
          ++res.iterations;
          if (callback && !callback(res.iterations - 1, L)) {
            res.loss = L;
            res.reason = StopReason::callback;
            return res;
          }
        }
        res.loss = L;
        res.reason = StopReason::optimality;
        return res;
      }
      if (!std::isfinite(radius)) radius = length;
      if (!(rho >= kShrinkRatio)) radius = kShrink * length;
      else if (rho > kGrowRatio && boundary) radius *= kGrow;
      if (ok && rho > kAcceptRatio) {
        x = trial;
        const double drop = L - L_trial;
        L = L_trial;
        accepted = true;
        quiet = drop <= o.tolerance * L ? quiet + 1 : 0;
      } else if (radius <= kMinRadius * full) {
        res.loss = L;
        res.reason = StopReason::line_search;
        return res;
      }
    }
    if (next_iteration(f, x, L, quiet, L <= o.zero_loss, o, callback, r, Jt, res)) return res;
  }
  res.reason = StopReason::iterations;
  res.loss = L;
  return res;
}

}  // namespace

OptimResult levenberg_marquardt(const Residuals& f, Eigen::VectorXd& x, const LmOptions& o,
                                const IterationCallback& callback) {
  if (o.cg_iterations > 0) return steihaug_gauss_newton(f, x, o, callback);
  OptimResult res;
  if (starts_at_zero(f, x, o, res)) return res;
  Eigen::VectorXd r, r_trial;
  Eigen::MatrixXd Jt;
  ++res.evaluations;
  if (!f(x, r, &Jt) || !r.allFinite() || !all_finite(Jt)) {
    res.reason = StopReason::non_finite;
    return res;
  }
  double L = r.squaredNorm();
  double lambda = o.initial_damping, nu = 2;
  int quiet = 0;
  const Eigen::Index P = Jt.rows(), M = Jt.cols();
  // Kept across iterations: a window's matrices are megabytes, and fresh ones are fresh pages to fault in.
  Eigen::MatrixXd Js, G, A;
  Eigen::VectorXd d, rhs, step, Jstep, trial;
  while (res.iterations < o.max_iterations) {
    // Marquardt scaling: unit columns of J (parameters no residual sees keep a unit scale).
    d = Jt.rowwise().squaredNorm();
    const double floor = std::max(d.maxCoeff(), 1e-300) * 1e-14;
    d = d.cwiseMax(floor).cwiseSqrt().cwiseInverse();
    const bool dual = M <= P;
    if (dual) {
      Js = d.asDiagonal() * Jt;
      G.noalias() = Js.transpose() * Js;
    } else {
      // D J J^T D from symmetric rank updates of the unscaled Jt (half a product's work, no scaled copy),
      // kChunk columns at a time: Eigen's packing buffers for a whole Jacobian are fresh pages per call.
      if (o.gram) {
        o.gram(Jt, G);
      } else {
        G.setZero(P, P);
        for (Eigen::Index c0 = 0; c0 < M && P > 0; c0 += kChunk)  // no rank update of an empty block
          G.selfadjointView<Eigen::Lower>().rankUpdate(Jt.middleCols(c0, std::min<Eigen::Index>(kChunk, M - c0)));
        G = G.selfadjointView<Eigen::Lower>();
      }
      G.array() *= (d * d.transpose()).array();
      rhs.noalias() = Jt * r;
      rhs = -d.cwiseProduct(rhs);
    }
    bool accepted = false, optimal = false;  // optimal: the accepted step passed the optimality test
    double pred = 0;
    while (!accepted) {
      A = G;
      A.diagonal().array() += lambda;
      const Eigen::LLT<Eigen::MatrixXd> llt(A);
      // The step in the scaled variables.
      if (dual) {
        step.noalias() = Js * llt.solve(r);
        step = -step;
        Jstep.noalias() = Js.transpose() * step;
      } else {
        step = llt.solve(rhs);
        Jstep.noalias() = Jt.transpose() * d.cwiseProduct(step);
      }
      pred = L - (r + Jstep).squaredNorm();
      trial = x + d.cwiseProduct(step);
      ++res.evaluations;
      const bool ok = llt.info() == Eigen::Success && step.allFinite() && f(trial, r_trial, nullptr) && r_trial.allFinite();
      const double L_trial = ok ? r_trial.squaredNorm() : HUGE_VAL;
      const double rho = pred > 0 ? (L - L_trial) / pred : -1;
      if (ok && rho > kAcceptRatio) {
        x = trial;
        const double drop = L - L_trial;
        L = L_trial;
        lambda *= std::max(1.0 / 3, 1 - std::pow(2 * rho - 1, 3));
        nu = 2;
        accepted = true;
        quiet = drop <= o.tolerance * L ? quiet + 1 : 0;
        optimal = (pred <= o.tolerance * L && rho > kWellPredicted) || L <= o.zero_loss;
      } else {
        lambda *= nu;
        nu *= 2;
        if (lambda > o.max_damping || !(pred > 0)) {
          res.loss = L;
          res.reason = !(pred > 0) ? StopReason::converged_gradient : StopReason::line_search;
          return res;
        }
      }
    }
    if (next_iteration(f, x, L, quiet, optimal, o, callback, r, Jt, res)) return res;
  }
  res.reason = StopReason::iterations;
  res.loss = L;
  return res;
}

}  // namespace pinnbake::nn
