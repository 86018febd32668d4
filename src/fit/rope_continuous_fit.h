// The u-input rope model (RopeSettings::model continuous, `--rope-model continuous`): one network
// f(tau, u) -> (position, tension) per time window, u in [0, 1] along the chain by cumulative rest length,
// trained on the rope PDE (physics/rope_continuous.h) at (tau, u) collocation points by fit_rope's loop
// (fit/rope_fit.h) like the segment model's windows. The constraint (the window's KeyConstraint):
//     y(tau, u) = b(tau, u) + g(tau, u) + D(tau, u) N_y(tau, u),   P(tau, u) = P_b(tau, u) + (1 - u) N_P(tau, u)
//   - b: with the baseline (RopeSettings::baseline, as the segment model decides it) the integrator's
//     chain from the window's start state, its nodes joined along u by natural cubic splines (positions,
//     velocities and accelerations alike), the top's node replaced by the top's exact motion; without,
//     the start state's splines X0(u) + tau V0(u) plus the top's move since the window start, faded
//     out along the chain by (1 - u). Either way b(tau, 0) is the top's motion and b(0, u), b_tau(0, u) the
//     start state's splines;
//   - D = u tau^2 (no keys in the window): the top exact (u = 0), the start state exact (tau = 0, with
//     its velocity); with keys on nodes below the top (at the window's end: windows end at key times),
//     D = u tau^2 ((1 - tau) + B(u)), B >= 0 a polynomial vanishing at the keyed nodes' u, and
//     g = tau^2 m(u), m the natural spline through 0 at the top and the keys' misses of b: keys met to
//     rounding whatever N does;
//   - P_b: the baseline's segment tensions at the segments' middles and 0 at the free end, joined by a
//     spline in u (without the baseline: the static tension g (1 - u)); the factor (1 - u) keeps the
//     free end's tension zero.
// The start state carried into the next window is the nodes' (positions and velocities at tau = 1): exact
// at the nodes, the splines in between. Soft keys are not offered (check_rope_settings).
// Colliders (RopeProblem::colliders): the table fills the prescribed rows physics/rope_continuous.h reads
// after the network's (each point's u, every collider's shape at the point's time), the contacts and the
// term's weight as the segment model's (RopeSettings::collider_weight). The external accelerations
// (RopeProblem::external) are not in the continuous residual.
#pragma once

#include <memory>
#include <vector>

#include "fit/rope_fit.h"

namespace pinnbake::fit {

// Collocation per window: a jittered grid of times x places along the chain.
constexpr int kContinuousTimes = 12, kContinuousPlaces = 12;

std::unique_ptr<RopeWindowProblem> continuous_window(const RopeProblem& p, const RopeSettings& s, const physics::ChainState& state,
                                                     double start, double length, int first_column, std::vector<double>* column_times);

}  // namespace pinnbake::fit
