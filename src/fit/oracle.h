// The reference optimum of the spring objective with exact keys, computed without a network: what the
// tests and benchmarks judge trained fits against. Not part of the bake (nothing in bake/ calls it).
//
// The objective (unit problem, fit/problem.h; energy weight 0, zero rest length) is
//     J(f, omega2, gamma, a) = sum over axes of  integral_0^1 (f'' + gamma f' + omega2 (f - a) - g)^2 dtau
// subject to the keys: f(tau_k) = y_k for a position key, f'(tau_k) = v_k for a velocity key (a hold's zero
// velocity is one), over curves f in H^2 (C1). It is the spring fit's loss (physics/spring.h) divided by
// its constant residual_scale^2, in the limit of dense collocation.
//
// Method: finite differences on a fine grid whose nodes include 0, 1 and every key time. Each stretch
// between such breakpoints has equal cells; a stretch's interior nodes use central differences, its two
// end nodes one-sided second-order ones, and the integral is the trapezoid rule per stretch (so the jumps
// of f''' at keys, and of f'' at velocity keys, sit between stretches, never inside a stencil). f' is made
// continuous at every breakpoint and equal to v_k at velocity keys (one-sided on each side). For fixed
// (omega2, gamma) the problem is linear least squares with linear constraints in the node values (and the
// anchor when it is learned): solved as one sparse augmented system (Eigen::SparseLU), whose conditioning
// is that of the residual operator, not its square. One grid's error is first order (the one-sided rows
// at the breakpoints) with a large second-order part where the keys lie far from any spring, so every
// answer is the Richardson extrapolation (y(N) - 6 y(2N) + 8 y(4N)) / 3 of three grids, which removes both:
// 1e-6 of the curve at the default cells on the tests' cases (tests/fit/oracle_test.cpp), and the learned
// parameters to about 2e-5 relative on the corpus's far-off-spring tracks.
// Learned omega2 and gamma minimise the profile objective P(omega2, gamma) = min over the curve of J by
// Newton's method with P's exact gradient and Hessian (the optimum's derivative in each parameter solves
// the same factorised system: variable projection with the curve solved exactly at every point), omega2 >= 0
// and gamma >= 0 bounds, a backtracking line search. Started on a coarse grid from the given values,
// multiples of them and the lowest points of a scan (OracleOptions::scan; the lowest of those minima is
// kept), refined on each of the three grids and extrapolated like the curve. One fill-reducing ordering
// per grid serves every parameter value.
//
// The torsional spring is the same spring on the rotation vector (fit/rotation_fit.h): its unit keys go in
// unchanged.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "fit/problem.h"

namespace pinnbake::fit {

struct OracleSpring {
  double omega2 = 1;  // (omega T)^2; the start of the search when learned
  double gamma = 0;   // (c / m) T; the start of the search when learned
  Eigen::Vector3d anchor = Eigen::Vector3d::Zero();  // the given anchor (ignored when learned)
  Eigen::Vector3d gravity = Eigen::Vector3d::Zero();
  bool learn_omega = false, learn_gamma = false, learn_anchor = false;
};

struct OracleOptions {
  int cells = 2048;            // grid cells over [0, 1], shared out between the stretches by length
  int min_stretch_cells = 8;   // at least this many per stretch between breakpoints
  double tolerance = 1e-9;     // the parameter search stops when a Newton step moves them less than this, relative
  int max_iterations = 60;     // Newton steps per search
  // Learned parameters: also start from the lowest points of a scan, omega2 log-spaced over [0.1, 1e4] (x
  // gamma in {0, 1, 4} when learned) on the coarse grid, so the answer is the global minimum; off: the
  // minimum nearest the given start.
  bool scan = true;
  int scan_points = 26;
};

struct Optimum {
  bool valid = false;        // false: no position key (the level is undetermined) or a singular system
  std::vector<double> tau;   // grid nodes, increasing, 0 .. 1 (a breakpoint appears once)
  Eigen::MatrixXd y;         // 3 x nodes: the optimal curve at the nodes
  double omega2 = 0, gamma = 0;
  Eigen::Vector3d anchor = Eigen::Vector3d::Zero();
  double objective = 0;      // J at the optimum (the integral, summed over the axes)
  int solves = 0;            // linear solves it took
  // The curve at any tau in [0, 1]: cubic Hermite between nodes with finite-difference slopes.
  Eigen::Vector3d at(double tau) const;
};

// The optimal curve for the given stiffness and damping (and the optimal anchor when learn_anchor).
Optimum spring_curve(const std::vector<UnitKey>& keys, const OracleSpring& spring, const OracleOptions& options = {});
// The optimum over the learned parameters too (learn_omega, learn_gamma, learn_anchor).
Optimum spring_optimum(const std::vector<UnitKey>& keys, const OracleSpring& spring, const OracleOptions& options = {});
// The optimal curve at an optimum's stiffness, damping and anchor, held fixed, on `options`' grid: the
// curve of a search made on a coarser grid (spring's gravity as given).
Optimum spring_curve_at(const std::vector<UnitKey>& keys, const OracleSpring& spring, const Optimum& optimum, const OracleOptions& options);

}  // namespace pinnbake::fit
