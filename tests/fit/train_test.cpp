// The generic trainer over models that are not the spring: a decay law y' = -lambda y behind the key
// ansatz (one input), and a transport law y_t + a y_u = 0 over two inputs behind a soft constraint, so the
// interface is exercised by something other than the model it was first written for.
#include "fit/train.h"

#include <gtest/gtest.h>

#include <sys/resource.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <set>

#include "fit/ansatz.h"
#include "fit/key_correction.h"
#include "fit/probe_check.h"

namespace pinnbake::fit {
namespace {

// y' + lambda y = 0 in the unit problem, lambda = exp(theta) learnable.
class Decay final : public physics::Model {
 public:
  explicit Decay(double lambda0) : lambda0_(lambda0) {}
  int inputs() const override { return 1; }
  int outputs() const override { return 3; }
  std::vector<std::string> terms() const override { return {"decay"}; }
  int num_params() const override { return 1; }
  std::vector<double> initial_params() const override { return {std::log(lambda0_)}; }
  physics::Evaluation evaluate(const physics::Streams& f, const double* theta, const std::vector<double>& w,
                               physics::Streams* df, double* dtheta) const override {
    const double lambda = std::exp(theta[0]);
    physics::Evaluation e;
    e.pointwise.setZero(1, f.n);
    double sum = 0, g = 0;
    for (int j = 0; j < f.n; ++j) {
      const Eigen::Vector3d r = f.d(0).col(j) + lambda * f.value().col(j);
      e.pointwise(0, j) = r.squaredNorm();
      sum += r.squaredNorm();
      if (!df) continue;
      const Eigen::Vector3d dr = w[0] * 2.0 / f.n * r;
      df->d(0).col(j) += dr;
      df->value().col(j) += lambda * dr;
      g += dr.dot(f.value().col(j)) * lambda;
    }
    e.terms = {sum / f.n};
    if (dtheta) dtheta[0] += g;
    return e;
  }

 private:
  double lambda0_;
};

// The decay with its least-squares form (r = y' + lambda y: stream coefficients lambda, 1, 0), so that
// variable projection trains it.
class LinearDecay final : public physics::Model {
 public:
  explicit LinearDecay(double lambda0) : decay_(lambda0) {}
  int inputs() const override { return 1; }
  int outputs() const override { return 3; }
  std::vector<std::string> terms() const override { return decay_.terms(); }
  int num_params() const override { return 1; }
  std::vector<double> initial_params() const override { return decay_.initial_params(); }
  physics::Evaluation evaluate(const physics::Streams& f, const double* theta, const std::vector<double>& w,
                               physics::Streams* df, double* dtheta) const override {
    return decay_.evaluate(f, theta, w, df, dtheta);
  }
  bool linear_residual(const physics::Streams& f, const double* theta, const std::vector<double>& w,
                       physics::LinearResidual* out) const override {
    const double lambda = std::exp(theta[0]), s = std::sqrt(w[0]);
    out->coef = {s * lambda, s, 0};
    out->r = s * (f.d(0) + lambda * f.value());
    const Eigen::MatrixXd d = s * lambda * f.value();  // d r / d theta
    out->dtheta = Eigen::Map<const Eigen::VectorXd>(d.data(), d.size());
    return true;
  }

 private:
  Decay decay_;
};

// y_t + a y_u = 0 over (t, u), a fixed; one output.
class Transport final : public physics::Model {
 public:
  int inputs() const override { return 2; }
  int outputs() const override { return 1; }
  std::vector<std::string> terms() const override { return {"transport", "smooth"}; }
  int num_params() const override { return 0; }
  std::vector<double> initial_params() const override { return {}; }
  physics::Evaluation evaluate(const physics::Streams& f, const double*, const std::vector<double>& w,
                               physics::Streams* df, double*) const override {
    physics::Evaluation e;
    e.pointwise.setZero(2, f.n);
    double s0 = 0, s1 = 0;
    for (int j = 0; j < f.n; ++j) {
      const double r = f.d(0)(0, j) + 0.5 * f.d(1)(0, j);
      const double q = f.dd(0)(0, j) - f.dd(1)(0, j);  // exercises the second-derivative blocks
      e.pointwise(0, j) = r * r;
      e.pointwise(1, j) = q * q;
      s0 += r * r;
      s1 += q * q;
      if (!df) continue;
      df->d(0)(0, j) += w[0] * 2 * r / f.n;
      df->d(1)(0, j) += w[0] * 0.5 * 2 * r / f.n;
      df->dd(0)(0, j) += w[1] * 2 * q / f.n;
      df->dd(1)(0, j) -= w[1] * 2 * q / f.n;
    }
    e.terms = {s0 / f.n, s1 / f.n};
    return e;
  }
};

// f = N over (t, u); keys are values at points (soft).
class SoftField final : public KeyConstraint {
 public:
  SoftField(Eigen::MatrixXd points, Eigen::RowVectorXd values) : points_(std::move(points)), values_(std::move(values)) {}
  int dims() const override { return 2; }
  int outputs() const override { return 1; }
  bool soft() const override { return true; }
  std::unique_ptr<Table> table(const Eigen::MatrixXd& p) const override {
    auto t = std::make_unique<Table>();
    t->n = static_cast<int>(p.cols());
    return t;
  }
  void wrap(const Table& t, const Eigen::MatrixXd& N, int order, physics::Streams* f) const override {
    f->n = t.n;
    f->dims = 2;
    f->order = order;
    f->data = N.leftCols(static_cast<Eigen::Index>(physics::Streams::count(2, order)) * t.n);
  }
  void adjoint(const Table&, const physics::Streams& df, Eigen::MatrixXd* dN) const override { *dN = df.data; }
  const Eigen::MatrixXd& key_points() const override { return points_; }
  double key_loss(const physics::Streams& f, double weight, physics::Streams* df, std::vector<double>* per_key) const override {
    const int K = static_cast<int>(points_.cols());
    if (per_key) per_key->assign(static_cast<std::size_t>(K), 0.0);
    double L = 0;
    for (int k = 0; k < K; ++k) {
      const double e = f.value()(0, k) - values_[k];
      L += e * e / K;
      if (df) df->value()(0, k) += weight * 2 * e / K;
      if (per_key) (*per_key)[static_cast<std::size_t>(k)] = e * e;
    }
    return L;
  }

 private:
  Eigen::MatrixXd points_;
  Eigen::RowVectorXd values_;
};

TrainProblem decay_problem(const physics::Model& model, const KeyConstraint& ansatz) {
  TrainProblem p;
  p.model = &model;
  p.constraint = &ansatz;
  p.collocation = Eigen::VectorXd::LinSpaced(40, 0, 1).transpose();
  p.grid = Eigen::VectorXd::LinSpaced(16, 0, 1).transpose();
  for (int c = 0; c < 16; ++c) p.column_times.push_back(c / 15.0);
  p.weights = {1};
  return p;
}

std::vector<UnitKey> decay_keys(double lambda) {
  const Eigen::Vector3d y0(1, -0.5, 0.25);
  UnitKey a, b;
  a.tau = 0;
  a.y = y0;
  b.tau = 1;
  b.y = y0 * std::exp(-lambda);
  return {a, b};
}

TEST(Train, LearnsTheDecayRateOfAnotherModel) {
  const double lambda = 1.7;
  const Decay model(0.5);  // started 3.4x too slow
  const Ansatz ansatz(decay_keys(lambda), KeyMode::exact);
  TrainSettings s;
  s.network = nn::MlpShape{1, 12, 2, 3};
  s.convergence = 0;
  s.lbfgs_iterations = 400;
  const Trained t = train(decay_problem(model, ansatz), s);
  ASSERT_FALSE(t.failed);
  EXPECT_NEAR(std::exp(t.x[t.network_params]), lambda, 0.01 * lambda);
  // The field against the analytic y0 e^{-lambda tau}.
  const Field field(nn::Mlp(s.network), t.x.head(t.network_params), std::make_shared<Ansatz>(ansatz), true);
  const Eigen::MatrixXd tau = Eigen::VectorXd::LinSpaced(101, 0, 1).transpose();
  const physics::Streams f = field.evaluate(tau, 1);
  const Eigen::Vector3d y0(1, -0.5, 0.25);
  double worst = 0;
  for (int j = 0; j < 101; ++j) worst = std::max(worst, (f.value().col(j) - y0 * std::exp(-lambda * tau(0, j))).norm());
  EXPECT_LE(worst, 1e-4);
  EXPECT_EQ(t.final_loss.names, (std::vector<std::string>{"decay", "keys", "total"}));
}

// Regression: only the translation curve evaluated long tracks in blocks; a rotation or rope curve over a
// 600,000-sample track put every sample in one network workspace (1.8 GB). Field::evaluate blocks now:
// 2.5 blocks of points agree with each point evaluated on its own, for the Ansatz and for the key
// correction (whose network also runs at the key times, once per block).
TEST(Field, EvaluatesAnyNumberOfPointsBlockByBlock) {
  const nn::MlpShape shape{1, 8, 2, 3};
  const nn::Mlp net(shape);
  Eigen::VectorXd params(net.num_params());
  net.init_params(7, params);
  const std::vector<UnitKey> keys = decay_keys(0.8);
  const int n = 2 * kFieldBlock + kFieldBlock / 2 + 3;
  const Eigen::MatrixXd tau = Eigen::VectorXd::LinSpaced(n, 0, 1).transpose();
  const std::vector<std::shared_ptr<const KeyConstraint>> constraints{
      std::make_shared<Ansatz>(keys, KeyMode::exact), std::make_shared<KeyCorrection>(keys)};
  for (const auto& c : constraints) {
    const Field field(nn::Mlp(shape), params, c, true);
    const physics::Streams all = field.evaluate(tau, 2);
    ASSERT_EQ(all.n, n);
    ASSERT_EQ(all.data.cols(), 3 * n);
    double worst = 0;
    for (int j = 0; j < n; j += 97) {
      const physics::Streams one = field.evaluate(tau.col(j), 2);
      for (int s = 0; s < 3; ++s) worst = std::max(worst, (all.block(s).col(j) - one.block(s).col(0)).cwiseAbs().maxCoeff());
    }
    const physics::Streams last = field.evaluate(tau.col(n - 1), 2);
    for (int s = 0; s < 3; ++s) worst = std::max(worst, (all.block(s).col(n - 1) - last.block(s).col(0)).cwiseAbs().maxCoeff());
    EXPECT_LE(worst, 1e-12);
  }
}

// The bug's own size: 600,000 times at order 2 in one call. Per block, the peak memory grows by the output
// (43 MB) and one block's workspace: 45 MB measured, 308 MB under AddressSanitizer, whose quarantine keeps
// up to 256 MB of freed blocks; in one piece it grew by 2,509 MB. ctest runs each test in its own process,
// so the peak before the call is this test's.
constexpr double kLongTrackMemoryBoundMb = 600;  // MB: above ASan's 308, a quarter of the bug's 2,509

long peak_rss_kb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_maxrss;
}

TEST(Field, LongTrackEvaluationStaysWithinMemory) {
  const nn::MlpShape shape{1, 16, 5, 3};
  const nn::Mlp net(shape);
  Eigen::VectorXd params(net.num_params());
  net.init_params(3, params);
  const Field field(net, params, std::make_shared<KeyCorrection>(decay_keys(0.8)), true);
  const Eigen::MatrixXd tau = Eigen::VectorXd::LinSpaced(600000, 0, 1).transpose();
  const long before = peak_rss_kb();
  const physics::Streams f = field.evaluate(tau, 2);
  const double grew_mb = (peak_rss_kb() - before) / 1024.0;
  std::printf("  peak memory grew by %.0f MB for 600,000 points\n", grew_mb);
  EXPECT_TRUE(f.data.allFinite());
  EXPECT_LT(grew_mb, kLongTrackMemoryBoundMb);
}

TEST(Train, WaterfallNamesTheModelsTerms) {
  const Decay model(1.0);
  const Ansatz ansatz(decay_keys(1.0), KeyMode::exact);
  TrainSettings s;
  s.network = nn::MlpShape{1, 8, 2, 3};
  s.lbfgs_iterations = 30;
  const Trained t = train(decay_problem(model, ansatz), s);
  const Waterfall& w = t.waterfall;
  EXPECT_EQ(w.terms, (std::vector<std::string>{"decay", "keys", "total"}));
  ASSERT_EQ(w.planes.size(), 3u);
  EXPECT_EQ(w.planes[0].size(), static_cast<std::size_t>(w.rows() * w.columns()));
  EXPECT_EQ(w.columns(), 16);
  EXPECT_EQ(w.history.back(), t.final_loss.values);
  EXPECT_LT(w.history.back()[0], w.history.front()[0]);
}

// Variable projection's waterfall rows are evaluated once training ends, the snapshots sharing its hidden
// layer in one product: each row's total is the objective (the network's own forward, another path) at
// the point the observer saw at the row's iteration. Path: trained (varpro).
TEST(Train, VarproWaterfallRowsAreTheLossesAtTheirIterations) {
  const LinearDecay model(0.4);  // the keys' decay is 1.6
  const KeyCorrection correction(decay_keys(1.6));
  TrainSettings s;
  s.network = nn::MlpShape{1, 12, 1, 3};
  s.optimizer = Optimizer::varpro;
  s.convergence = 0;
  std::map<int, Eigen::VectorXd> seen;
  const TrainObserver watch = [&](int iteration, const Eigen::VectorXd& x) {
    seen[iteration] = x;
    return true;
  };
  const TrainProblem p = decay_problem(model, correction);
  const Trained t = train(p, s, watch);
  ASSERT_FALSE(t.failed);
  ASSERT_EQ(t.optimizer, Optimizer::varpro);
  const Waterfall& w = t.waterfall;
  ASSERT_EQ(w.rows(), kDiagnosticRows);
  std::set<int> distinct(w.iterations.begin(), w.iterations.end());
  ASSERT_GE(distinct.size(), 4u);  // several snapshots in the one product
  const ObjectiveProbe probe = objective_probe(p, s);
  for (int r = 0; r < w.rows(); ++r) {
    const int it = w.iterations[static_cast<std::size_t>(r)];
    const Eigen::VectorXd& x = r + 1 == w.rows() ? t.x : seen.at(it);
    // The two evaluations of the field agree to its round-off: the residual's to ~1e-14 of it absolute,
    // the total's relative error growing as the loss falls.
    const double total = probe.f(x, nullptr);
    EXPECT_NEAR(w.history[static_cast<std::size_t>(r)].back(), total, 2e-11 * total + 1e-14 * std::sqrt(total))
        << "row " << r << ", iteration " << it;
  }
  EXPECT_LT(w.history.back().back(), 1e-3 * w.history.front().back());
  // The final losses (taken from the last row) against the objective at the final point.
  const double final_total = probe.f(t.x, nullptr);
  EXPECT_NEAR(t.final_loss.values.back(), final_total, 2e-11 * final_total + 1e-14 * std::sqrt(final_total));
}

TEST(Train, IterationCapIsReported) {
  const Decay model(1.0);
  const Ansatz ansatz(decay_keys(2.0), KeyMode::exact);
  TrainSettings s;
  s.network = nn::MlpShape{1, 8, 2, 3};
  s.convergence = 0;
  s.lbfgs_tolerance = 0;
  s.lbfgs_iterations = 7;
  const Trained t = train(decay_problem(model, ansatz), s);
  EXPECT_EQ(t.lbfgs_iterations, 7);
  EXPECT_TRUE(t.capped);
  EXPECT_FALSE(t.converged);
  EXPECT_EQ(t.stop, kStopIterations);
}

// Each way training ends is named, by the optimiser's reason or the trainer's own stop: the field's
// convergence, the time budget, the observer; and without an optimiser, nothing.
TEST(Train, StopIsNamedByWhatEndedTraining) {
  const Decay model(1.0);
  const Ansatz ansatz(decay_keys(2.0), KeyMode::exact);
  TrainSettings s;
  s.network = nn::MlpShape{1, 8, 2, 3};
  s.lbfgs_iterations = 100000;
  s.convergence = 1e-3;
  EXPECT_EQ(train(decay_problem(model, ansatz), s).stop, kStopField);
  s.convergence = 0;
  s.lbfgs_tolerance = 1e-3;
  EXPECT_EQ(train(decay_problem(model, ansatz), s).stop, kStopPlateau);
  s.lbfgs_tolerance = 0;
  s.max_seconds = 1e-9;
  const Trained budget = train(decay_problem(model, ansatz), s);
  EXPECT_EQ(budget.stop, kStopBudget);
  EXPECT_TRUE(budget.capped);
  s.max_seconds = 0;
  EXPECT_EQ(train(decay_problem(model, ansatz), s, [](int it, const Eigen::VectorXd&) { return it < 3; }).stop, kStopObserver);
  s.lbfgs_iterations = 0;
  EXPECT_EQ(train(decay_problem(model, ansatz), s).stop, "");
}

// A chain's stop is its least converged window's, in kStops' order; no training yields to any.
TEST(Train, LeastConvergedOfTwoStopsIsTheLaterInTheirOrder) {
  EXPECT_EQ(least_converged("", kStopOptimality), kStopOptimality);
  EXPECT_EQ(least_converged(kStopOptimality, ""), kStopOptimality);
  EXPECT_EQ(least_converged(kStopOptimality, kStopField), kStopField);
  EXPECT_EQ(least_converged(kStopPlateau, kStopField), kStopPlateau);
  EXPECT_EQ(least_converged(kStopIterations, kStopPlateau), kStopIterations);
  EXPECT_EQ(least_converged(kStopBudget, kStopNonFinite), kStopNonFinite);
  EXPECT_EQ(least_converged(kStopNonFinite, "unknown"), "unknown");
}

// zero_output: the network starts at N = 0 (only its last layer's weights are zero, so it still
// trains): the field at the starting point is the constraint's own curve, here the decay keys'
// interpolant of the key correction.
TEST(Train, ZeroOutputStartsTheFieldOnTheConstraintAndStillTrains) {
  const Decay model(1.0);
  const auto keys = decay_keys(2.0);
  const auto constraint = std::make_shared<KeyCorrection>(keys);
  const TrainProblem problem = decay_problem(model, *constraint);
  TrainSettings s;
  s.network = nn::MlpShape{1, 8, 2, 3};
  s.zero_output = true;
  const Eigen::VectorXd x0 = initial_point(problem, s);
  const nn::Mlp net(s.network);
  const Eigen::VectorXd at = Eigen::VectorXd::LinSpaced(9, 0, 1);
  const physics::Streams start = Field(net, x0.head(net.num_params()), constraint, true).evaluate(at.transpose(), 2);
  const physics::Streams alone = Field(net, x0.head(net.num_params()), constraint, false).evaluate(at.transpose(), 2);
  EXPECT_EQ(start.data, alone.data);
  s.zero_output = false;
  EXPECT_NE(Field(net, initial_point(problem, s).head(net.num_params()), constraint, true).evaluate(at.transpose(), 2).data, alone.data);
  s.zero_output = true;
  const Trained t = train(problem, s);
  EXPECT_GT(t.lbfgs_iterations, 0);
  EXPECT_LT(t.final_loss.get("decay"), 1e-3 * model.evaluate(start, model.initial_params().data(), {1.0}, nullptr, nullptr).terms[0]);
}

TEST(Train, GradientOfAOneInputModelMatchesFiniteDifferences) {
  const Decay model(0.8);
  const Ansatz ansatz(decay_keys(1.2), KeyMode::soft);
  TrainProblem p = decay_problem(model, ansatz);
  p.key_weight = 0.3;
  TrainSettings s;
  s.network = nn::MlpShape{1, 6, 2, 3};
  const ObjectiveProbe probe = objective_probe(p, s);
  EXPECT_EQ(probe.x0.size(), probe.network_params + 1);
  EXPECT_LE(test::worst_gradient_error(probe), 1e-6);
}

TEST(Train, GradientOfATwoInputModelMatchesFiniteDifferences) {
  const Transport model;
  Eigen::MatrixXd kp(2, 3);
  kp << 0, 0.5, 1, 0.2, 0.9, 0.4;
  const SoftField con(kp, Eigen::RowVector3d(0.3, -0.2, 0.7));
  TrainProblem p;
  p.model = &model;
  p.constraint = &con;
  Eigen::MatrixXd pts(2, 12);
  for (int j = 0; j < 12; ++j) pts.col(j) << (j % 4) / 3.0, (j / 4) / 2.0;
  p.collocation = pts;
  p.grid = pts;
  for (int j = 0; j < 12; ++j) p.grid_column.push_back(j % 4);  // columns = t, summed over u
  p.column_times = {0, 1, 2, 3};
  p.weights = {1, 0.1};
  p.key_weight = 1;
  TrainSettings s;
  s.network = nn::MlpShape{2, 6, 2, 1};
  EXPECT_LE(test::worst_gradient_error(objective_probe(p, s)), 1e-6);
  s.lbfgs_iterations = 5;
  const Trained t = train(p, s);
  EXPECT_EQ(t.waterfall.columns(), 4);
  EXPECT_EQ(t.waterfall.terms, (std::vector<std::string>{"transport", "smooth", "keys", "total"}));
}

TEST(Train, MismatchedModelAndConstraintAreRefused) {
  const Transport model;  // two inputs
  const Ansatz ansatz(decay_keys(1.0), KeyMode::exact);  // one input
  TrainProblem p;
  p.model = &model;
  p.constraint = &ansatz;
  p.weights = {1, 1};
  EXPECT_ANY_THROW(train(p, TrainSettings{}));
}

}  // namespace
}  // namespace pinnbake::fit
