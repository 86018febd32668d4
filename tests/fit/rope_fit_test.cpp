#include "fit/rope_fit.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "fit/probe_check.h"
#include "fit/rope_chain.h"
#include "test_util.h"

namespace pinnbake::fit {
namespace {

using test::kLength;
using test::kNodes;
using test::test_chain;

// The test chain with a key below the top, and settings that learn its wave speed and damping on few points.
RopeProblem keyed_below_top() {
  RopeProblem p = test_chain();
  p.keys = {{kNodes - 1, 0.2, Eigen::Vector3d(0.01, 0.26, 0.002)}};
  return p;
}
RopeSettings learning_settings() {
  RopeSettings s;
  s.points = 8;
  s.learn_wave_speed = s.learn_damping = true;
  return s;
}

TEST(RopeFit, ObjectiveGradientMatchesFiniteDifferences) {
  RopeSettings s;
  s.points = 8;
  const ObjectiveProbe probe = rope_objective(test_chain(), s);
  // Away from the start point, whose zero output layer (the baseline) zeroes the hidden layers' gradients.
  Eigen::VectorXd x0 = probe.x0;
  for (int k = 0; k < x0.size(); ++k) x0[k] += 0.05 * std::sin(1.7 * k + 0.3);
  Eigen::VectorXd g;
  probe.f(x0, &g);
  const double h = 1e-6;
  for (int k = 0; k < x0.size(); k += 7) {
    Eigen::VectorXd xp = x0, xm = x0;
    xp[k] += h;
    xm[k] -= h;
    const double fd = (probe.f(xp, nullptr) - probe.f(xm, nullptr)) / (2 * h);
    EXPECT_LT(std::abs(g[k] - fd), 1e-6 * std::max({std::abs(fd), std::abs(g[k]), 1e-3 * g.cwiseAbs().maxCoeff()})) << "x[" << k << "]";
  }
}

// With the wave speed and damping learned and keys below the top (exact and soft): every coordinate, the
// two physical parameters last.
// The windows' Levenberg-Marquardt residuals (physics::Rope::least_squares through the window's linear map
// and the network's Jacobian, fit/train.cpp): their squared norm is the objective, 2 J^T R its gradient, and J
// the residuals' derivative, with a key below the top and the learned parameters.
// Fails when a free node's Ansatz, a tension row or the top's prescribed rows are mapped wrong, or a stream
// block is taken from the wrong column.
TEST(RopeFit, LeastSquaresResidualsMatchTheObjective) {
  RopeProblem p = keyed_below_top();
  RopeSettings s = learning_settings();
  EXPECT_LT(test::worst_residual_error(rope_objective(p, s)), 1e-6);
  s.keys = KeyMode::soft;  // a penalty outside the form: no residuals
  EXPECT_FALSE(rope_objective(p, s).residuals);
}

// The output-layer Gauss-Newton's form (TrainSettings::lm_output_layer, the windows' default) away from its
// start: its residuals' Jacobian against central differences, and the normal matrix the optimiser is given,
// summed per residual row over the outputs the row touches, against J^T J formed densely from the same
// Jacobian. Fails if a row's outputs were missed (their blocks of G then stay 0) or a block landed in the
// wrong place.
void expect_gram_is_the_dense_one(const ObjectiveProbe& probe) {
  ASSERT_TRUE(probe.output_layer_residuals);
  ASSERT_TRUE(probe.output_layer_gram);
  Eigen::VectorXd z = probe.z0;
  for (Eigen::Index k = 0; k < z.size(); ++k) z[k] += 0.05 * std::sin(1.3 * k + 0.2);
  Eigen::VectorXd R;
  Eigen::MatrixXd Jt;
  ASSERT_TRUE(probe.output_layer_residuals(z, R, &Jt));
  ASSERT_EQ(Jt.rows(), z.size());
  ASSERT_EQ(Jt.cols(), R.size());
  for (int d = 0; d < 6; ++d) {  // directional derivatives, as test::worst_residual_error takes them
    Eigen::VectorXd v(z.size()), Rp, Rm;
    for (Eigen::Index i = 0; i < z.size(); ++i) v[i] = std::sin(2.3 * static_cast<double>(i) * (d + 1) + 0.7 * d);
    // Larger than the weights' step: a unit of z moves the residuals far more than a weight does, so
    // round-off over h dominates below 1e-5.
    const double h = 1e-4;
    ASSERT_TRUE(probe.output_layer_residuals(z + h * v, Rp, nullptr));
    ASSERT_TRUE(probe.output_layer_residuals(z - h * v, Rm, nullptr));
    const Eigen::VectorXd Jv = Jt.transpose() * v;
    EXPECT_LT(((Rp - Rm) / (2 * h) - Jv).norm() / Jv.norm(), 1e-6) << "direction " << d;
  }
  Eigen::MatrixXd G;
  probe.output_layer_gram(Jt, G);
  const Eigen::MatrixXd dense = Jt * Jt.transpose();
  ASSERT_EQ(G.rows(), dense.rows());
  ASSERT_EQ(G.cols(), dense.cols());
  EXPECT_LT((G - dense).cwiseAbs().maxCoeff(), 1e-12 * dense.cwiseAbs().maxCoeff());
  EXPECT_EQ((G.array() != 0).count(), (dense.array() != 0).count());  // the same nonzero pattern
}

// With the wave speed and damping learned and a key below the top.
TEST(RopeFit, OutputLayerNormalMatrixIsTheDenseOne) {
  expect_gram_is_the_dense_one(rope_objective(keyed_below_top(), learning_settings()));
}

// Regression (found by the fuzzer under UBSan): a collider the chain never reaches gives its contact row
// an all-zero Jacobian, and with no physical parameter learned that row kind touches no column of the
// normal matrix; its rank update then ran on an empty block (Eigen reads through a null pointer there).
TEST(RopeFit, NormalMatrixWithAColliderOutOfReachAndNothingLearned) {
  std::shared_ptr<physics::SpringBoneChain> bones;
  RopeProblem p = test::keyed_past_a_sphere(&bones);
  bones->colliders[0].offset = Eigen::Vector3d(10, 10, 10);
  p.keys.clear();
  RopeSettings s;
  s.points = 8;
  s.learn_wave_speed = s.learn_damping = false;
  expect_gram_is_the_dense_one(rope_objective(p, s));
}

// Regression: the window's adjoint took the tensions' gradient from the streams' last rows, which on a
// forced chain (VRM's spring bones: their accelerations) or one with colliders are prescribed rows after
// the tensions, so the tensions' gradient was zero and the gradient far off the differences. A
// forced chain keyed past a sphere, its wave speed and damping learned: the gradient, the least-squares
// form and the output layer's normal matrix against central differences.
TEST(RopeFit, ForcedChainWithAColliderHasTheTensionsGradient) {
  std::shared_ptr<physics::SpringBoneChain> bones;
  const RopeProblem p = test::keyed_past_a_sphere(&bones);
  ASSERT_TRUE(p.external);
  const ObjectiveProbe probe = rope_objective(p, learning_settings());
  EXPECT_LT(test::worst_gradient_error(probe), 1e-5);
  EXPECT_LT(test::worst_residual_error(probe), 1e-6);
  expect_gram_is_the_dense_one(probe);
}

TEST(RopeFit, ObjectiveGradientWithLearnedParametersMatchesFiniteDifferences) {
  RopeProblem p = keyed_below_top();
  RopeSettings s = learning_settings();
  for (KeyMode mode : {KeyMode::exact, KeyMode::soft}) {
    s.keys = mode;
    const ObjectiveProbe probe = rope_objective(p, s);
    ASSERT_EQ(probe.x0.size(), probe.network_params + 2);
    EXPECT_LT(test::worst_gradient_error(probe), 1e-6) << to_string(mode);
  }
}

// The fit's own physics, which following the integrator (the fit's baseline and the distance's oracle)
// does not give by itself: the window-mean momentum loss is the mean squared residual in units of g, so
// 1e-4 is an RMS residual of 1 % of g at the collocation points; the constitutive loss is kc^2 times the
// mean squared strain miss. The windows without the baseline reach 2.3e-4 and 1.0e-3 (bench/README.md).
constexpr double kMaxMomentumLoss = 1e-4, kMaxConstitutiveLoss = 1e-4;

// The report's windows: equal windows no longer than RopeSettings::window that tile the clip in order, each
// trained, none stopped by its cap or the budget, and the chain's stop their least converged one.
void expect_windows_reported(const FitReport& r, const RopeProblem& p, const RopeSettings& s) {
  const double clip = p.end_time - p.start_time;
  const auto count = static_cast<std::size_t>(std::ceil(clip / s.window - 1e-9));
  ASSERT_EQ(r.windows.size(), count);
  std::string least;
  for (std::size_t w = 0; w < count; ++w) {
    const WindowStop& ws = r.windows[w];
    EXPECT_NEAR(ws.start, p.start_time + clip * static_cast<double>(w) / static_cast<double>(count), 1e-12) << w;
    EXPECT_NEAR(ws.end, p.start_time + clip * static_cast<double>(w + 1) / static_cast<double>(count), 1e-12) << w;
    EXPECT_GT(ws.iterations, 0) << w;
    EXPECT_NE(std::find(std::begin(kStops), std::end(kStops), ws.stop), std::end(kStops)) << w << ": " << ws.stop;
    EXPECT_NE(ws.stop, kStopIterations) << w;
    EXPECT_NE(ws.stop, kStopBudget) << w;
    least = least_converged(least, ws.stop);
  }
  EXPECT_EQ(r.stop, least);
}

void expect_acceptance(const RopeProblem& p, const RopeSettings& s) {
  const RopeFit fit = fit_rope(p, s);
  ASSERT_TRUE(fit.curve) << fit.report.message;
  // The top on its motion.
  std::vector<double> times;
  for (int j = 0; j <= 60; ++j) times.push_back(2.0 * j / 60);
  std::vector<std::vector<Eigen::Vector3d>> pos;
  fit.curve->evaluate(times, &pos);
  double top_miss = 0;
  for (std::size_t j = 0; j < times.size(); ++j) {
    Eigen::Vector3d x, v;
    p.top(times[j], &x, &v);
    top_miss = std::max(top_miss, (pos[j][0] - x).norm());
  }
  std::printf("rope c=%g inext=%d: %.3f s, %d its, distance %.3f %% of length, stretch %.2f %%, lag %.4f s vs %.4f s, top %.2g m, key %.2g m, "
              "momentum %.2g, constitutive %.2g\n",
              s.wave_speed, s.inextensible, fit.report.seconds, fit.report.lbfgs_iterations, 100 * fit.integrator_distance / kLength,
              100 * fit.max_stretch, fit.lag, fit.integrator_lag, top_miss, fit.report.max_key_miss, fit.report.final_loss.get("momentum"),
              fit.report.final_loss.get("constitutive"));
  EXPECT_LT(top_miss, 1e-6);
  EXPECT_LT(fit.integrator_distance, 0.015 * kLength);
  EXPECT_LT(fit.max_stretch, 0.035);
  EXPECT_NEAR(fit.lag, fit.integrator_lag, 0.1 * fit.integrator_lag);
  EXPECT_LT(fit.report.final_loss.get("momentum"), kMaxMomentumLoss);
  EXPECT_LT(fit.report.final_loss.get("constitutive"), kMaxConstitutiveLoss);
  EXPECT_FALSE(fit.report.capped);
  expect_windows_reported(fit.report, p, s);
}

// Figures measured at the defaults (1 core): c = 50 m/s 0.030 % of the length, c = 150 m/s 0.011 %,
// inextensible 0.012 % (0.65, 0.33 and 0.41 % without the baseline); the acceptance bound is 1.5 %. With
// the baseline every window stops on its own before the iteration cap.
TEST(RopeFit, SwingingChainFollowsTheIntegrator) { expect_acceptance(test_chain(), RopeSettings{}); }

TEST(RopeFit, StiffChainFollowsTheIntegrator) {
  RopeSettings s;
  s.wave_speed = 150;
  expect_acceptance(test_chain(), s);
}

TEST(RopeFit, InextensibleChainFollowsTheIntegrator) {
  RopeSettings s;
  s.inextensible = true;
  expect_acceptance(test_chain(), s);
}

// The bottom node keyed twice, 5 cm beside where the free chain would be: the keys hold to rounding and
// the chain stays within the stretch bound getting there (measured 2.8 %).
TEST(RopeFit, KeyedBottomMeetsItsKeys) {
  RopeProblem p = test_chain();
  const RopeSettings s;
  const double t1 = 0.9, t2 = 1.6, d = 0.05;
  const auto ref = integrate_rope(p, s, {t1, t2});
  p.keys = {{kNodes - 1, t1, ref[0].back() + Eigen::Vector3d(d, 0, 0)},
            {kNodes - 1, t2, ref[1].back() + Eigen::Vector3d(-d, 0, 0.4 * d)}};
  const RopeFit fit = fit_rope(p, s);
  ASSERT_TRUE(fit.curve) << fit.report.message;
  std::printf("keyed bottom: key miss %.2g m, stretch %.2f %%, distance %.2f %%\n", fit.report.max_key_miss,
              100 * fit.max_stretch, 100 * fit.integrator_distance / kLength);
  EXPECT_LT(fit.report.max_key_miss, 1e-6);
  EXPECT_LT(fit.max_stretch, 0.035);
}

// Keys on `nodes` every `dt` from the integrator's chain at `truth` (wave speed, damping).
RopeProblem keyed_by_integrator(const RopeSettings& truth, const std::vector<int>& nodes, double dt) {
  RopeProblem p = test_chain();
  std::vector<double> kt;
  for (double t = dt; t <= p.end_time + 1e-9; t += dt) kt.push_back(t);
  const auto ref = integrate_rope(p, truth, kt);
  for (std::size_t j = 0; j < kt.size(); ++j)
    for (int i : nodes) p.keys.push_back({i, kt[j], ref[j][static_cast<std::size_t>(i)]});
  return p;
}

// The largest distance over nodes and 120 frames per second between the fitted chain and the integrator
// at `truth` (the chain that generated the keys), world units.
double distance_to(const RopeFit& fit, const RopeProblem& p, const RopeSettings& truth) {
  std::vector<double> times;
  const int frames = static_cast<int>(std::lround(120 * (p.end_time - p.start_time)));
  for (int j = 0; j <= frames; ++j) times.push_back(p.start_time + (p.end_time - p.start_time) * j / frames);
  std::vector<std::vector<Eigen::Vector3d>> pos;
  fit.curve->evaluate(times, &pos);
  const auto ref = integrate_rope(p, truth, times);
  double d = 0;
  for (std::size_t j = 0; j < times.size(); ++j)
    for (int i = 0; i < kNodes; ++i) d = std::max(d, (pos[j][static_cast<std::size_t>(i)] - ref[j][static_cast<std::size_t>(i)]).norm());
  return d;
}

// The learning chains below: keys every 0.125 s on every node below the top from the integrator at
// 30 m/s, 2/s (the truth), the fit started at 50 m/s, 1/s, both learned.
RopeSettings learning_truth() {
  RopeSettings truth;
  truth.wave_speed = 30;
  truth.damping = 2;
  return truth;
}
RopeSettings learning_fit(KeyMode keys) {
  RopeSettings s;
  s.wave_speed = 50;
  s.damping = 1;
  s.learn_wave_speed = s.learn_damping = true;
  s.keys = keys;
  return s;
}

// Path: learned wave speed and damping, exact keys; each window's parameters start at the integrator's
// least-squares fit to its keys (shoot_parameters), then the window (by default Gauss-Newton on the output
// layer, RopeSettings::lm_output_layer) trains the network and the parameters from the integrator at those
// values. The keys are off the start's path: the integrator at the start values
// is 13.8 % of the chain length from the fit (checked), so keeping the start values fails every bound.
// Independent truth: the integrator that made the keys. Fails with shoot_parameters skipped
// (`if (s.shoot_parameters)` never taken: L-BFGS alone reached 2.0049/s with windows at the cap).
TEST(RopeFit, LearnsWaveSpeedAndDampingFromKeysBelowTheTop) {
  const RopeSettings truth = learning_truth(), s = learning_fit(KeyMode::exact);
  const RopeProblem p = keyed_by_integrator(truth, {1, 2, 3, 4, 5, 6, 7}, 0.125);
  const RopeFit fit = fit_rope(p, s);
  ASSERT_TRUE(fit.curve) << fit.report.message;
  const Parameter* c = fit.report.parameter("wave_speed");
  const Parameter* g = fit.report.parameter("damping");
  ASSERT_TRUE(c && g);
  RopeSettings start = s;
  start.learn_wave_speed = start.learn_damping = false;
  const double d = distance_to(fit, p, truth), off_start = distance_to(fit, p, start);
  std::printf("learned c = %.4f m/s (truth 30, start 50), gamma = %.4f /s (truth 2, start 1): %.2f s, %d its, key miss %.2g m, "
              "stretch %.2f %%, %.4f %% from the truth, %.2f %% from the start's integrator\n",
              c->value[0], g->value[0], fit.report.seconds, fit.report.lbfgs_iterations, fit.report.max_key_miss, 100 * fit.max_stretch,
              100 * d / kLength, 100 * off_start / kLength);
  EXPECT_TRUE(c->learned);
  EXPECT_TRUE(g->learned);
  EXPECT_NEAR(c->value[0], truth.wave_speed, 0.015);
  EXPECT_NEAR(g->value[0], truth.damping, 0.002);
  EXPECT_LT(fit.report.max_key_miss, 1e-6);
  EXPECT_LT(d, 0.00015 * kLength);
  EXPECT_GT(off_start, 0.05 * kLength);
  EXPECT_FALSE(fit.report.capped);
  EXPECT_LT(fit.report.final_loss.get("momentum"), kMaxMomentumLoss);
}

// The default windows (RopeSettings::optimizer lm with lm_output_layer: Gauss-Newton on the output layer
// and the learned physics) end because they converged: on the optimality test (the step's predicted
// reduction below lm_tolerance of the loss), not at a cap, a time budget or the loss-plateau rule, on the
// swinging chain and on the learning chain keyed on every node. Every window says so
// (the report's windows), no L-BFGS iteration runs, and the steps are few. Fails when the trainer
// leaves the form (L-BFGS runs), or a window ends otherwise: a wrong Jacobian or Gram (its sparse
// assembly dropping a term) keeps the prediction off the actual reduction, and the steps stall.
TEST(RopeFit, DefaultWindowsStopOnTheOptimalityTest) {
  for (bool learning : {false, true}) {
    const RopeProblem p = learning ? keyed_by_integrator(learning_truth(), {1, 2, 3, 4, 5, 6, 7}, 0.125) : test_chain();
    const RopeSettings s = learning ? learning_fit(KeyMode::exact) : RopeSettings{};
    const RopeFit fit = fit_rope(p, s);
    ASSERT_TRUE(fit.curve) << fit.report.message;
    const auto& ws = fit.report.windows;
    const auto windows = static_cast<int>(ws.size());
    const auto optimal = static_cast<int>(std::count_if(ws.begin(), ws.end(), [](const WindowStop& w) { return w.stop == kStopOptimality; }));
    std::printf("default windows%s: %d of %d on the optimality test, %d lm its, %d lbfgs its, %.3f s\n", learning ? " (learning)" : "",
                optimal, windows, fit.report.lm_iterations, fit.report.lbfgs_iterations, fit.report.seconds);
    EXPECT_EQ(fit.report.optimizer, "levenberg-marquardt") << learning;
    EXPECT_EQ(fit.report.lbfgs_iterations, 0) << learning;
    EXPECT_GT(windows, 0) << learning;
    EXPECT_EQ(optimal, windows) << learning;
    EXPECT_LE(fit.report.lm_iterations, 10 * windows) << learning;
    EXPECT_FALSE(fit.report.capped) << learning;
  }
}

// Path: as the test above with the windows trained by Levenberg-Marquardt over every weight
// (RopeSettings::optimizer lm, lm_output_layer false, its trust-region steps by Steihaug's conjugate
// gradients): the values are learned as closely, no
// L-BFGS iteration runs and no window caps: each ends on lm's own stop after a few steps (measured: 86
// iterations for the 16 windows, 30.0034 m/s, 1.99983/s, 0.0030 % from the truth). Fails when the trainer
// leaves the least-squares form (L-BFGS runs), a window runs to its cap, or the Jacobian (taken point by
// point through the window's map) is wrong enough to stall or misdirect the steps (the values then miss
// the truth).
TEST(RopeFit, LevenbergMarquardtLearnsWaveSpeedAndDampingFromKeysBelowTheTop) {
  // Iterations per window well below RopeSettings::lm_iterations (100): the windows stop on the test.
  constexpr int kLmItersPerWindow = 10;
  constexpr int kWindows = 16;  // 2 s of keys every 0.125 s
  const RopeSettings truth = learning_truth();
  RopeSettings s = learning_fit(KeyMode::exact);
  s.optimizer = Optimizer::lm;
  s.lm_output_layer = false;
  const RopeProblem p = keyed_by_integrator(truth, {1, 2, 3, 4, 5, 6, 7}, 0.125);
  const RopeFit fit = fit_rope(p, s);
  ASSERT_TRUE(fit.curve) << fit.report.message;
  const double d = distance_to(fit, p, truth);
  std::printf("lm learned c = %.4f m/s, gamma = %.5f /s: %.2f s, %d lm its, capped %d, %.4f %% from the truth\n",
              fit.report.value("wave_speed"), fit.report.value("damping"), fit.report.seconds, fit.report.lm_iterations,
              fit.report.capped, 100 * d / kLength);
  EXPECT_EQ(fit.report.optimizer, "levenberg-marquardt");
  EXPECT_EQ(fit.report.lbfgs_iterations, 0);
  EXPECT_GT(fit.report.lm_iterations, 0);
  EXPECT_LT(fit.report.lm_iterations, kLmItersPerWindow * kWindows);
  EXPECT_FALSE(fit.report.capped);
  EXPECT_NEAR(fit.report.value("wave_speed"), truth.wave_speed, 0.015);
  EXPECT_NEAR(fit.report.value("damping"), truth.damping, 0.002);
  EXPECT_LT(fit.report.max_key_miss, 1e-6);
  EXPECT_LT(d, 0.00015 * kLength);
  EXPECT_LT(fit.report.final_loss.get("momentum"), kMaxMomentumLoss);
}

// Path: trained, learned wave speed and damping, exact keys on one or two nodes below the top (the bottom;
// the middle and the bottom) every 0.125 s from the truth integrator, the fit started at 50 m/s, 1/s. No
// window's keys cover every node, so the chain's values start at the integrator's least-squares fit to
// every key of the clip from its start (shoot_clip), and every window holds them and trains the network
// alone on the integrator at those values. Independent truth: the integrator that made the keys; the fit
// must recover its c and gamma and follow it between the keys. Measured (bottom; middle + bottom):
// 30.0138, 30.0127 m/s (the shooting integrator is RK4, the keys' Verlet), 2.00015, 2.00012/s, 0.012 % and 0.004 %
// of the length from the truth, 1,940 and 1,600 iterations, no window capped. Fails with the clip's shot
// skipped (L-BFGS moving the values from 50 m/s, 1/s: 27.2 m/s, 1.67/s, capped), with each window shooting
// its own keys (the damping runs to 0 or 25/s, the chain stretches 23 %) or with the windows training the
// values after the shot (they wander: 1.9915/s, twice the iterations).
void expect_learned_from(const std::vector<int>& nodes) {
  const RopeSettings truth = learning_truth(), s = learning_fit(KeyMode::exact);
  const RopeProblem p = keyed_by_integrator(truth, nodes, 0.125);
  const RopeFit fit = fit_rope(p, s);
  ASSERT_TRUE(fit.curve) << fit.report.message;
  RopeSettings start = s;
  start.learn_wave_speed = start.learn_damping = false;
  const double d = distance_to(fit, p, truth), off_start = distance_to(fit, p, start);
  std::printf("keyed on %zu nodes: c = %.4f, gamma = %.5f, %.2f s, %d its, key miss %.2g m, stretch %.2f %%, %.4f %% from the truth, "
              "%.2f %% from the start's integrator\n",
              nodes.size(), fit.report.value("wave_speed"), fit.report.value("damping"), fit.report.seconds, fit.report.lbfgs_iterations,
              fit.report.max_key_miss, 100 * fit.max_stretch, 100 * d / kLength, 100 * off_start / kLength);
  EXPECT_TRUE(fit.report.parameter("wave_speed")->learned);
  EXPECT_NEAR(fit.report.value("wave_speed"), truth.wave_speed, 0.02);
  EXPECT_NEAR(fit.report.value("damping"), truth.damping, 0.001);
  EXPECT_LT(fit.report.max_key_miss, 1e-6);
  EXPECT_LT(d, 0.0003 * kLength);
  EXPECT_GT(off_start, 0.05 * kLength);
  EXPECT_LT(fit.max_stretch, 0.035);
  EXPECT_FALSE(fit.report.capped);
  EXPECT_LT(fit.report.final_loss.get("momentum"), kMaxMomentumLoss);
}
TEST(RopeFit, LearnsWaveSpeedAndDampingFromTheBottomsKeys) { expect_learned_from({kNodes - 1}); }
TEST(RopeFit, LearnsWaveSpeedAndDampingFromTwoNodesKeys) { expect_learned_from({4, kNodes - 1}); }

// Path: trained, as above on the bottom's keys, the one at t = 1 s moved by hand 1 cm sideways, off every
// integrator's path. No exact truth: the key is met exactly (the Ansatz bends the chain to it), the values
// stay near the other keys' (the clip's shot weighs all 16 keys), the chain stretches no more than the
// unmoved one and the physics residual stays bounded. Measured: key miss 2e-16 m, 29.887 m/s, 1.9973/s,
// stretch 3.33 %, momentum 8.2e-4, 0.59 % of the length from the truth over the clip (the key itself is
// 0.57 % off), 2,360 iterations, no window capped: the windows from the moved key on leave a residual the
// network only shaves, and they stop when their loss stops falling (RopeSettings::keyed_loss_tolerance).
// Fails with the field stop alone (keyed_loss_tolerance 1e-12: those windows run to the cap, 9,340
// iterations, momentum 8.3e-4), with the key left out of the Ansatz (centimetre misses), with the clip's
// shot skipped (27.2 m/s from the bottom's keys) or with each window shooting its own keys (wild values:
// 25.5 m/s, 3.8/s at the clip end unmoved).
TEST(RopeFit, MovedBottomKeyIsMet) {
  const RopeSettings truth = learning_truth(), s = learning_fit(KeyMode::exact);
  RopeProblem p = keyed_by_integrator(truth, {kNodes - 1}, 0.125);
  for (NodeKey& k : p.keys)
    if (std::abs(k.time - 1.0) < 1e-9) k.position += Eigen::Vector3d(0.01, 0, 0);
  const RopeFit fit = fit_rope(p, s);
  ASSERT_TRUE(fit.curve) << fit.report.message;
  const double d = distance_to(fit, p, truth);
  std::printf("moved bottom key: c = %.4f, gamma = %.4f, %.2f s, %d its, capped %d, key miss %.2g m, stretch %.2f %%, momentum %.3g, "
              "%.3f %% from the truth\n",
              fit.report.value("wave_speed"), fit.report.value("damping"), fit.report.seconds, fit.report.lbfgs_iterations,
              static_cast<int>(fit.report.capped), fit.report.max_key_miss, 100 * fit.max_stretch, fit.report.final_loss.get("momentum"),
              100 * d / kLength);
  EXPECT_LT(fit.report.max_key_miss, 1e-6);
  EXPECT_NEAR(fit.report.value("wave_speed"), truth.wave_speed, 0.3);
  EXPECT_NEAR(fit.report.value("damping"), truth.damping, 0.01);
  EXPECT_LT(fit.max_stretch, 0.035);
  EXPECT_LT(fit.report.final_loss.get("momentum"), 2e-3);
  EXPECT_LT(d, 0.01 * kLength);
  EXPECT_FALSE(fit.report.capped);
}

// Path: as above, with the key on node 4 at t = 1 s moved by hand 1 cm sideways, off every integrator's
// path: the fit meets it exactly (the keys' Ansatz bends the chain to it), and the physics residual stays
// bounded. Truth: the integrator that made the other keys; before the moved key the fit follows it, after
// it the later keys pull the chain back. Measured: key miss 2e-16 m, 30.122 m/s, 1.9987/s, momentum 7.3e-4
// (8.1e-4 with one L-BFGS iteration per window: the network improves the Ansatz's bend only a little; the
// windows stop when their loss stops falling, 670 iterations, against 6,240 with the field stop alone and
// 30.153 m/s, 2.027/s, momentum 7.2e-4), 0.0030 % of the length from the truth before the key, 0.60 %
// over the clip (the key itself is 0.57 % off). Fails with shoot_parameters skipped (0.33 %
// from the truth before the key) or with the keys left out of the Ansatz (centimetre misses).
TEST(RopeFit, MovedKeyBendsTheChainPhysically) {
  const RopeSettings truth = learning_truth();
  const RopeSettings s = learning_fit(KeyMode::exact);
  RopeProblem p = keyed_by_integrator(truth, {1, 2, 3, 4, 5, 6, 7}, 0.125);
  for (NodeKey& k : p.keys)
    if (k.node == 4 && std::abs(k.time - 1.0) < 1e-9) k.position += Eigen::Vector3d(0.01, 0, 0);
  const RopeFit fit = fit_rope(p, s);
  ASSERT_TRUE(fit.curve) << fit.report.message;
  RopeProblem before = p;
  before.end_time = 0.875;  // the window before the moved key's
  const double d_before = distance_to(fit, before, truth), d = distance_to(fit, p, truth);
  std::printf("moved key: c = %.4f, gamma = %.4f, %.2f s, %d its, capped %d, key miss %.2g m, stretch %.2f %%, momentum %.3g, "
              "%.4f %% from the truth before it, %.3f %% over the clip\n",
              fit.report.value("wave_speed"), fit.report.value("damping"), fit.report.seconds, fit.report.lbfgs_iterations,
              static_cast<int>(fit.report.capped), fit.report.max_key_miss, 100 * fit.max_stretch, fit.report.final_loss.get("momentum"),
              100 * d_before / kLength,
              100 * d / kLength);
  EXPECT_LT(fit.report.max_key_miss, 1e-6);
  EXPECT_NEAR(fit.report.value("wave_speed"), truth.wave_speed, 0.75);
  EXPECT_NEAR(fit.report.value("damping"), truth.damping, 0.14);
  EXPECT_LT(fit.report.final_loss.get("momentum"), 4e-3);
  EXPECT_LT(d_before, 0.00015 * kLength);
  EXPECT_LT(d, 0.02 * kLength);
  EXPECT_LT(fit.max_stretch, 0.04);
}

// Path: learned parameters, soft keys (penalties; the start state and the top exact) from the truth
// integrator on every node below the top: the soft optimum is that integrator's chain (zero residual,
// zero miss), which the untrained start (the integrator at 50 m/s, 1/s) is not on. Measured: 29.992 m/s,
// 2.0011/s, key miss 0.4 mm, 0.020 % of the length from the truth, 340 iterations, no window capped.
// Fails with shoot_parameters skipped: L-BFGS alone ends at 1.16/s, 4 cm from the keys, capped.
TEST(RopeFit, SoftKeysLearnWaveSpeedAndDamping) {
  const RopeSettings truth = learning_truth(), s = learning_fit(KeyMode::soft);
  const RopeProblem p = keyed_by_integrator(truth, {1, 2, 3, 4, 5, 6, 7}, 0.125);
  const RopeFit fit = fit_rope(p, s);
  ASSERT_TRUE(fit.curve) << fit.report.message;
  const double d = distance_to(fit, p, truth);
  std::printf("soft learned: c = %.4f, gamma = %.4f, %.2f s, %d its, key miss %.2g m, stretch %.2f %%, %.4f %% from the truth\n",
              fit.report.value("wave_speed"), fit.report.value("damping"), fit.report.seconds, fit.report.lbfgs_iterations,
              fit.report.max_key_miss, 100 * fit.max_stretch, 100 * d / kLength);
  EXPECT_NEAR(fit.report.value("wave_speed"), truth.wave_speed, 0.04);
  EXPECT_NEAR(fit.report.value("damping"), truth.damping, 0.006);
  EXPECT_LT(fit.report.max_key_miss, 2e-3);
  EXPECT_LT(d, 0.001 * kLength);
  EXPECT_FALSE(fit.report.capped);
}

// The keyed-bottom chain with one key 5 cm off the free chain's path: exact mode meets it to rounding,
// soft mode (a penalty weighted as the spring's soft keys) misses it by a measured amount (3.4 cm, stretch 2.6 %
// against 5.0 % exact) and keeps the top exact.
TEST(RopeFit, SoftKeysArePenalties) {
  RopeProblem p = test_chain();
  const double t1 = 0.9, t2 = 1.6, d = 0.05;
  const auto ref = integrate_rope(p, RopeSettings{}, {t1, t2});
  p.keys = {{kNodes - 1, t1, ref[0].back()}, {kNodes - 1, t2, ref[1].back() + Eigen::Vector3d(d, 0, 0)}};
  RopeSettings s;
  s.diagnostics = false;
  const RopeFit exact = fit_rope(p, s);
  s.keys = KeyMode::soft;
  const RopeFit soft = fit_rope(p, s);
  ASSERT_TRUE(exact.curve && soft.curve);
  std::printf("off-path key: exact miss %.2g m stretch %.2f %%; soft miss %.4f m stretch %.2f %%, distance %.2f %%\n", exact.report.max_key_miss,
              100 * exact.max_stretch, soft.report.max_key_miss, 100 * soft.max_stretch, 100 * soft.integrator_distance / kLength);
  EXPECT_LT(exact.report.max_key_miss, 1e-6);
  EXPECT_GT(soft.report.max_key_miss, 1e-3);
  EXPECT_LT(soft.max_stretch, 0.035);
  // The top stays exact in soft mode.
  std::vector<std::vector<Eigen::Vector3d>> pos;
  soft.curve->evaluate({0.5, 1.6}, &pos);
  Eigen::Vector3d x, v;
  p.top(1.6, &x, &v);
  EXPECT_LT((pos[1][0] - x).norm(), 1e-6);
}

TEST(RopeFit, RejectsBadSettings) {
  RopeSettings s;
  s.window = 0;
  EXPECT_THROW(check_rope_settings(s), Error);
  s = RopeSettings{};
  s.damping = -1;
  EXPECT_THROW(check_rope_settings(s), Error);
  s = RopeSettings{};
  s.max_seconds = -1;
  EXPECT_THROW(check_rope_settings(s), Error);
  s = RopeSettings{};
  s.inextensible = true;
  s.learn_wave_speed = true;
  EXPECT_THROW(check_rope_settings(s), Error);
  s.learn_wave_speed = false;
  s.learn_damping = true;
  EXPECT_NO_THROW(check_rope_settings(s));
}

// Breaks at the clip's ends and at each key time; windows no longer than 0.25 s between them.
TEST(RopeFit, WindowsSplitTheClipAtKeys) {
  RopeProblem p = test_chain();
  RopeSettings s;
  s.window = 0.25;
  EXPECT_EQ(rope_window_count(p, s), 8);
  p.keys.push_back({kNodes - 1, 0.3, Eigen::Vector3d::Zero()});
  p.keys.push_back({2, 0.3, Eigen::Vector3d::Zero()});  // the same break twice
  EXPECT_EQ(rope_window_count(p, s), 2 + 7);            // 0.3 s, then 1.7 s
  s.window = 1e-300;                                    // counted in double: no overflow
  EXPECT_GT(rope_window_count(p, s), 1e300);
}

// Regression (hostile input): a clip of 2e21 s, or --rope-window 1e-9 on a 2 s clip, cast frame and window
// counts to int (undefined) and, where they fitted, integrated and trained until memory ran out (13 GB in a
// minute); a wave speed of 1e7 m/s ended in std::bad_alloc. fit_rope refuses them before any work; the
// bake's limits on the first two are lower (bake/options.h CostLimits).
TEST(RopeFit, AClipOrWindowCountPastTheLimitsIsBadInput) {
  RopeProblem p = test_chain();
  RopeSettings s;
  p.end_time = 2 * kMaxRopeClip;
  EXPECT_EQ(pinnbake::test::error_message([&] { fit_rope(p, s); }, Exit::bad_input), "rope: a clip of 2e+06 s is longer than 1e+06 s");
  p = test_chain();
  s.window = 1e-9;
  EXPECT_EQ(pinnbake::test::error_message([&] { fit_rope(p, s); }, Exit::bad_input), "rope: 2000000000 windows of 1e-09 s exceed 1e+07");
  // 8 nodes at 50 m/s on 0.25 m segments: steps of 0.1 l / c = 5e-4 s, 4,000 over the 2 s clip; the step
  // shrinks with the wave speed.
  s = RopeSettings{};
  EXPECT_DOUBLE_EQ(rope_integration_steps(p, s), 4000.0 * kNodes);
  s.wave_speed = 1e7;
  EXPECT_EQ(pinnbake::test::error_message([&] { fit_rope(p, s); }, Exit::bad_input),
            "rope: 2 s at wave speed 1e+07 m/s is 6.4e+09 integration steps x nodes, more than 5e+07 (the wave speed sets the step)");
}

// Regression: the rope reported `ok` although every window ran to its iteration cap.
TEST(RopeFit, ReportsCappedWhenAWindowRunsToItsIterationCap) {
  RopeSettings s;
  s.optimizer = Optimizer::lbfgs;
  s.lbfgs_iterations = 5;
  s.convergence = 0;
  s.diagnostics = false;
  const RopeFit fit = fit_rope(test_chain(), s);
  ASSERT_TRUE(fit.curve);
  EXPECT_TRUE(fit.report.capped);
  EXPECT_EQ(fit.report.lbfgs_iterations, 8 * 5);  // 8 windows of 0.25 s
  ASSERT_EQ(fit.report.windows.size(), 8u);
  for (const WindowStop& w : fit.report.windows) {
    EXPECT_EQ(w.iterations, 5);
    EXPECT_EQ(w.stop, kStopIterations);
  }
  EXPECT_EQ(fit.report.stop, kStopIterations);
}

// The wall-clock budget is the whole chain's: spent, every later window still trains (one iteration), so
// the curve covers the clip, and the chain is capped far below the iteration caps.
TEST(RopeFit, TimeBudgetCoversTheWholeChain) {
  RopeSettings s;
  s.max_seconds = 1e-6;
  s.diagnostics = false;
  const RopeFit fit = fit_rope(test_chain(), s);
  ASSERT_TRUE(fit.curve);
  EXPECT_TRUE(fit.report.capped);
  EXPECT_GE(fit.report.lbfgs_iterations + fit.report.lm_iterations, 8);
  EXPECT_LT(fit.report.lbfgs_iterations + fit.report.lm_iterations, 8 * 10);
  EXPECT_EQ(fit.report.stop, kStopBudget);
  std::vector<std::vector<Eigen::Vector3d>> pos;
  fit.curve->evaluate({0.0, 1.0, 2.0}, &pos);
  for (const auto& frame : pos)
    for (const Eigen::Vector3d& x : frame) EXPECT_TRUE(x.allFinite());
}

// The trained path: without the penetration term (weight 0) the bottom's way to its key passes 5.5 cm
// into the sphere; with it the chain stays within kColliderTolerance of it (measured 0.43 mm: the slack
// plus what falls between the collocation points), the key still exact. Fails when the term is not in the
// residual, has the wrong sign or gradient, or its shape rows are not filled at the collocation points.
TEST(RopeFit, TrainedChainStaysOutOfACollider) {
  std::shared_ptr<physics::SpringBoneChain> bones;
  const RopeProblem p = test::keyed_past_a_sphere(&bones);
  RopeSettings off;
  off.collider_weight = 0;
  const RopeFit free = fit_rope(p, off);
  ASSERT_TRUE(free.curve) << free.report.message;
  const RopeSettings s;
  const RopeFit fit = fit_rope(p, s);
  ASSERT_TRUE(fit.curve) << fit.report.message;
  // The integrator hangs still, away from the sphere: its forcing rows carry no push.
  double ref_depth = 0;
  for (const auto& x : integrate_rope(p, s, {0.25, 0.5, 1.0}))
    for (int i = 1; i < 3; ++i) ref_depth = std::max(ref_depth, bones->depth(0, i, x[static_cast<std::size_t>(i)]));
  std::printf("keyed past a sphere: without the term %.1f mm into it, with %.3f mm; integrator %.3f mm; key miss %.2g m, %d its\n",
              1000 * test::deepest(free, p, *bones), 1000 * test::deepest(fit, p, *bones), 1000 * ref_depth, fit.report.max_key_miss,
              fit.report.lbfgs_iterations);
  EXPECT_LE(ref_depth, 0);
  EXPECT_GT(test::deepest(free, p, *bones), 0.02);
  EXPECT_LE(test::deepest(fit, p, *bones), physics::kColliderTolerance);
  const std::vector<std::string>& terms = fit.report.final_loss.names;
  EXPECT_NE(std::find(terms.begin(), terms.end(), "collider"), terms.end());  // the term is reported
  EXPECT_LT(fit.report.max_key_miss, 1e-6);
}

// Levenberg-Marquardt over every weight (RopeSettings::optimizer lm, lm_output_layer false) on the rope's
// least-squares form trains the windows
// of a 3-node chain swinging from its top for 0.5 s (two windows on the integrator's chain) to the chain
// L-BFGS reaches: the report names it, no L-BFGS iteration runs, every window ends on lm's own stop
// before its cap (measured: 6 iterations in all, the same 0.0095 % from the integrator and momentum loss
// as L-BFGS's 80), the chain stays on the integrator. Fails when the trainer does not take the form (then
// L-BFGS runs), a window caps, or the Jacobian is wrong enough to stall the steps.
TEST(RopeFit, LevenbergMarquardtWindowsTrainTheChain) {
  RopeProblem p;
  p.rest = {0.25, 0.25};
  for (int i = 0; i < 3; ++i) p.start.x.push_back(Eigen::Vector3d(0, -0.25 * i, 0)), p.start.v.push_back(Eigen::Vector3d::Zero());
  p.top = [](double t, Eigen::Vector3d* x, Eigen::Vector3d* v) {
    *x = Eigen::Vector3d(0.25 * (1 - std::cos(M_PI * t)), 0, 0);
    *v = Eigen::Vector3d(0.25 * M_PI * std::sin(M_PI * t), 0, 0);
  };
  p.end_time = 0.5;
  RopeSettings s;
  s.diagnostics = false;
  s.optimizer = Optimizer::lbfgs;
  const RopeFit reference = fit_rope(p, s);
  s.optimizer = Optimizer::lm;
  s.lm_output_layer = false;
  const RopeFit fit = fit_rope(p, s);
  ASSERT_TRUE(fit.curve) << fit.report.message;
  std::printf("lm swinging 3-node chain: %d lm its, capped %d, %.2f s, distance %.4f %% (L-BFGS %.4f %%, %d its), momentum %.3g (%.3g)\n",
              fit.report.lm_iterations, fit.report.capped, fit.report.seconds, 100 * fit.integrator_distance / 0.5,
              100 * reference.integrator_distance / 0.5, reference.report.lbfgs_iterations, fit.report.final_loss.get("momentum"),
              reference.report.final_loss.get("momentum"));
  EXPECT_EQ(fit.report.optimizer, "levenberg-marquardt");
  EXPECT_EQ(reference.report.optimizer, "lbfgs");
  EXPECT_EQ(fit.report.lbfgs_iterations, 0);
  EXPECT_GT(fit.report.lm_iterations, 0);
  EXPECT_FALSE(fit.report.capped);
  EXPECT_LT(fit.integrator_distance, 2 * reference.integrator_distance + 1e-5);
}

// Regression: the default windows of a spring-bone chain start on their integrator's chain, a zero of
// their residual up to rounding (a loss of ~1e-33), where the Gauss-Newton model's predictions are
// rounding's noise: each window took 3-6 steps that lowered nothing and ended on the plateau rule or a
// rejected step. At that floor a window is optimal as it starts (nn::LmOptions::zero_loss): every window
// ends on the optimality test without a step, and the chain stays the integrator's up to the network's
// interpolation of it. Fails if the floor is not tested (steps run, windows end otherwise).
TEST(RopeFit, SpringBoneWindowsOnTheirIntegratorNeedNoStep) {
  RopeSettings s;
  const RopeProblem p = test::turning_hair(1, true, &s);
  const RopeFit fit = fit_rope(p, s);
  ASSERT_TRUE(fit.curve) << fit.report.message;
  std::printf("turning hair: %d lm its, %.4f %% of its length from the integrator, stretch %.3f %%\n", fit.report.lm_iterations,
              100 * fit.integrator_distance / 0.18, 100 * fit.max_stretch);
  EXPECT_EQ(fit.report.optimizer, "levenberg-marquardt");
  ASSERT_EQ(fit.report.windows.size(), 4U);
  for (const WindowStop& w : fit.report.windows) {
    EXPECT_EQ(w.stop, kStopOptimality) << w.start;
    EXPECT_EQ(w.iterations, 0) << w.start;
  }
  EXPECT_EQ(fit.report.stop, kStopOptimality);
  EXPECT_FALSE(fit.report.capped);
  EXPECT_LT(fit.integrator_distance, 1e-4 * 0.18);
}

TEST(RopeFit, LagOfAShiftedCopy) {
  // The bottom is the top delayed by 0.25 s: the lag is 0.25 s.
  std::vector<double> times;
  std::vector<std::vector<Eigen::Vector3d>> pos;
  for (int j = 0; j <= 200; ++j) {
    const double t = 2.0 * j / 200;
    times.push_back(t);
    pos.push_back({Eigen::Vector3d(std::sin(3 * t), 0, 0), Eigen::Vector3d(std::sin(3 * (t - 0.25)) + std::sin(3 * 0.25), 0, 0)});
  }
  EXPECT_NEAR(rope_lag(pos, times), 0.25, 0.01);
}

}  // namespace
}  // namespace pinnbake::fit
