#include "fit/train.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <string>

#include "core/clock.h"
#include "core/error.h"
#include "core/text.h"
#include "fit/input.h"
#include "fit/settings.h"
#include "nn/optim.h"
#include "nn/varpro.h"

namespace pinnbake::fit {

// d xi / d c for the network input xi = 2 c - 1 (fit/input.h); const, so local to this file.
constexpr double kInputScale = 2;

Eigen::MatrixXd net_input(const Eigen::MatrixXd& points) { return (kInputScale * points.array() - 1).matrix(); }
Eigen::MatrixXd net_input(const Eigen::VectorXd& tau) { return (kInputScale * tau.array() - 1).matrix().transpose(); }

void to_unit_derivatives(Eigen::MatrixXd& streams, int n, int dims, int order) {
  for (int i = 0; i < dims; ++i) {
    if (order >= 1) streams.middleCols(static_cast<Eigen::Index>(1 + i) * n, n) *= kInputScale;
    if (order >= 2) streams.middleCols(static_cast<Eigen::Index>(1 + dims + i) * n, n) *= kInputScale * kInputScale;
  }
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

// The report's name of an optimiser's stop (fit/result.h kStops); a callback's stop is named where it is made.
const char* stop_name(nn::StopReason r) {
  switch (r) {
    case nn::StopReason::iterations: return kStopIterations;
    case nn::StopReason::plateau: return kStopPlateau;
    case nn::StopReason::optimality: return kStopOptimality;
    case nn::StopReason::converged_gradient: return kStopGradient;
    case nn::StopReason::line_search: return kStopLineSearch;
    case nn::StopReason::non_finite: return kStopNonFinite;
    case nn::StopReason::callback: return kStopObserver;
  }
  return kStopObserver;
}

// varpro's first layer: feature i's centre xi_i = -1 + 2 (i + u_i) / W (u_i seeded in [0, 1): one centre
// per stratum, so the features cover the clip evenly), its slope a_i = kFeatureSlope (1 + v_i) W / 2
// (v_i seeded in [0, 1)): a transition about as wide as one to two strata, the rest of the basis's scales
// coming from the key correction's kinks.
constexpr double kFeatureSlope = 0.15;

void feature_init(const nn::MlpShape& shape, std::uint64_t seed, Eigen::Ref<Eigen::VectorXd> p) {
  const int W = shape.width, D = shape.inputs;
  std::mt19937_64 g(seed);
  for (int i = 0; i < W; ++i) {
    const double u = uniform01(g), v = uniform01(g);
    const double centre = -1 + 2 * (i + u) / W, slope = kFeatureSlope * (1 + v) * W / 2;
    for (int d = 0; d < D; ++d) p[i + static_cast<Eigen::Index>(W) * d] = d == 0 ? slope : 0;
    p[static_cast<Eigen::Index>(W) * D + i] = -slope * centre;
  }
}

// lm_output_layer keeps the last hidden layer's directions (singular vectors of its streams at the points)
// above this fraction of the largest: the rope's random tanh features are nearly polynomials, their singular
// values falling by about 10^1.5 per direction, and the rest cannot move the field.
constexpr double kFeatureTolerance = 1e-9;
// ... and starts its damping here (nn::LmOptions::initial_damping), not at 1e-3: the windows start near
// their minimum, where the Gauss-Newton step is the step to take (1e-3 cut the learning windows' steps
// short: 43 iterations for 16 windows of the bottom-keyed chain against 32, bench/fit_bench.cpp RopeLearn).
constexpr double kOutputLayerDamping = 1e-7;

// Snapshots for the waterfall: every iteration up to here, then geometrically spaced.
constexpr int kDenseSnapshotIterations = 16;
constexpr double kSnapshotGrowth = 1.05;

// The network and its constraint at one fixed point set.
struct PointSet {
  Eigen::MatrixXd input;  // network input
  std::unique_ptr<KeyConstraint::Table> table;
  nn::Workspace ws;           // a training forward's, kept for backward
  Eigen::MatrixXd evaluated;  // the network's outputs when only evaluated
  // Variable projection's evaluations once its hidden layer is fixed: the field is affine in the output
  // layer, f = g0 + Psi^T W (Psi: the features through the constraint's linear map, p x (order + 1) n;
  // g0: the field at N = 0), so an evaluation is one product instead of the output layer and the
  // constraint's wrap. For the hidden-layer parameters and the order it was built at.
  struct Linear {
    int order = -1;
    Eigen::VectorXd hidden;
    Eigen::MatrixXd psi;
    physics::Streams g0;
  } linear;
  physics::Streams f, df;
  int n = 0;      // points
  int net_n = 0;  // points the network sees (KeyConstraint::network_points)
};

class Trainer {
 public:
  Trainer(const TrainProblem& pr, const TrainSettings& s)
      : pr_(pr), s_(s), model_(*pr.model), con_(*pr.constraint), net_(s.network), P_(net_.num_params()),
        Q_(model_.num_params()) {
    init(c_, pr.collocation);
    // The least-squares paths (residuals, varpro) weigh point j's residual by sqrt(w_j).
    root_weights_.resize(c_.n);
    for (int j = 0; j < c_.n; ++j)
      root_weights_[j] = std::sqrt(pr.collocation_weights.empty() ? 1.0 / c_.n : pr.collocation_weights[static_cast<std::size_t>(j)]);
    init(g_, pr.grid);
    init(k_, con_.key_points());
    const int G = g_.n;
    columns_ = static_cast<int>(pr.column_times.size());
    column_of_.resize(static_cast<std::size_t>(G));
    for (int j = 0; j < G; ++j)
      column_of_[static_cast<std::size_t>(j)] = pr.grid_column.empty() ? j : pr.grid_column[static_cast<std::size_t>(j)];
    for (double w : pr.weights) value_weights_.push_back(w > 0 ? 1.0 : 0.0);
    value_weights_[0] = 1;  // the main residual is always measured
    names_ = model_.terms();
    names_.push_back("keys");
    names_.push_back("total");
  }

  int P() const { return P_; }
  const nn::Mlp& net() const { return net_; }

  Eigen::VectorXd initial_point() const {
    Eigen::VectorXd x(P_ + Q_);
    net_.init_params(s_.seed, x.head(P_));
    const nn::MlpShape& shape = net_.shape();
    if (s_.optimizer == Optimizer::varpro) feature_init(shape, s_.seed, x.head(P_));
    if (s_.zero_output || s_.optimizer == Optimizer::varpro) x.segment(P_ - shape.outputs * (shape.width + 1), shape.outputs * shape.width).setZero();
    const auto th = model_.initial_params();
    for (int i = 0; i < Q_; ++i) x[P_ + i] = th[static_cast<std::size_t>(i)];
    return x;
  }

  double objective(const Eigen::VectorXd& x, Eigen::VectorXd& grad) {
    grad.setZero();
    const auto p = x.head(P_);
    const double* theta = x.data() + P_;
    forward(p, c_, 2);
    c_.df.zero_like(c_.f);
    Eigen::VectorXd dth = Eigen::VectorXd::Zero(Q_);
    const physics::Evaluation t = model_.evaluate(c_.f, theta, pr_.weights, &c_.df, dth.data());
    last_x_ = x;
    last_terms_ = t.terms;
    backward(p, c_, grad.head(P_));
    double Lb = 0;
    if (pr_.key_weight > 0) Lb = key_loss(p, &grad);
    grad.tail(Q_) += dth;
    double loss = 0;
    for (std::size_t i = 0; i < t.terms.size(); ++i) loss += pr_.weights[i] * t.terms[i];
    return loss + pr_.key_weight * Lb;
  }

  // Whether the least-squares form exists here (exact keys with a linear map, a linear residual). The
  // form's existence is the model's and the constraint's, not the field's: asked of zero streams.
  bool least_squares() {
    if (pr_.key_weight > 0 || model_.inputs() != 1) return false;
    const std::vector<double> theta = model_.initial_params();
    const physics::Streams zero(model_.outputs(), c_.n, model_.inputs(), 2);
    physics::LinearResidual lr;
    Eigen::MatrixXd probe;
    return model_.linear_residual(zero, theta.data(), pr_.weights, &lr) &&
           con_.linear_wrap(*c_.table, Eigen::MatrixXd::Zero(1, 3 * c_.net_n), 2, &probe);
  }

  // Whether the general least-squares form exists here (exact keys, the model's LeastSquares, a linear map
  // of the constraint): Levenberg-Marquardt then runs on general_residuals.
  bool general_least_squares() {
    if (pr_.key_weight > 0) return false;
    const Eigen::VectorXd x = initial_point();
    evaluate(x.head(P_), c_, 2);
    Eigen::MatrixXd probe;
    return model_.least_squares(c_.f, x.data() + P_, pr_.weights, &ls_) &&
           con_.linear_wrap(*c_.table, Eigen::MatrixXd::Zero(model_.outputs(), c_.f.count() * c_.net_n), 2, &probe);
  }

  // The weighted residuals sqrt(w_j) r(k, j) of the model's LeastSquares at x (row k + rows j), and with Jt
  // their transposed Jacobian: per point the stream blocks times the network's Jacobian through the
  // constraint's linear map (the streams of point j only depend on the network at point j and the keys),
  // and the parameters' block.
  // jf_ = the network's Jacobian in its weights p at the points c_ (evaluated there), per stream in unit
  // coordinates (the input map's scale applied), through the constraint's linear map.
  bool wrapped_jacobian(const Eigen::Ref<const Eigen::VectorXd>& p) {
    net_.jacobian(p, c_.input, 2, jn_);
    const int m = c_.net_n, O = model_.outputs(), D = model_.inputs(), S = c_.f.count();
    // Viewed as (O P) x (S m): row p + P o is parameter p's derivative of output o's streams (nn/mlp.h).
    Eigen::Map<Eigen::MatrixXd> JN(jn_.data(), static_cast<Eigen::Index>(O) * P_, static_cast<Eigen::Index>(S) * m);
    for (int i = 0; i < D; ++i) {
      JN.middleCols(static_cast<Eigen::Index>(1 + i) * m, m) *= kInputScale;
      JN.middleCols(static_cast<Eigen::Index>(1 + D + i) * m, m) *= kInputScale * kInputScale;
    }
    return con_.linear_wrap(*c_.table, JN, 2, &jf_);
  }

  // The weighted residuals of the model's LeastSquares at x into R (ls_ keeps their blocks).
  bool point_residuals(const Eigen::VectorXd& x, Eigen::VectorXd& R) {
    evaluate(x.head(P_), c_, 2);
    if (!model_.least_squares(c_.f, x.data() + P_, pr_.weights, &ls_)) return false;
    const int n = c_.n, rows = ls_.rows;
    R.resize(static_cast<Eigen::Index>(rows) * n);
    for (int j = 0; j < n; ++j) R.segment(static_cast<Eigen::Index>(rows) * j, rows) = root_weights_[j] * ls_.r.col(j);
    return true;
  }

  // TrainSettings::lm_output_layer: the output layer's weights and bias start here in x (then the model's
  // parameters).
  Eigen::Index output_layer_start() const {
    const nn::MlpShape& shape = net_.shape();
    return P_ - static_cast<Eigen::Index>(shape.outputs) * (shape.width + 1);
  }

  // lm_output_layer's variables z = (C, theta): the output layer (O x (W + 1), weights then the bias
  // column) is W0 + C B^T, W0 its start, B = U_r S_r^-1 from the SVD U S V^T of the last hidden layer's
  // streams at the collocation points, r its directions above kFeatureTolerance of the largest (C is
  // O x r, column-major); theta the model's parameters. The hidden layers are fixed, so the features are:
  // taken once, at x.
  Eigen::VectorXd start_output_layer(const Eigen::VectorXd& x) {
    const nn::MlpShape& shape = net_.shape();
    const int n = c_.net_n, S = c_.f.count(), O = shape.outputs, W = shape.width;
    const Eigen::Index at = output_layer_start();
    // Streams of the features at the points (row W the bias's: 1, then 0): the network without its output
    // layer ends in the last hidden layer's pre-activations a (its parameters are x's first `at`), and the
    // features are tanh(a), with h' = (1 - h^2) a', h'' = (1 - h^2) a'' - 2 h (1 - h^2) a'^2 in the input.
    const nn::Mlp inner(nn::MlpShape{shape.inputs, W, shape.hidden_layers - 1, W});
    nn::Workspace ws;
    Eigen::MatrixXd a;
    inner.evaluate(x.head(at), c_.input, 2, ws, a);
    Eigen::MatrixXd H(W + 1, static_cast<Eigen::Index>(S) * n);
    for (int j = 0; j < n; ++j) {
      for (int i = 0; i < W; ++i) {
        const double h = std::tanh(a(i, j)), d1 = a(i, n + j), q = 1 - h * h;
        H(i, j) = h;
        H(i, n + j) = q * d1;
        H(i, 2 * n + j) = q * a(i, 2 * n + j) - 2 * h * q * d1 * d1;
      }
      H(W, j) = 1;
      H(W, n + j) = H(W, 2 * n + j) = 0;
    }
    const Eigen::JacobiSVD<Eigen::MatrixXd> svd(H, Eigen::ComputeThinU);
    const Eigen::VectorXd& sv = svd.singularValues();
    int r = 0;
    while (r < sv.size() && sv[r] > kFeatureTolerance * sv[0]) ++r;
    basis_ = svd.matrixU().leftCols(r) * sv.head(r).cwiseInverse().asDiagonal();
    features_ = basis_.transpose() * H;  // the reduced features' streams (orthonormal rows)
    start_ = x;
    return Eigen::VectorXd::Zero(static_cast<Eigen::Index>(O) * r + Q_);
  }
  // start_output_layer's features need one input and at least two hidden layers.
  bool output_layer_supported() const { return net_.shape().inputs == 1 && net_.shape().hidden_layers >= 2 && c_.f.count() == 3; }
  int feature_rank() const { return static_cast<int>(basis_.cols()); }
  // Whether output_layer_residuals takes its pointwise form.
  bool pointwise() const { return con_.pointwise() && c_.net_n == c_.n; }

  // x of lm_output_layer's z (start_output_layer).
  void expand(const Eigen::VectorXd& z, Eigen::VectorXd& x) const {
    const int O = model_.outputs(), W = net_.shape().width, r = feature_rank();
    x = start_;
    const Eigen::Map<const Eigen::MatrixXd> C(z.data(), O, r);
    Eigen::Map<Eigen::MatrixXd>(x.data() + output_layer_start(), O, W + 1).noalias() += C * basis_.transpose();
    x.tail(Q_) = z.tail(Q_);
  }

  // general_residuals in lm_output_layer's variables z: the Jacobian's rows are C's, then the model's
  // parameters'. For a pointwise constraint each point's rows are its residual rows' stream seeds
  // (pointwise_seeds) times the fixed reduced features: d r / d C(o, k) = sum_s seed(o, s) f_k^(s), without
  // a reverse pass; else the full Jacobian's output-layer rows times B.
  bool output_layer_residuals(const Eigen::VectorXd& z, Eigen::VectorXd& R, Eigen::MatrixXd* Jt) {
    expand(z, x_);
    const int n = c_.n, O = model_.outputs(), S = c_.f.count(), W = net_.shape().width, r = feature_rank();
    const Eigen::Index F = static_cast<Eigen::Index>(O) * r + Q_;
    if (!pointwise()) {
      if (!general_residuals(x_, R, Jt ? &full_jt_ : nullptr)) return false;
      if (!Jt) return true;
      Jt->setZero(F, full_jt_.cols());
      for (int k = 0; k < r; ++k)
        for (int i = 0; i <= W; ++i)
          Jt->middleRows(static_cast<Eigen::Index>(O) * k, O) += basis_(i, k) * full_jt_.middleRows(output_layer_start() + static_cast<Eigen::Index>(O) * i, O);
      Jt->bottomRows(Q_) = full_jt_.bottomRows(Q_);
      return true;
    }
    if (!point_residuals(x_, R)) return false;
    if (!Jt) return R.allFinite();
    pointwise_seeds();
    const int rows = ls_.rows;
    Jt->resize(F, static_cast<Eigen::Index>(rows) * n);
    Eigen::VectorXd f(S);
    for (int j = 0; j < n; ++j) {
      const auto cols = static_cast<Eigen::Index>(rows) * j;
      for (int k = 0; k < r; ++k) {
        for (int st = 0; st < S; ++st) f[st] = features_(k, static_cast<Eigen::Index>(st) * n + j);
        // Column by column: each a contiguous run of O rows per feature (seeds_' row o + O s: output o's stream s).
        for (int c = 0; c < rows; ++c) {
          const double* seed = seeds_.col(cols + c).data();
          double* out = Jt->col(cols + c).data() + static_cast<Eigen::Index>(O) * k;
          for (int o = 0; o < O; ++o) out[o] = f[0] * seed[o];
          for (int st = 1; st < S; ++st)
            for (int o = 0; o < O; ++o) out[o] += f[st] * seed[o + static_cast<Eigen::Index>(O) * st];
        }
      }
      if (Q_ > 0) Jt->block(F - Q_, cols, Q_, rows) = root_weights_[j] * ls_.dtheta.middleRows(cols, rows).transpose();
    }
    return R.allFinite();
  }

  // J^T J from output_layer_residuals' pointwise Jt (nn::LmOptions::gram): residual row k of every point
  // sees the same few outputs (a node's momentum its neighbours' positions and two tensions), so each row
  // kind's columns (n of them) add their Gram only on the rows of the outputs they touch, read off Jt
  // itself (exact zeros elsewhere) and the physics' rows: a rope window's Gram in an eighth of a dense
  // rank update's work.
  void output_layer_gram(const Eigen::MatrixXd& Jt, Eigen::MatrixXd& G) {
    const int n = c_.n, rows = ls_.rows, O = model_.outputs(), r = feature_rank();
    const Eigen::Index F = Jt.rows();
    G.setZero(F, F);
    // touched(o, k): some point's row k has a nonzero in output o's rows.
    Eigen::Array<bool, Eigen::Dynamic, Eigen::Dynamic> touched = Eigen::Array<bool, Eigen::Dynamic, Eigen::Dynamic>::Constant(O, rows, false);
    for (Eigen::Index c = 0; c < Jt.cols(); ++c) {
      const double* col = Jt.col(c).data();
      auto t = touched.col(c % rows);
      for (int f = 0; f < r; ++f)
        for (int o = 0; o < O; ++o) t[o] = t[o] || col[o + static_cast<Eigen::Index>(O) * f] != 0;
    }
    std::vector<Eigen::Index> idx;
    for (int k = 0; k < rows; ++k) {
      idx.clear();
      for (int o = 0; o < O; ++o)
        if (touched(o, k))
          for (int f = 0; f < r; ++f) idx.push_back(o + static_cast<Eigen::Index>(O) * f);
      for (Eigen::Index q = F - Q_; q < F; ++q) idx.push_back(q);
      std::sort(idx.begin(), idx.end());  // so the part's lower triangle lands in G's
      const auto m = static_cast<Eigen::Index>(idx.size());
      // A row kind that touches nothing (a collider out of reach, nothing learned) adds nothing; Eigen's
      // rank update of an empty block reads through a null pointer.
      if (m == 0) continue;
      gather_.resize(m, n);
      for (int j = 0; j < n; ++j)
        for (Eigen::Index a = 0; a < m; ++a) gather_(a, j) = Jt(idx[static_cast<std::size_t>(a)], static_cast<Eigen::Index>(rows) * j + k);
      part_.setZero(m, m);
      part_.selfadjointView<Eigen::Lower>().rankUpdate(gather_);
      for (Eigen::Index b = 0; b < m; ++b)
        for (Eigen::Index a = b; a < m; ++a) G(idx[static_cast<std::size_t>(a)], idx[static_cast<std::size_t>(b)]) += part_(a, b);
    }
    G = G.selfadjointView<Eigen::Lower>();
  }

  bool general_residuals(const Eigen::VectorXd& x, Eigen::VectorXd& R, Eigen::MatrixXd* Jt) {
    const auto p = x.head(P_);
    if (!point_residuals(x, R)) return false;
    const int n = c_.n, rows = ls_.rows, O = model_.outputs(), S = c_.f.count(), K = O * S;
    const Eigen::VectorXd& sw = root_weights_;
    if (!Jt) return R.allFinite();
    Jt->resize(P_ + Q_, static_cast<Eigen::Index>(rows) * n);
    if (pointwise()) {
      pointwise_jacobian(p, Jt->topRows(P_));
    } else {
      if (!wrapped_jacobian(p)) return false;
      Eigen::MatrixXd F(P_, K);  // point j's stream derivatives, column o + O s
      for (int j = 0; j < n; ++j) {
        for (int st = 0; st < S; ++st)
          for (int o = 0; o < O; ++o) F.col(o + O * st) = jf_.col(static_cast<Eigen::Index>(st) * n + j).segment(static_cast<Eigen::Index>(o) * P_, P_);
        const auto cols = static_cast<Eigen::Index>(rows) * j;
        Jt->block(0, cols, P_, rows).noalias() = sw[j] * F * ls_.dstreams.middleCols(static_cast<Eigen::Index>(K) * j, K).transpose();
      }
    }
    if (Q_ > 0)
      for (int j = 0; j < n; ++j) {
        const auto cols = static_cast<Eigen::Index>(rows) * j;
        Jt->block(P_, cols, Q_, rows) = sw[j] * ls_.dtheta.middleRows(cols, rows).transpose();
      }
    return R.allFinite();
  }

  // The network rows of general_residuals' Jt for a pointwise constraint (fit/constraint.h): each residual
  // row k's stream derivatives at every point, weighed, are one adjoint through the constraint (the
  // trainer's backward, for one row at a time), and point j's rows are then the network's
  // vector-Jacobian products with those seeds at j (nn::Mlp::jacobian_products). No full network Jacobian
  // (parameters x outputs x streams x points: 39 MB for a rope window) is formed.
  void pointwise_jacobian(const Eigen::Ref<const Eigen::VectorXd>& p, Eigen::Ref<Eigen::MatrixXd> Jt) {
    pointwise_seeds();
    net_.jacobian_products(p, c_.input, 2, seeds_, Jt);
  }

  // pointwise_jacobian's seeds_ (K x (rows n): point j's row k in column rows j + k) for the residuals in ls_.
  void pointwise_seeds() {
    const int n = c_.n, rows = ls_.rows, O = model_.outputs(), S = c_.f.count(), K = O * S;
    seeds_.resize(K, static_cast<Eigen::Index>(rows) * n);
    for (int k = 0; k < rows; ++k) {
      row_df_.zero_like(c_.f);
      for (int j = 0; j < n; ++j)
        for (int st = 0; st < S; ++st)
          for (int o = 0; o < O; ++o)
            row_df_.data(o, static_cast<Eigen::Index>(st) * n + j) =
                root_weights_[j] * ls_.dstreams(k, static_cast<Eigen::Index>(K) * j + o + O * st);
      con_.adjoint(*c_.table, row_df_, &row_dn_);
      to_unit_derivatives(row_dn_, n, model_.inputs(), row_df_.order);
      for (int j = 0; j < n; ++j)
        for (int st = 0; st < S; ++st)
          seeds_.block(static_cast<Eigen::Index>(O) * st, static_cast<Eigen::Index>(rows) * j + k, O, 1) =
              row_dn_.col(static_cast<Eigen::Index>(st) * n + j);
    }
  }

  // The weighted residuals sqrt(w_j) r(:, j) at x (o + outputs j), and with Jt their transposed Jacobian.
  bool residuals(const Eigen::VectorXd& x, Eigen::VectorXd& R, Eigen::MatrixXd* Jt) {
    const auto p = x.head(P_);
    const double* theta = x.data() + P_;
    evaluate(p, c_, 2);
    physics::LinearResidual lr;
    if (!model_.linear_residual(c_.f, theta, pr_.weights, &lr)) return false;
    const int n = c_.n, O = model_.outputs(), S = 3;
    const Eigen::VectorXd& sw = root_weights_;
    R.resize(static_cast<Eigen::Index>(O) * n);
    for (int j = 0; j < n; ++j) R.segment(static_cast<Eigen::Index>(O) * j, O) = sw[j] * lr.r.col(j);
    if (!Jt) return R.allFinite();
    if (!wrapped_jacobian(p)) return false;
    Jt->resize(P_ + Q_, static_cast<Eigen::Index>(O) * n);
    for (int o = 0; o < O; ++o) {
      const auto rows = jf_.middleRows(static_cast<Eigen::Index>(o) * P_, P_);
      for (int j = 0; j < n; ++j) {
        auto col = Jt->col(o + static_cast<Eigen::Index>(O) * j).head(P_);
        col = lr.coef[0] * rows.col(j);
        for (int s = 1; s < S; ++s) col += lr.coef[static_cast<std::size_t>(s)] * rows.col(static_cast<Eigen::Index>(s) * n + j);
        col *= sw[j];
      }
    }
    // Without learned physics (Q_ = 0) dtheta is empty: no row of it may be taken.
    if (Q_ > 0)
      for (int j = 0; j < n; ++j)
        for (int o = 0; o < O; ++o)
          Jt->col(o + O * j).tail(Q_) = sw[j] * lr.dtheta.row(o + O * j).transpose();
    return R.allFinite();
  }

  // Variable projection (TrainSettings::optimizer varpro): every layer but the last stays at x, the output
  // layer is solved exactly for each value of the model's parameters, those by Gauss-Newton on the projected
  // residual. The features are the one hidden layer's tanh and its two derivatives at the points (written out
  // below) and a constant (the output bias), each through the constraint's linear map
  // and weighed by sqrt(quadrature weight): Psi_s (n x p) per stream s. For model parameters theta the
  // residual of output o is sum_s coef_s(theta) (g_s + Psi_s w_o) - c_o(theta) with g the field at N = 0:
  // A = sum_s coef_s Psi_s, shared by the outputs, and Y's column o = -r(o, :) at N = 0 (nn/varpro.h).
  nn::VarproResult varpro(Eigen::VectorXd& x, const nn::VarproOptions& vo, const std::function<bool(int)>& step) {
    const nn::MlpShape& shape = net_.shape();
    const int W = shape.width, O = shape.outputs, n = c_.n, S = 3;
    const Eigen::Index out0 = P_ - static_cast<Eigen::Index>(O) * (W + 1);
    if (shape.hidden_layers != 1 || shape.inputs != 1) fail(Exit::internal, "train: varpro needs one hidden layer on one input");
    use_linear_fields();
    if (!build_linear(x, c_, 2)) fail(Exit::internal, "train: varpro needs a constraint with a linear map");
    Eigen::MatrixXd psi = c_.linear.psi;
    const physics::Streams& g = c_.linear.g0;
    const Eigen::VectorXd& sw = root_weights_;
    // Weighed in place: psi's stream st (p x n) is then Psi_st^T, the layout nn::Separable::basis takes.
    for (int st = 0; st < S; ++st) psi.middleCols(static_cast<Eigen::Index>(st) * n, n) *= sw.asDiagonal();
    physics::LinearResidual lr;
    physics::Streams f = g;
    nn::Separable sep;
    sep.q = Q_;
    sep.terms = S;
    sep.basis = std::move(psi);
    sep.affine = [&](const Eigen::VectorXd& theta, Eigen::VectorXd& coef, Eigen::MatrixXd& Y) {
      if (!model_.linear_residual(g, theta.data(), pr_.weights, &lr) || lr.coef.size() != static_cast<std::size_t>(S)) return false;
      coef = Eigen::Map<const Eigen::VectorXd>(lr.coef.data(), S);
      Y = -(sw.asDiagonal() * lr.r.transpose());
      return true;
    };
    sep.derivative = [&](const Eigen::VectorXd& theta, const Eigen::MatrixXd& Wm, Eigen::MatrixXd& D) {
      f.data = g.data;  // the field at W: c_.linear's evaluation (the unweighted features)
      f.data.noalias() += Wm.transpose() * c_.linear.psi;
      if (!model_.linear_residual(f, theta.data(), pr_.weights, &lr)) return false;
      D.resize(static_cast<Eigen::Index>(n) * O, Q_);
      for (int o = 0; o < O; ++o)
        for (int j = 0; j < n; ++j) D.row(j + static_cast<Eigen::Index>(n) * o) = sw[j] * lr.dtheta.row(o + static_cast<Eigen::Index>(O) * j);
      return true;
    };
    auto put = [&](const Eigen::VectorXd& theta, const Eigen::MatrixXd& Wm) {
      Eigen::Map<Eigen::MatrixXd>(x.data() + out0, O, W) = Wm.topRows(W).transpose();
      x.segment(out0 + static_cast<Eigen::Index>(O) * W, O) = Wm.row(W).transpose();
      x.tail(Q_) = theta;
    };
    Eigen::VectorXd theta = x.tail(Q_);
    const nn::VarproCallback callback = [&](int it, double, const Eigen::VectorXd& th, const Eigen::MatrixXd& Wm) {
      put(th, Wm);
      return step(it);
    };
    nn::VarproResult r = nn::variable_projection(sep, theta, vo, callback);
    if (!r.failed()) put(theta, r.W);
    return r;
  }

  // Evaluations by PointSet::Linear from here on (variable projection's: its hidden layer stays fixed).
  void use_linear_fields() { linear_fields_ = true; }

  // The mean loss terms at x, named: model terms, keys, total.
  Losses losses_at(const Eigen::VectorXd& x) {
    const auto p = x.head(P_);
    // The optimisers call back at the point they evaluated last: its terms are the objective's (the same
    // arithmetic; a model skips only zero-weight terms, and these report 0 here anyway).
    std::vector<double> terms;
    if (pr_.weights[0] > 0 && last_x_.size() == x.size() && last_x_ == x) {
      terms = last_terms_;
    } else {
      evaluate(p, c_, 2);
      terms = model_.evaluate(c_.f, x.data() + P_, value_weights_, nullptr, nullptr).terms;
    }
    return losses_from(terms, key_loss(p, nullptr));
  }

  // The named losses of the model's mean terms and the keys' loss Lb.
  Losses losses_from(const std::vector<double>& terms, double Lb) const {
    Losses l;
    l.names = names_;
    double total = 0;
    for (std::size_t i = 0; i < terms.size(); ++i) {
      const double v = pr_.weights[i] > 0 || i == 0 ? terms[i] : 0;
      l.values.push_back(v);
      total += pr_.weights[i] * v;
    }
    l.values.push_back(Lb);
    l.values.push_back(total + pr_.key_weight * Lb);
    return l;
  }

  // The waterfall from the snapshots taken (at iterations[i], the point xs[i]): log-spaced rows over the
  // iterations run, each the latest snapshot at or before its target iteration (a short training repeats
  // rows; their iteration labels say so). Only the snapshots some row shows are evaluated, and those that
  // share variable projection's hidden layer in one product per point set (a product per row was mostly
  // Eigen packing the features). The last snapshot is the final point: *rms takes its grid residual's rms
  // (grid_rms_residual's), and its row's losses are the final ones.
  Waterfall waterfall(const std::vector<int>& iterations, const std::vector<Eigen::VectorXd>& xs, int total_iterations,
                      const std::vector<double>& times, double* rms) {
    const int snaps = static_cast<int>(iterations.size());
    std::vector<int> picks;  // per row, the snapshot shown
    for (int r = 0; r < kDiagnosticRows; ++r) {
      const double target = std::pow(total_iterations + 1.0, static_cast<double>(r) / (kDiagnosticRows - 1)) - 1;
      int pick = 0;
      for (int i = 0; i < snaps; ++i)
        if (iterations[static_cast<std::size_t>(i)] <= target + 1e-9) pick = i;
      picks.push_back(r == kDiagnosticRows - 1 ? snaps - 1 : pick);
    }
    std::vector<int> shown = picks;  // ascending: the targets are
    shown.erase(std::unique(shown.begin(), shown.end()), shown.end());
    std::vector<const Eigen::VectorXd*> at;
    for (int i : shown) at.push_back(&xs[static_cast<std::size_t>(i)]);
    std::vector<physics::Streams> grid, points, keys;
    evaluate_many(at, g_, 2, grid);
    evaluate_many(at, c_, 2, points);
    evaluate_many(at, k_, 1, keys);
    Waterfall wf;
    wf.terms = names_;
    wf.times = times;
    std::vector<std::vector<std::vector<float>>> planes(shown.size());  // per shown snapshot, per plane: columns
    std::vector<std::vector<double>> history(shown.size());
    for (std::size_t i = 0; i < shown.size(); ++i) {
      const double* theta = at[i]->data() + P_;
      const physics::Evaluation t = model_.evaluate(grid[i], theta, value_weights_, nullptr, nullptr);
      const int terms = static_cast<int>(t.terms.size());
      if (t.pointwise.rows() != terms || t.pointwise.cols() != g_.n) fail(Exit::internal, "train: the model's pointwise residuals are not a row per term");
      // Per column: each term's pointwise sum, then the key misses.
      Eigen::MatrixXd col = Eigen::MatrixXd::Zero(terms + 1, columns_);
      for (int j = 0; j < g_.n; ++j) col.col(column_of_[static_cast<std::size_t>(j)]).head(terms) += t.pointwise.col(j);
      std::vector<double> misses;
      const double Lb = con_.key_loss(keys[i], pr_.key_weight, nullptr, &misses);
      const Eigen::MatrixXd& kp = con_.key_points();
      for (std::size_t k = 0; k < misses.size(); ++k) {
        const double tau = std::clamp(kp(0, static_cast<Eigen::Index>(k)), 0.0, 1.0);
        col(terms, std::lround(tau * (columns_ - 1))) += misses[k];
      }
      planes[i].resize(static_cast<std::size_t>(terms + 2));
      for (int c = 0; c < columns_; ++c) {
        double total = 0;
        for (int j = 0; j < terms; ++j) {
          planes[i][static_cast<std::size_t>(j)].push_back(static_cast<float>(col(j, c)));
          total += pr_.weights[static_cast<std::size_t>(j)] * col(j, c);
        }
        planes[i][static_cast<std::size_t>(terms)].push_back(static_cast<float>(col(terms, c)));
        planes[i][static_cast<std::size_t>(terms + 1)].push_back(static_cast<float>(total + pr_.key_weight * col(terms, c)));
      }
      history[i] = losses_from(model_.evaluate(points[i], theta, value_weights_, nullptr, nullptr).terms, Lb).values;
      if (i + 1 == shown.size()) *rms = grid_rms(t);
    }
    wf.planes.resize(planes.empty() ? 0 : planes[0].size());
    for (int pick : picks) {
      const std::size_t i = static_cast<std::size_t>(std::lower_bound(shown.begin(), shown.end(), pick) - shown.begin());
      wf.iterations.push_back(iterations[static_cast<std::size_t>(pick)]);
      wf.history.push_back(history[i]);
      for (std::size_t t = 0; t < wf.planes.size(); ++t) wf.planes[t].insert(wf.planes[t].end(), planes[i][t].begin(), planes[i][t].end());
    }
    return wf;
  }

  // The unit field on the diagnostic grid, for the convergence test.
  Eigen::MatrixXd grid_values(const Eigen::VectorXd& x) {
    evaluate(x.head(P_), g_, 2);
    return g_.f.value();
  }

  double grid_rms_residual(const Eigen::VectorXd& x) {
    evaluate(x.head(P_), g_, 2);
    return grid_rms(model_.evaluate(g_.f, x.data() + P_, value_weights_, nullptr, nullptr));
  }

 private:
  // The rms of the main residual over the diagnostic grid, from the model's evaluation there.
  double grid_rms(const physics::Evaluation& t) const { return std::sqrt(t.pointwise.row(0).sum() / g_.n); }

  void init(PointSet& ps, const Eigen::MatrixXd& points) {
    ps.n = static_cast<int>(points.cols());
    const Eigen::MatrixXd net_points = con_.network_points(points);
    ps.net_n = static_cast<int>(net_points.cols());
    ps.input = net_input(net_points);
    ps.table = con_.table(points);
  }

  // The field at ps into ps.f: forward keeps what backward needs (a training step), evaluate does not
  // (losses and waterfall rows: a few small blocks instead of ~6 KB of fresh memory per point).
  void forward(const Eigen::Ref<const Eigen::VectorXd>& p, PointSet& ps, int order) const {
    net_.forward(p, ps.input, order, ps.ws);
    wrap(ps, ps.ws.out, order);
  }
  void evaluate(const Eigen::Ref<const Eigen::VectorXd>& p, PointSet& ps, int order) {
    if (linear_fields_ && linear_evaluate(p, ps, order)) return;
    net_.evaluate(p, ps.input, order, eval_ws_, ps.evaluated);
    wrap(ps, ps.evaluated, order);
  }

  // The one hidden layer's features at ps and their derivatives in unit coordinates, and the output bias's
  // 1: (W + 1) x ((order + 1) net_n), from the hidden layer of p. h = tanh(a xi + b), h' = a (1 - h^2),
  // h'' = -2 a^2 h (1 - h^2) in xi.
  Eigen::MatrixXd features(const Eigen::Ref<const Eigen::VectorXd>& p, const PointSet& ps, int order) const {
    const int W = net_.shape().width, m = ps.net_n;
    Eigen::MatrixXd Hb = Eigen::MatrixXd::Zero(W + 1, (order + 1) * m);
    const auto xi = ps.input.row(0).array();
    for (int i = 0; i < W; ++i) {
      const double a = p[i], b = p[W + i];
      // tanh z = 1 - 2 / (e^2z + 1), by the vectorised exp (std::tanh, one call per value, cost as much
      // as the rest of a sparse track's features); exact at the saturated ends (e^2z = 0 or inf).
      const Eigen::ArrayXd h = 1 - 2 / ((2 * (a * xi + b)).exp() + 1), q = 1 - h * h;
      Hb.row(i).head(m) = h.transpose();
      if (order >= 1) Hb.row(i).segment(m, m) = (kInputScale * a * q).transpose();
      if (order >= 2) Hb.row(i).segment(2 * m, m) = (kInputScale * kInputScale * (-2 * a * a) * h * q).transpose();
    }
    Hb.row(W).head(m).setOnes();
    return Hb;
  }

  // ps.linear for the hidden layer of p at this order (kept where it was built for them); false where the
  // constraint has no linear map.
  bool build_linear(const Eigen::Ref<const Eigen::VectorXd>& p, PointSet& ps, int order) {
    PointSet::Linear& l = ps.linear;
    const auto hidden = p.head(2 * net_.shape().width);
    if (l.order == order && l.hidden.size() == hidden.size() && l.hidden == hidden) return true;
    l.order = -1;
    if (!con_.linear_wrap(*ps.table, features(p, ps, order), order, &l.psi)) return false;
    con_.wrap(*ps.table, Eigen::MatrixXd::Zero(net_.shape().outputs, (order + 1) * ps.net_n), order, &l.g0);
    l.hidden = hidden;
    l.order = order;
    return true;
  }

  // PointSet::Linear's evaluation (variable projection's network: one hidden layer on one input); false
  // where the constraint has no linear map (the caller then evaluates the network).
  bool linear_evaluate(const Eigen::Ref<const Eigen::VectorXd>& p, PointSet& ps, int order) {
    if (!build_linear(p, ps, order)) return false;
    const PointSet::Linear& l = ps.linear;
    Eigen::MatrixXd Wt(net_.shape().outputs, net_.shape().width + 1);
    output_rows(p.data(), Wt);
    ps.f = l.g0;
    ps.f.data.noalias() += Wt * l.psi;  // the streams side by side in both
    return true;
  }
  // The output layer of the parameters p (variable projection's network: one hidden layer), a row per
  // output: its weights, then its bias.
  void output_rows(const double* p, Eigen::Ref<Eigen::MatrixXd> rows) const {
    const int W = net_.shape().width, O = net_.shape().outputs;
    const Eigen::Index out0 = P_ - static_cast<Eigen::Index>(O) * (W + 1);
    rows.leftCols(W) = Eigen::Map<const Eigen::MatrixXd>(p + out0, O, W);
    rows.col(W) = Eigen::Map<const Eigen::VectorXd>(p + out0 + static_cast<Eigen::Index>(O) * W, O);
  }
  // The fields at ps of each of xs into out[i]: where variable projection's hidden layer is theirs, one
  // product of their output layers stacked, otherwise one evaluation each.
  void evaluate_many(const std::vector<const Eigen::VectorXd*>& xs, PointSet& ps, int order, std::vector<physics::Streams>& out) {
    out.assign(xs.size(), physics::Streams());
    const nn::MlpShape& shape = net_.shape();
    const int W = shape.width, O = shape.outputs;
    const auto hidden = [&](std::size_t i) { return xs[i]->head(2 * W); };
    bool shared = linear_fields_ && !xs.empty() && build_linear(xs[0]->head(P_), ps, order);
    for (std::size_t i = 1; shared && i < xs.size(); ++i) shared = hidden(i) == hidden(0);
    if (!shared) {
      for (std::size_t i = 0; i < xs.size(); ++i) {
        evaluate(xs[i]->head(P_), ps, order);
        out[i] = ps.f;
      }
      return;
    }
    const PointSet::Linear& l = ps.linear;
    const Eigen::Index S = static_cast<Eigen::Index>(xs.size());
    Eigen::MatrixXd Wt(O * S, W + 1);  // the output layers, snapshot by snapshot
    for (Eigen::Index i = 0; i < S; ++i) output_rows(xs[static_cast<std::size_t>(i)]->data(), Wt.middleRows(O * i, O));
    const Eigen::MatrixXd F = Wt * l.psi;
    for (Eigen::Index i = 0; i < S; ++i) {
      physics::Streams& f = out[static_cast<std::size_t>(i)];
      f = l.g0;
      f.data += F.middleRows(O * i, O);
    }
  }
  void wrap(PointSet& ps, Eigen::MatrixXd& net_out, int order) const {
    to_unit_derivatives(net_out, ps.net_n, model_.inputs(), order);
    con_.wrap(*ps.table, net_out, order, &ps.f);
  }

  void backward(const Eigen::Ref<const Eigen::VectorXd>& p, PointSet& ps, Eigen::Ref<Eigen::VectorXd> grad) const {
    con_.adjoint(*ps.table, ps.df, &ps.ws.d_out);
    to_unit_derivatives(ps.ws.d_out, ps.net_n, model_.inputs(), ps.df.order);
    net_.backward(p, ps.ws, grad);
  }

  // L_b at the key points; adds key_weight dL_b/dp to grad when non-null.
  double key_loss(const Eigen::Ref<const Eigen::VectorXd>& p, Eigen::VectorXd* grad, std::vector<double>* misses = nullptr) {
    if (grad) {
      forward(p, k_, 1);
      k_.df.zero_like(k_.f);
    } else {
      evaluate(p, k_, 1);
    }
    const double L = con_.key_loss(k_.f, pr_.key_weight, grad ? &k_.df : nullptr, misses);
    if (grad) backward(p, k_, grad->head(P_));
    return L;
  }

  const TrainProblem& pr_;
  const TrainSettings& s_;
  const physics::Model& model_;
  const KeyConstraint& con_;
  nn::Mlp net_;
  int P_, Q_;
  PointSet c_, g_, k_;
  Eigen::VectorXd root_weights_;  // sqrt of each collocation point's quadrature weight
  bool linear_fields_ = false;    // evaluations by PointSet::Linear (variable projection's, once it runs)
  nn::Workspace eval_ws_;  // evaluate's, shared by the point sets
  int columns_ = 0;
  std::vector<int> column_of_;
  std::vector<double> value_weights_;
  std::vector<std::string> names_;
  Eigen::MatrixXd jn_, jf_;  // the network's Jacobian and its image under the constraint (residuals)
  physics::LeastSquares ls_;  // general_residuals'
  physics::Streams row_df_;   // pointwise_jacobian's: one residual row's adjoint, its image, the seeds
  Eigen::MatrixXd row_dn_, seeds_;
  // lm_output_layer's (start_output_layer): B, the reduced features, the start, z's x, the full Jacobian.
  Eigen::MatrixXd basis_, features_, full_jt_, gather_, part_;
  Eigen::VectorXd start_, x_;
  Eigen::VectorXd last_x_;  // the point of the last objective call and its model terms
  std::vector<double> last_terms_;
};

void check_problem(const TrainProblem& pr) {
  if (!pr.model || !pr.constraint) fail(Exit::internal, "train: no model or constraint");
  if (pr.weights.size() != pr.model->terms().size()) fail(Exit::internal, "train: one weight per model term expected");
  if (pr.constraint->dims() != pr.model->inputs() || pr.constraint->outputs() != pr.model->outputs())
    fail(Exit::internal, "train: the constraint and the model disagree on inputs or outputs");
  if (pr.collocation.rows() != pr.model->inputs() || pr.grid.rows() != pr.model->inputs() || pr.collocation.cols() < 1 ||
      pr.grid.cols() < 1 || pr.column_times.empty())
    fail(Exit::internal, "train: empty or mis-shaped point sets");
  if (!pr.grid_column.empty() && pr.grid_column.size() != static_cast<std::size_t>(pr.grid.cols()))
    fail(Exit::internal, "train: one column per grid point expected");
  for (int c : pr.grid_column)
    if (c < 0 || c >= static_cast<int>(pr.column_times.size())) fail(Exit::internal, "train: grid column out of range");
}

nn::MlpShape network_of(const TrainProblem& pr, nn::MlpShape shape) {
  shape.inputs = pr.model->inputs();
  shape.outputs = pr.model->outputs();
  return shape;
}

}  // namespace

Eigen::VectorXd initial_point(const TrainProblem& problem, const TrainSettings& settings) {
  check_problem(problem);
  TrainSettings s = settings;
  s.network = network_of(problem, s.network);
  return Trainer(problem, s).initial_point();
}

ObjectiveProbe objective_probe(const TrainProblem& problem, const TrainSettings& settings) {
  check_problem(problem);
  auto held_problem = std::make_shared<const TrainProblem>(problem);  // the Trainer keeps references to both
  auto held = std::make_shared<TrainSettings>(settings);
  held->network = network_of(problem, held->network);
  auto trainer = std::make_shared<Trainer>(*held_problem, *held);
  ObjectiveProbe probe;
  probe.x0 = trainer->initial_point();
  probe.network_params = trainer->P();
  probe.f = [held_problem, held, trainer](const Eigen::VectorXd& x, Eigen::VectorXd* grad) {
    Eigen::VectorXd g(x.size());
    const double v = trainer->objective(x, g);
    if (grad) *grad = g;
    return v;
  };
  if (trainer->general_least_squares())
    probe.residuals = [held_problem, held, trainer](const Eigen::VectorXd& x, Eigen::VectorXd& R, Eigen::MatrixXd* Jt) {
      return trainer->general_residuals(x, R, Jt);
    };
  if (trainer->general_least_squares() && trainer->output_layer_supported()) {
    probe.z0 = trainer->start_output_layer(probe.x0);
    probe.output_layer_residuals = [held_problem, held, trainer](const Eigen::VectorXd& z, Eigen::VectorXd& R, Eigen::MatrixXd* Jt) {
      return trainer->output_layer_residuals(z, R, Jt);
    };
    if (trainer->pointwise())
      probe.output_layer_gram = [held_problem, held, trainer](const Eigen::MatrixXd& Jt, Eigen::MatrixXd& G) { trainer->output_layer_gram(Jt, G); };
  }
  return probe;
}

Trained train(const TrainProblem& problem, const TrainSettings& settings, const TrainObserver& observer) {
  check_problem(problem);
  const auto started = Clock::now();
  TrainSettings s = settings;
  s.network = network_of(problem, s.network);
  Trainer trainer(problem, s);
  Trained out;
  out.network_params = trainer.P();
  Eigen::VectorXd& x = out.x;
  x = trainer.initial_point();

  // The waterfall's snapshots: the points only, its rows evaluated once training ends.
  std::vector<int> snap_iterations;
  std::vector<Eigen::VectorXd> snap_points;
  int iteration = 0, last_snapshot = -1;
  auto maybe_snapshot = [&](bool force) {
    if (!s.diagnostics) return;
    if (iteration == last_snapshot) {
      if (force) snap_points.back() = x;  // an optimiser may end off its last callback's point
      return;
    }
    if (force || iteration <= kDenseSnapshotIterations || iteration >= last_snapshot * kSnapshotGrowth) {
      snap_iterations.push_back(iteration);
      snap_points.push_back(x);
      last_snapshot = iteration;
    }
  };
  const bool vp = s.optimizer == Optimizer::varpro && s.varpro_iterations > 0 && trainer.least_squares();
  if (vp) trainer.use_linear_fields();  // the start's rows too: one set of features per point set
  maybe_snapshot(true);

  nn::Objective objective = [&](const Eigen::VectorXd& xx, Eigen::VectorXd& g) { return trainer.objective(xx, g); };
  bool stopped = false;  // by the convergence test, the budget or the observer: no further optimiser runs
  // Converged when the field itself stops moving: a criterion in the units the output is judged in,
  // where a relative loss change would keep polishing a residual far below anything visible.
  Eigen::MatrixXd last_values = trainer.grid_values(x);
  int quiet_windows = 0;
  // After each iteration of any optimiser: the time budget, then the observer.
  auto within_budget = [&] {
    if (s.max_seconds > 0 && seconds_since(started) > s.max_seconds) {
      out.capped = stopped = true;
      out.stop = kStopBudget;
      return false;
    }
    if (observer && !observer(iteration, x)) {
      stopped = true;
      out.stop = kStopObserver;
      return false;
    }
    return true;
  };
  nn::IterationCallback callback = [&](int, double) {
    ++iteration;
    maybe_snapshot(false);
    if (s.convergence > 0 && iteration % kConvergenceWindow == 0) {
      Eigen::MatrixXd now = trainer.grid_values(x);
      const double moved = (now - last_values).cwiseAbs().maxCoeff();
      last_values = std::move(now);
      quiet_windows = moved < s.convergence ? quiet_windows + 1 : 0;
      if (quiet_windows >= kConvergenceWindows) {
        out.converged = stopped = true;
        out.stop = kStopField;
        return false;
      }
    }
    return within_budget();
  };

  if (observer && !observer(0, x)) {
    stopped = true;
    out.stop = kStopObserver;
  }
  // An optimiser's own reason; a callback's stop already named its reason (field, budget, observer).
  auto ended = [&](const nn::OptimResult& r) {
    if (r.reason != nn::StopReason::callback) out.stop = stop_name(r.reason);
    if (r.reason == nn::StopReason::iterations) out.capped = true;
    if (r.reason == nn::StopReason::plateau || r.reason == nn::StopReason::optimality ||
        r.reason == nn::StopReason::converged_gradient)
      out.converged = true;
  };
  if (!stopped && s.adam_iterations > 0) {
    nn::AdamOptions ao;
    ao.iterations = s.adam_iterations;
    ao.learning_rate = s.adam_learning_rate;
    const nn::OptimResult r = nn::adam(objective, x, ao, callback);
    out.adam_iterations = r.iterations;
    out.evaluations += r.evaluations;
    out.failed = r.failed();
    if (r.reason != nn::StopReason::callback) out.stop = stop_name(r.reason);
  }
  if (!out.failed && !stopped && vp) {
    out.optimizer = Optimizer::varpro;
    nn::VarproOptions vo;
    vo.max_iterations = s.varpro_iterations;
    vo.tolerance = s.varpro_tolerance;
    vo.starts = s.varpro_starts;
    // The linear solve is the first iteration; the physics' Gauss-Newton steps follow.
    const nn::VarproResult r = trainer.varpro(x, vo, [&](int) {
      ++iteration;
      maybe_snapshot(false);
      return within_budget();
    });
    ++iteration;
    out.varpro_iterations = r.iterations + 1;
    out.evaluations += r.evaluations;
    out.failed = r.failed();
    ended(r);
  }
  const bool linear_lm = !vp && s.optimizer == Optimizer::lm && s.lm_iterations > 0 && trainer.least_squares();
  const bool lm = linear_lm || (!vp && s.optimizer == Optimizer::lm && s.lm_iterations > 0 && trainer.general_least_squares());
  if (!out.failed && !stopped && lm) {
    out.optimizer = Optimizer::lm;
    nn::LmOptions lo;
    lo.max_iterations = s.lm_iterations;
    lo.tolerance = s.lm_tolerance;
    lo.zero_loss = kRoundoffLoss;
    nn::OptimResult r;
    if (s.lm_output_layer && !linear_lm && trainer.output_layer_supported()) {
      // The output layer (in the features' directions) and the physics only; the hidden layers stay at x's.
      // A few hundred variables: the exact normal equations, whatever lm_cg_iterations says.
      Eigen::VectorXd z = trainer.start_output_layer(x);
      lo.initial_damping = kOutputLayerDamping;
      const nn::Residuals residuals = [&](const Eigen::VectorXd& zz, Eigen::VectorXd& rr, Eigen::MatrixXd* Jt) {
        return trainer.output_layer_residuals(zz, rr, Jt);
      };
      if (trainer.pointwise())
        lo.gram = [&](const Eigen::MatrixXd& Jt, Eigen::MatrixXd& G) { trainer.output_layer_gram(Jt, G); };
      r = nn::levenberg_marquardt(residuals, z, lo, [&](int i, double L) {
        trainer.expand(z, x);  // the callback reads the new iterate from x
        return callback(i, L);
      });
      trainer.expand(z, x);
    } else {
      lo.cg_iterations = s.lm_cg_iterations;
      lo.cg_tolerance = s.lm_cg_tolerance;
      if (lo.cg_iterations > 0) {
        lo.blocks = trainer.net().neuron_blocks();
        std::vector<int> physics(static_cast<std::size_t>(problem.model->num_params()));
        for (std::size_t i = 0; i < physics.size(); ++i) physics[i] = out.network_params + static_cast<int>(i);
        if (!physics.empty()) lo.blocks.push_back(std::move(physics));
      }
      const nn::Residuals residuals = [&](const Eigen::VectorXd& xx, Eigen::VectorXd& rr, Eigen::MatrixXd* Jt) {
        return linear_lm ? trainer.residuals(xx, rr, Jt) : trainer.general_residuals(xx, rr, Jt);
      };
      r = nn::levenberg_marquardt(residuals, x, lo, callback);
    }
    out.lm_iterations = r.iterations;
    out.evaluations += r.evaluations;
    out.failed = r.failed();
    ended(r);
  }
  if (!out.failed && !stopped && !lm && !vp && s.lbfgs_iterations > 0) {
    nn::LbfgsOptions lo;
    lo.max_iterations = s.lbfgs_iterations;
    lo.history = s.lbfgs_history;
    lo.relative_tolerance = s.lbfgs_tolerance;
    const nn::OptimResult r = nn::lbfgs(objective, x, lo, callback);
    out.lbfgs_iterations = r.iterations;
    out.evaluations += r.evaluations;
    out.failed = r.failed();
    if (r.reason != nn::StopReason::callback) out.stop = stop_name(r.reason);
    if (r.reason == nn::StopReason::iterations) out.capped = true;
  }
  maybe_snapshot(true);

  if (!snap_points.empty()) {
    // The last snapshot is x (forced above): its row holds the final losses.
    out.waterfall = trainer.waterfall(snap_iterations, snap_points, iteration, problem.column_times, &out.rms_residual);
    out.final_loss.names = out.waterfall.terms;
    out.final_loss.values = out.waterfall.history.back();
  } else {
    out.final_loss = trainer.losses_at(x);
    out.rms_residual = trainer.grid_rms_residual(x);
  }
  return out;
}

Field::Field(nn::Mlp net, Eigen::VectorXd params, std::shared_ptr<const KeyConstraint> constraint, bool use_network)
    : net_(std::move(net)), params_(std::move(params)), constraint_(std::move(constraint)), use_network_(use_network) {}

physics::Streams Field::evaluate(const Eigen::MatrixXd& points, int order) const {
  const int n = static_cast<int>(points.cols());
  if (n <= kFieldBlock) return evaluate_block(points, order);
  physics::Streams f;
  for (int at = 0; at < n; at += kFieldBlock) {
    const int m = std::min(kFieldBlock, n - at);
    const physics::Streams part = evaluate_block(points.middleCols(at, m), order);
    if (at == 0) f = physics::Streams(part.rows(), n, part.dims, part.order);
    for (int s = 0; s < part.count(); ++s) f.block(s).middleCols(at, m) = part.block(s);
  }
  return f;
}

physics::Streams Field::evaluate_block(const Eigen::MatrixXd& points, int order) const {
  const int dims = constraint_->dims();
  const auto table = constraint_->table(points);
  const Eigen::MatrixXd net_points = constraint_->network_points(points);
  const int net_n = static_cast<int>(net_points.cols());
  physics::Streams f;
  if (use_network_) {
    // Reused per thread: the bake evaluates curves many times, and fresh buffers (a forward's workspace is a
    // few hundred KB) are fresh pages to fault in on every call.
    thread_local nn::Workspace ws;
    thread_local Eigen::MatrixXd out;
    net_.evaluate(params_, net_input(net_points), order, ws, out);
    to_unit_derivatives(out, net_n, dims, order);
    constraint_->wrap(*table, out, order, &f);
  } else {
    const Eigen::MatrixXd N = Eigen::MatrixXd::Zero(constraint_->outputs(), physics::Streams::count(dims, order) * net_n);
    constraint_->wrap(*table, N, order, &f);
  }
  return f;
}

}  // namespace pinnbake::fit
