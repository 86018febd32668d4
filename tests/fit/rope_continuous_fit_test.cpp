#include "fit/rope_continuous_fit.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "core/error.h"
#include "fit/probe_check.h"
#include "fit/rope_chain.h"

namespace pinnbake::fit {
namespace {

using test::kLength;
using test::kNodes;
using test::test_chain;

RopeSettings continuous() {
  RopeSettings s;
  s.model = RopeModel::continuous;
  return s;
}

// The objective's gradient (model, constraint, learned parameters, keys in the window) against central differences.
TEST(RopeContinuousFit, ObjectiveGradientMatchesFiniteDifferences) {
  RopeProblem p = test_chain();
  p.keys = {{kNodes - 1, 0.25, Eigen::Vector3d(0.01, 0.26, 0.002)}, {3, 0.25, Eigen::Vector3d(0.02, 1.25, 0)}};
  RopeSettings s = continuous();
  s.learn_wave_speed = s.learn_damping = true;
  const ObjectiveProbe probe = rope_objective(p, s);
  ASSERT_EQ(probe.x0.size(), probe.network_params + 2);
  EXPECT_LT(test::worst_gradient_error(probe), 1e-6);
}

// The continuous windows' Levenberg-Marquardt residuals (physics::ContinuousRope::least_squares through the
// window's linear map, dims 2): |R|^2 is the objective, 2 J^T R its gradient, J the residuals' derivative.
// Fails when D or E's streams are mapped wrong in ContinuousWindow::linear_wrap or the u derivatives are not
// scaled to unit coordinates.
TEST(RopeContinuousFit, LeastSquaresResidualsMatchTheObjective) {
  RopeProblem p = test_chain();
  p.keys = {{kNodes - 1, 0.25, Eigen::Vector3d(0.01, 0.26, 0.002)}, {3, 0.25, Eigen::Vector3d(0.02, 1.25, 0)}};
  RopeSettings s = continuous();
  s.learn_wave_speed = s.learn_damping = true;
  EXPECT_LT(test::worst_residual_error(rope_objective(p, s)), 1e-6);
}

struct Measured {
  double top_miss = 0, distance = 0, stretch = 0;
};

Measured measure(const RopeProblem& p, const RopeFit& fit) {
  Measured m;
  std::vector<double> times;
  for (int j = 0; j <= 240; ++j) times.push_back(p.end_time * j / 240);
  std::vector<std::vector<Eigen::Vector3d>> pos;
  fit.curve->evaluate(times, &pos);
  for (std::size_t j = 0; j < times.size(); ++j) {
    Eigen::Vector3d x, v;
    p.top(times[j], &x, &v);
    m.top_miss = std::max(m.top_miss, (pos[j][0] - x).norm());
  }
  m.distance = fit.integrator_distance;
  m.stretch = fit.max_stretch;
  return m;
}

// Path: the continuous model's windows (no integrator under them: the network, its output layer from
// zero, trains from the start state's splines and the top's faded move) on the acceptance chain at
// 50 m/s, 1/s. The bounds are the model's acceptance (3 % of the length from the integrator, 5 % stretch,
// the top exact); measured 2.60 %, 2.34 %, 1.4e-17 m, every window at the iteration cap. Against the
// same windows trained one iteration each (the untrained field, 13 % off: checked far outside the
// bound). Fails with D's factor u dropped in fit/rope_continuous_fit.cpp (the top then moves with the
// network, by metres).
TEST(RopeContinuousFit, SwingingChainFollowsTheIntegrator) {
  const RopeProblem p = test_chain();
  const RopeFit fit = fit_rope(p, continuous());
  ASSERT_TRUE(fit.curve) << fit.report.message;
  const Measured m = measure(p, fit);
  RopeSettings once = continuous();
  once.lbfgs_iterations = 1;
  once.diagnostics = false;
  const RopeFit untrained = fit_rope(p, once);
  ASSERT_TRUE(untrained.curve) << untrained.report.message;
  std::printf("continuous: %.3f s, %d its, capped %d, distance %.3f %% of length (untrained %.2f %%), stretch %.2f %%, top %.2g m, "
              "momentum %.3g, constitutive %.3g, lag %.4f vs %.4f\n",
              fit.report.seconds, fit.report.lbfgs_iterations, fit.report.capped, 100 * m.distance / kLength,
              100 * untrained.integrator_distance / kLength, 100 * m.stretch, m.top_miss, fit.report.final_loss.get("momentum"),
              fit.report.final_loss.get("constitutive"), fit.lag, fit.integrator_lag);
  EXPECT_LT(m.top_miss, 1e-6);
  EXPECT_LT(m.distance, 0.03 * kLength);
  EXPECT_LT(m.stretch, 0.05);
  EXPECT_GT(untrained.integrator_distance, 0.1 * kLength);
}

// Path: the continuous model with two keys on the bottom node (one 2 cm off the free chain's path): the
// constraint's miss spline and bump meet them to rounding whatever the network does. Fails if the bump's
// roots are moved off the keyed nodes' u (by 10 %: misses of centimetres). The chain between the keys is
// poor (23 % of the length from the integrator, docs/rope.md), so only the keys are bounded here.
TEST(RopeContinuousFit, KeyedBottomMeetsItsKeys) {
  RopeProblem p = test_chain();
  const auto ref = integrate_rope(p, RopeSettings{}, {0.9, 1.6});
  p.keys = {{kNodes - 1, 0.9, ref[0].back() + Eigen::Vector3d(0.02, 0, 0)}, {kNodes - 1, 1.6, ref[1].back()}};
  RopeSettings s = continuous();
  s.diagnostics = false;
  const RopeFit fit = fit_rope(p, s);
  ASSERT_TRUE(fit.curve) << fit.report.message;
  std::printf("continuous keyed: key miss %.2g m, stretch %.2f %%, distance %.2f %%, %.2f s\n", fit.report.max_key_miss, 100 * fit.max_stretch,
              100 * fit.integrator_distance / kLength, fit.report.seconds);
  EXPECT_LT(fit.report.max_key_miss, 1e-6);
}

// The continuous model's penetration term on the segment model's collider chain (tests/fit/rope_fit_test.cpp
// TrainedChainStaysOutOfACollider, keyed past a sphere): without the term the nodes' way to the key passes
// about 40 mm into the sphere; with it they keep less than 0.6 of that depth, the key exact. Not the
// segment model's kColliderTolerance: the continuous windows between keys train poorly (docs/rope.md) and
// every one stops at its cap, where the depth left swings with the weight (0 to 27 mm over 3e4 .. 5e5) and
// with the compiler's rounding (GCC's -O3 build ends at 0.29 of the depth, clang's sanitizer build at 0.54:
// both stop at the cap, in different places). Fails when the
// term is not in the continuous residual, its place or shape rows are not filled at the collocation points,
// or its gradient has the wrong sign.
TEST(RopeContinuousFit, TrainedChainStaysOutOfACollider) {
  std::shared_ptr<physics::SpringBoneChain> bones;
  const RopeProblem p = test::keyed_past_a_sphere(&bones);
  RopeSettings off = continuous();
  off.collider_weight = 0;
  off.diagnostics = false;
  const RopeFit free = fit_rope(p, off);
  ASSERT_TRUE(free.curve) << free.report.message;
  RopeSettings s = continuous();
  s.diagnostics = false;
  const RopeFit fit = fit_rope(p, s);
  ASSERT_TRUE(fit.curve) << fit.report.message;
  std::printf("continuous keyed past a sphere: without the term %.1f mm into it, with %.3f mm; key miss %.2g m, %d + %d its, capped %d, %.2f s\n",
              1000 * test::deepest(free, p, *bones), 1000 * test::deepest(fit, p, *bones), fit.report.max_key_miss,
              fit.report.lbfgs_iterations, fit.report.lm_iterations, fit.report.capped, fit.report.seconds);
  EXPECT_GT(test::deepest(free, p, *bones), 0.02);
  EXPECT_LT(test::deepest(fit, p, *bones), 0.6 * test::deepest(free, p, *bones));
  const std::vector<std::string>& terms = fit.report.final_loss.names;
  EXPECT_NE(std::find(terms.begin(), terms.end(), "collider"), terms.end());
  EXPECT_LT(fit.report.max_key_miss, 1e-6);
}

// Soft keys are the segment model's only.
TEST(RopeContinuousFit, RejectsSoftKeys) {
  RopeSettings s = continuous();
  s.keys = KeyMode::soft;
  EXPECT_THROW(check_rope_settings(s), Error);
}

}  // namespace
}  // namespace pinnbake::fit
