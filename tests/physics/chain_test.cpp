#include "physics/chain.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"

namespace pinnbake::physics {
namespace {

const TopMotion kFixedAtOrigin = [](double, Eigen::Vector3d* x, Eigen::Vector3d* v) {
  x->setZero();
  v->setZero();
};

ChainSpec chain(int nodes, double l, double c, double gamma) {
  ChainSpec s;
  s.rest.assign(static_cast<std::size_t>(nodes - 1), l);
  s.wave_speed = c;
  s.damping = gamma;
  return s;
}

TEST(Chain, LumpedMassesSumToTheLength) {
  ChainSpec s;
  s.rest = {0.1, 0.3, 0.2};
  EXPECT_DOUBLE_EQ(s.mass(0), 0.05);
  EXPECT_DOUBLE_EQ(s.mass(1), 0.2);
  EXPECT_DOUBLE_EQ(s.mass(3), 0.1);
}

// Static sag: segment s carries the weight of every node below it, strain = g M_below / c^2.
TEST(Chain, HangingRestMatchesTheStaticSag) {
  const ChainSpec s = chain(8, 0.25, 20, 1);
  const ChainState r = hanging_rest(s, Eigen::Vector3d(0, 2, 0));
  double y = 2;
  for (int seg = 0; seg + 1 < s.nodes(); ++seg) {
    double below = 0;
    for (int j = seg + 1; j < s.nodes(); ++j) below += s.mass(j);
    y -= 0.25 * (1 + 9.81 * below / (20.0 * 20.0));
    EXPECT_NEAR(r.x[static_cast<std::size_t>(seg + 1)].y(), y, 1e-9) << "node " << seg + 1;
    EXPECT_NEAR(r.x[static_cast<std::size_t>(seg + 1)].x(), 0, 1e-12);
  }
}

// A stiff two-node chain is a simple pendulum: small-oscillation period 2 pi sqrt(L / g).
TEST(Chain, PendulumPeriod) {
  const ChainSpec s = chain(2, 1.0, 300, 0);
  const double strain = 9.81 * s.mass(1) / (300.0 * 300.0);
  const double L = 1.0 * (1 + strain), theta = 0.01;
  ChainState st;
  st.x = {Eigen::Vector3d::Zero(), Eigen::Vector3d(L * std::sin(theta), -L * std::cos(theta), 0)};
  st.v.assign(2, Eigen::Vector3d::Zero());
  std::vector<double> times;
  for (int k = 1; k <= 4000; ++k) times.push_back(k * 1e-3);
  const auto states = simulate_chain(s, st, kFixedAtOrigin, 0, times);
  // Downward zero crossings of x, interpolated linearly.
  std::vector<double> crossings;
  for (std::size_t k = 1; k < states.size(); ++k) {
    const double a = states[k - 1].x[1].x(), b = states[k].x[1].x();
    if (a > 0 && b <= 0) crossings.push_back(times[k - 1] + 1e-3 * a / (a - b));
  }
  ASSERT_GE(crossings.size(), 2u);
  const double period = crossings[1] - crossings[0];
  const double expected = 2 * M_PI * std::sqrt(L / 9.81) * (1 + theta * theta / 16);
  EXPECT_NEAR(period / expected, 1, 2e-4);
}

// Without damping and with a fixed top the energy is conserved (Verlet: bounded oscillation, no drift).
TEST(Chain, EnergyIsConservedWithoutDamping) {
  const ChainSpec s = chain(6, 0.2, 30, 0);
  ChainState st = hanging_rest(s, Eigen::Vector3d::Zero());
  for (int i = 1; i < s.nodes(); ++i) st.v[static_cast<std::size_t>(i)] = Eigen::Vector3d(0.3 * i, 0, 0.1);
  const double e0 = chain_energy(s, st);
  std::vector<double> times;
  for (int k = 1; k <= 20; ++k) times.push_back(0.1 * k);
  for (const ChainState& x : simulate_chain(s, st, kFixedAtOrigin, 0, times))
    EXPECT_NEAR(chain_energy(s, x) / e0, 1, 1e-5);
}

// Damping takes energy out.
TEST(Chain, DampingDissipates) {
  const ChainSpec s = chain(6, 0.2, 30, 1);
  ChainState st = hanging_rest(s, Eigen::Vector3d::Zero());
  for (int i = 1; i < s.nodes(); ++i) st.v[static_cast<std::size_t>(i)] = Eigen::Vector3d(0.3 * i, 0, 0);
  const double e0 = chain_energy(s, st);
  const auto x = simulate_chain(s, st, kFixedAtOrigin, 0, {1.0, 2.0});
  EXPECT_LT(chain_energy(s, x[0]), e0);
  EXPECT_LT(chain_energy(s, x[1]), chain_energy(s, x[0]));
}

// Galilean invariance: without gravity and damping, a straight chain moving with its top at constant
// velocity stays rigid.
TEST(Chain, DrivenTopCarriesARigidChain) {
  ChainSpec s = chain(4, 0.3, 40, 0);
  s.gravity.setZero();
  const Eigen::Vector3d v(1.5, -0.5, 2);
  ChainState st;
  for (int i = 0; i < 4; ++i) {
    st.x.push_back(Eigen::Vector3d(0, -0.3 * i, 0));
    st.v.push_back(v);
  }
  const TopMotion moving = [v](double t, Eigen::Vector3d* x, Eigen::Vector3d* vel) {
    *x = v * t;
    *vel = v;
  };
  const auto out = simulate_chain(s, st, moving, 0, {0.5, 1.25});
  for (int i = 0; i < 4; ++i) {
    EXPECT_LT((out[1].x[static_cast<std::size_t>(i)] - (st.x[static_cast<std::size_t>(i)] + 1.25 * v)).norm(), 1e-10);
    EXPECT_LT((out[1].v[static_cast<std::size_t>(i)] - v).norm(), 1e-10);
  }
}

// A two-node chain without gravity or damping is a harmonic oscillator along its segment:
// r'' = -(2 c^2 / l^2) (r - l). Between the steps the trajectory's position, velocity and acceleration
// follow the analytic solution to RK4's error ((h omega)^4 / 120 per radian, ~1e-14 here); Verlet's
// states at this step would miss the acceleration by ~4e-4 of it between steps (measured).
TEST(Chain, TrajectoryFollowsTheHarmonicOscillatorBetweenSteps) {
  ChainSpec s = chain(2, 1.0, 1.0, 0);
  s.gravity.setZero();
  const double A = 0.1, omega = std::sqrt(2.0);
  ChainState st;
  st.x = {Eigen::Vector3d::Zero(), Eigen::Vector3d(0, -(1 + A), 0)};
  st.v.assign(2, Eigen::Vector3d::Zero());
  const ChainTrajectory traj(s, st, kFixedAtOrigin, 0, 2);
  EXPECT_EQ(traj.steps(), 2000);
  for (double t : {0.0, 0.7345, 1.23456, 2.0}) {
    const Eigen::Matrix3d m = traj.at(t, 1);
    const double c = std::cos(omega * t), sn = std::sin(omega * t);
    EXPECT_NEAR(m(1, 0), -(1 + A * c), 1e-10 * A) << t;
    EXPECT_NEAR(m(1, 1), A * omega * sn, 1e-10 * A * omega) << t;
    // The acceleration comes from position differences over h^2: rounding (1e-16 / h^2) dominates.
    EXPECT_NEAR(m(1, 2), A * omega * omega * c, 1e-8 * A * omega * omega) << t;
    EXPECT_EQ(m(0, 0), 0);
  }
}

// Regression (hostile input): a rope's wave speed of 1e7 m/s asked the table for 8e8 entries and ended in
// std::bad_alloc (exit 5). It is refused before anything is allocated.
TEST(Chain, ATrajectoryPastTheTableBoundIsBadInput) {
  ChainState st;
  st.x = {Eigen::Vector3d::Zero(), Eigen::Vector3d(0, -1, 0)};
  st.v.assign(2, Eigen::Vector3d::Zero());
  // 2 nodes, steps of 0.1 l / c = 1e-4 s: kMaxTrajectoryEntries / 2 steps fill the table; twice that is refused.
  const double T = kMaxTrajectoryEntries / 2 * 1e-4;
  const ChainSpec s = chain(2, 1.0, 1000.0, 0);
  try {
    ChainTrajectory(s, st, kFixedAtOrigin, 0, 2 * T);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), Exit::bad_input);
    EXPECT_STREQ(e.what(), "chain: 1e+07 steps of 0.0001 s over 2 nodes (wave speed 1000 m/s, shortest segment 1 m, 1000 s) exceed 1e+07 table entries");
  }
}

// The trajectory starts on the start state exactly and ends where simulate_chain ends at a small step, to
// Verlet's own error there ((h omega)^2 / 24 per radian: ~3e-6 of the fastest mode's ~1 m/s) at a small
// step, and at the default step to RK4's phase error in the fastest stretch mode (~(h omega)^5 / 120 per
// step: ~1e-3 of its velocity after 0.25 s). Undamped: Verlet's damping (the half-step velocity's) is
// first order in h gamma.
TEST(Chain, TrajectoryStartsOnItsStateAndMatchesTheSimulation) {
  const ChainSpec s = chain(5, 0.25, 50, 0);
  ChainState st;
  for (int i = 0; i < 5; ++i) {
    st.x.push_back(Eigen::Vector3d(0.01 * i, -0.25 * i, 0));
    st.v.push_back(Eigen::Vector3d(0.1 * i, 0, -0.05 * i));
  }
  const TopMotion swing = [](double t, Eigen::Vector3d* x, Eigen::Vector3d* v) {
    *x = Eigen::Vector3d(0.2 * std::sin(3 * t), 0, 0);
    *v = Eigen::Vector3d(0.6 * std::cos(3 * t), 0, 0);
  };
  const double t0 = 0.3, t1 = 0.55;
  const ChainTrajectory traj(s, st, swing, t0, t1), fine(s, st, swing, t0, t1, 2e-5);
  const ChainState end = simulate_chain(s, st, swing, t0, {t1}, 2e-6)[0];
  for (int i = 1; i < 5; ++i) {
    const auto n = static_cast<std::size_t>(i);
    const Eigen::Matrix3d a = traj.at(t0, i), b = traj.at(t1, i), c = fine.at(t1, i);
    EXPECT_EQ(a.col(0), st.x[n]);
    EXPECT_EQ(a.col(1), st.v[n]);
    EXPECT_LT((c.col(0) - end.x[n]).norm(), 5e-8);
    EXPECT_LT((c.col(1) - end.v[n]).norm(), 1e-5);
    EXPECT_LT((b.col(0) - end.x[n]).norm(), 2e-5);
    EXPECT_LT((b.col(1) - end.v[n]).norm(), 3e-3);
  }
}

}  // namespace
}  // namespace pinnbake::physics
