#include "fit/oracle.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>

#include "corpus.h"
#include "fit/estimate.h"

namespace pinnbake::fit {
namespace {

// A damped spring about an anchor under gravity in the unit problem: y'' + gamma y' + omega2 (y - a) = g,
// so the objective is 0 on it and, with keys taken from it, it is the optimum.
struct FreeSpring {
  double omega2 = 40, gamma = 0.8;
  Eigen::Vector3d a{0.1, -0.2, 0.05}, g{0, -3, 0}, y0{0.5, 0.3, -0.4}, v0{-2, 1, 3};
  Eigen::Vector3d rest() const { return a + g / omega2; }
  Eigen::Vector3d y(double t) const {
    const double decay = gamma / 2, wd = std::sqrt(omega2 - decay * decay);
    const Eigen::Vector3d A = y0 - rest(), B = (v0 + decay * A) / wd;
    return rest() + std::exp(-decay * t) * (A * std::cos(wd * t) + B * std::sin(wd * t));
  }
  Eigen::Vector3d v(double t) const { return (y(t + 1e-6) - y(t - 1e-6)) / 2e-6; }
};

UnitKey position(double tau, const Eigen::Vector3d& y) {
  UnitKey k;
  k.tau = tau;
  k.y = y;
  return k;
}

double max_distance(const Optimum& o, const std::function<Eigen::Vector3d(double)>& truth) {
  double e = 0;
  for (int i = 0; i <= 1000; ++i) e = std::max(e, (o.at(i / 1000.0) - truth(i / 1000.0)).norm());
  return e;
}

std::vector<UnitKey> spring_keys(const FreeSpring& s, const std::vector<double>& times) {
  std::vector<UnitKey> keys;
  for (double t : times) keys.push_back(position(t, s.y(t)));
  return keys;
}

// Keys on one free spring: the optimum is that spring, its objective 0 (to the grid's O(h^2)).
TEST(Oracle, KeysOnAFreeSpringGiveThatSpringAtItsParameters) {
  const FreeSpring s;
  const auto keys = spring_keys(s, {0, 0.17, 0.4, 0.55, 0.81, 1});
  OracleSpring sp;
  sp.omega2 = s.omega2, sp.gamma = s.gamma, sp.anchor = s.a, sp.gravity = s.g;
  const Optimum o = spring_curve(keys, sp);
  ASSERT_TRUE(o.valid);
  EXPECT_LT(max_distance(o, [&](double t) { return s.y(t); }), 1e-6);
  EXPECT_LT(o.objective, 1e-8);
}

// The same keys with stiffness and damping (and the anchor) learned: the search finds the spring's.
TEST(Oracle, LearnsTheStiffnessDampingAndAnchorOfAFreeSpring) {
  const FreeSpring s;
  const auto keys = spring_keys(s, {0, 0.1, 0.22, 0.4, 0.55, 0.7, 0.81, 1});
  OracleSpring sp;
  sp.omega2 = 25, sp.gamma = 0.3, sp.gravity = s.g;
  sp.learn_omega = sp.learn_gamma = sp.learn_anchor = true;
  OracleOptions fast;  // the search's cost is in the solves: a coarser grid keeps the test quick
  fast.cells = 512;
  const Optimum o = spring_optimum(keys, sp, fast);
  ASSERT_TRUE(o.valid);
  EXPECT_NEAR(o.omega2, s.omega2, 1e-4 * s.omega2);
  EXPECT_NEAR(o.gamma, s.gamma, 1e-4 * s.gamma);
  EXPECT_LT((o.anchor - s.a).norm(), 1e-5);
  EXPECT_LT(max_distance(o, [&](double t) { return s.y(t); }), 1e-5);
}

// The least-bending limit (stiffness -> 0, no damping), solved by hand: keys 0 at 0 and 1 at 1 with velocity
// 0 there. f'''' = 0 makes it a cubic; f(0) = 0 and the free start's natural condition f''(0) = 0 leave
// f = b t + d t^3; f(1) = 1, f'(1) = 0 give b = 1.5, d = -0.5.
TEST(Oracle, StiffnessToZeroIsTheHandSolvedLeastBendingCubic) {
  UnitKey end = position(1, Eigen::Vector3d(1, 0, 0));
  end.has_velocity = true;
  const std::vector<UnitKey> keys{position(0, Eigen::Vector3d::Zero()), end};
  OracleSpring sp;
  sp.omega2 = 1e-10;
  const Optimum o = spring_curve(keys, sp);
  ASSERT_TRUE(o.valid);
  EXPECT_LT(max_distance(o, [](double t) { return Eigen::Vector3d(1.5 * t - 0.5 * t * t * t, 0, 0); }), 1e-6);
}

// Against fit::least_bending (its own exact KKT over cubic pieces) on several keys with gravity.
TEST(Oracle, StiffnessToZeroMatchesLeastBending) {
  UnitKey mid = position(0.45, Eigen::Vector3d(0.3, 1, -0.5));
  mid.has_velocity = true;
  mid.v = Eigen::Vector3d(0, 2, 1);
  const std::vector<UnitKey> keys{position(0.1, Eigen::Vector3d::Zero()), mid, position(0.7, Eigen::Vector3d(1, 0.2, 0)),
                                  position(1, Eigen::Vector3d(0.5, 0.5, 0.5))};
  const Eigen::Vector3d g(0, -2, 0);
  const LeastBending lb = least_bending(keys, g);
  ASSERT_TRUE(lb.valid);
  OracleSpring sp;
  sp.omega2 = 1e-10;
  sp.gravity = g;
  const Optimum o = spring_curve(keys, sp);
  ASSERT_TRUE(o.valid);
  // A velocity key (a jump of f'' in a stencil's reach) and gravity: still an order below the 1e-4 the
  // trained fits are judged at.
  EXPECT_LT(max_distance(o, [&](double t) { return Eigen::Vector3d(lb.at(t).col(0)); }), 1e-5);
}

// Off any spring: the grid's error is O(h^2), so doubling the cells moves the curve by about 3/4 of its
// error; both stay far below the 1e-4 the trained fits are judged at.
// spring_curve_at is spring_curve at the optimum's parameters, held fixed: the same solve, bit for bit.
TEST(Oracle, CurveAtAnOptimumIsTheCurveAtItsParameters) {
  std::vector<UnitKey> keys(4);
  for (int k = 0; k < 4; ++k) keys[static_cast<std::size_t>(k)].tau = k / 3.0, keys[static_cast<std::size_t>(k)].y = Eigen::Vector3d(k * k, 1 - k, 0.5 * k);
  OracleSpring s;
  s.learn_omega = s.learn_gamma = s.learn_anchor = true;
  Optimum optimum;
  optimum.omega2 = 7, optimum.gamma = 0.3, optimum.anchor = Eigen::Vector3d(0.1, -0.2, 0.3);
  OracleSpring fixed;
  fixed.omega2 = 7, fixed.gamma = 0.3, fixed.anchor = optimum.anchor;
  OracleOptions o;
  o.cells = 256;
  const Optimum a = spring_curve_at(keys, s, optimum, o), b = spring_curve(keys, fixed, o);
  ASSERT_TRUE(a.valid && b.valid);
  EXPECT_EQ(a.y, b.y);
  EXPECT_EQ(a.omega2, 7);
  EXPECT_LT((a.anchor - optimum.anchor).norm(), 1e-15);  // a given anchor comes back through the extrapolation
}

TEST(Oracle, TheGridConvergesOffASpring) {
  const std::vector<UnitKey> keys{position(0, Eigen::Vector3d(0, 0, 0)), position(0.3, Eigen::Vector3d(1, 0.5, 0)),
                                  position(0.45, Eigen::Vector3d(-0.5, 1, 0.2)), position(0.8, Eigen::Vector3d(0.2, -1, 0)),
                                  position(1, Eigen::Vector3d(0, 0, 1))};
  OracleSpring sp;
  sp.omega2 = 60, sp.gamma = 1.5;
  OracleOptions coarse, fine;
  coarse.cells = 1024;
  fine.cells = 4096;
  const Optimum a = spring_curve(keys, sp, coarse), b = spring_curve(keys, sp, fine), c = spring_curve(keys, sp);
  ASSERT_TRUE(a.valid && b.valid && c.valid);
  const double ab = max_distance(a, [&](double t) { return b.at(t); });
  const double cb = max_distance(c, [&](double t) { return b.at(t); });
  EXPECT_LT(ab, 5e-5);
  EXPECT_LT(cb, 0.4 * ab);  // second order: 2048 cells are ~4x closer to 4096 than 1024 are
  EXPECT_GT(a.objective, 0.1);  // the keys lie on no spring
}

// The learned parameters are a minimum of the profile objective: nudging them raises it.
TEST(Oracle, LearnedParametersMinimiseTheProfileObjective) {
  const std::vector<UnitKey> keys{position(0, Eigen::Vector3d(0, 0, 0)), position(0.2, Eigen::Vector3d(1, 0.5, 0)),
                                  position(0.45, Eigen::Vector3d(-0.5, 1, 0.2)), position(0.6, Eigen::Vector3d(0.3, 0.1, 0)),
                                  position(0.8, Eigen::Vector3d(0.2, -1, 0)), position(1, Eigen::Vector3d(0, 0, 1))};
  OracleSpring sp;
  sp.omega2 = 50, sp.gamma = 1;
  sp.learn_omega = sp.learn_gamma = true;
  const Optimum o = spring_optimum(keys, sp);
  ASSERT_TRUE(o.valid);
  for (double dk : {-1e-3, 1e-3})
    for (double dc : {-1e-3, 0.0, 1e-3}) {
      OracleSpring q;
      q.omega2 = o.omega2 * (1 + dk);
      q.gamma = o.gamma * (1 + dc);
      EXPECT_GT(spring_curve(keys, q).objective, o.objective);
    }
}

// Keys far from any spring: the learned parameters' grid error is large there (a single grid's is first
// order, two grids' extrapolation leaves a large second-order part). The three-grid extrapolation is
// third order: each doubling of the cells moves the parameters several times less than the one before.
TEST(Oracle, LearnedParametersConvergeWithTheGrid) {
  const std::vector<UnitKey> keys{position(0, Eigen::Vector3d(0, 0, 0)), position(0.15, Eigen::Vector3d(1, -0.5, 0)),
                                  position(0.3, Eigen::Vector3d(-1, 1, 0.2)), position(0.5, Eigen::Vector3d(0.8, 0.1, -1)),
                                  position(0.62, Eigen::Vector3d(-0.6, -1, 0.5)), position(0.8, Eigen::Vector3d(0.7, 0.9, 0)),
                                  position(1, Eigen::Vector3d(0, 0, 1))};
  OracleSpring sp;
  sp.omega2 = 30, sp.gamma = 1;
  sp.learn_omega = sp.learn_gamma = true;
  double omega2[3], gamma[3];
  for (int i = 0; i < 3; ++i) {
    OracleOptions o;
    o.cells = 512 << i;
    const Optimum opt = spring_optimum(keys, sp, o);
    ASSERT_TRUE(opt.valid);
    omega2[i] = opt.omega2, gamma[i] = opt.gamma;
  }
  const double d01 = std::abs(omega2[1] / omega2[0] - 1), d12 = std::abs(omega2[2] / omega2[1] - 1);
  EXPECT_LT(d12, 1e-4);
  EXPECT_LT(d12, 0.2 * d01);  // a second-order error would shrink by 1/4
  EXPECT_NEAR(gamma[2], gamma[1], 1e-4 * std::max(gamma[1], 1.0));
}

// The search's answer does not depend on where it starts (Newton from each of the coarse grid's starts
// reaches the same minimum; a start far off still finds it).
TEST(Oracle, TheLearnedOptimumDoesNotDependOnTheStart) {
  const std::vector<UnitKey> keys{position(0, Eigen::Vector3d(0, 0, 0)), position(0.2, Eigen::Vector3d(1, 0.5, 0)),
                                  position(0.45, Eigen::Vector3d(-0.5, 1, 0.2)), position(0.6, Eigen::Vector3d(0.3, 0.1, 0)),
                                  position(0.8, Eigen::Vector3d(0.2, -1, 0)), position(1, Eigen::Vector3d(0, 0, 1))};
  OracleOptions fast;
  fast.cells = 512;
  Optimum o[3];
  const double starts[3][2] = {{50, 1}, {20, 0}, {120, 4}};
  for (int i = 0; i < 3; ++i) {
    OracleSpring sp;
    sp.omega2 = starts[i][0], sp.gamma = starts[i][1];
    sp.learn_omega = sp.learn_gamma = true;
    o[i] = spring_optimum(keys, sp, fast);
    ASSERT_TRUE(o[i].valid);
  }
  for (int i = 1; i < 3; ++i) {
    EXPECT_NEAR(o[i].omega2, o[0].omega2, 1e-7 * o[0].omega2) << i;
    EXPECT_NEAR(o[i].gamma, o[0].gamma, 1e-7 * std::max(o[0].gamma, 1.0)) << i;
  }
}

// Regression: started at omega2 = 0 (where the fit of this track, two springs superposed, about the
// parent's origin, stops: the minimum lies at the bound, damped least bending), the search's steps drove
// omega2 below 0 and diverged to 1e140. The bound holds, and no admissible point nearby is lower.
TEST(Oracle, AMinimumAtZeroStiffnessStaysAtTheBound) {
  const corpus::Track tr = corpus::make_track(corpus::Kind::two_springs, 4, false);
  const Scaling sc = make_scaling(tr.problem, Eigen::Vector3d::Zero());
  const std::vector<UnitKey> keys = unit_keys(tr.problem, sc);
  OracleSpring sp;
  sp.omega2 = 0, sp.gamma = 2.3;
  sp.anchor = sc.y(Eigen::Vector3d::Zero());
  sp.learn_omega = sp.learn_gamma = true;
  OracleOptions fast;
  fast.cells = 512;
  const Optimum o = spring_optimum(keys, sp, fast);
  ASSERT_TRUE(o.valid);
  ASSERT_TRUE(std::isfinite(o.objective));
  EXPECT_GE(o.omega2, 0);
  EXPECT_LT(o.omega2, 1e-6);
  EXPECT_GT(o.gamma, 1);
  for (double dk : {0.0, 1e-3})
    for (double dc : {-1e-3, 0.0, 1e-3}) {
      if (dk == 0 && dc == 0) continue;
      OracleSpring q = sp;
      q.learn_omega = q.learn_gamma = false;
      q.omega2 = o.omega2 + dk;
      q.gamma = o.gamma * (1 + dc);
      EXPECT_GT(spring_curve(keys, q, fast).objective, o.objective) << dk << " " << dc;
    }
}

TEST(Oracle, NoPositionKeyWithALearnedAnchorIsInvalid) {
  UnitKey k;
  k.has_position = false;
  k.has_velocity = true;
  k.v = Eigen::Vector3d(1, 0, 0);
  OracleSpring sp;
  sp.learn_anchor = true;
  EXPECT_FALSE(spring_curve({k}, sp).valid);
}

}  // namespace
}  // namespace pinnbake::fit
