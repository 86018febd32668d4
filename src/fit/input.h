// The network's input coordinate. The fit feeds the network xi = 2 tau - 1 in [-1, 1] (tanh nets train
// better on centred inputs) and converts its derivative streams to tau-derivatives right after the forward
// pass and back before the backward pass (the same scaling: d/dtau = 2 d/dxi). Exposed so the benchmark
// runs the fit's exact epoch.
#pragma once

#include <Eigen/Core>

namespace pinnbake::fit {

// The network input for unit times tau: a 1 x n row of xi = 2 tau - 1.
Eigen::MatrixXd net_input(const Eigen::VectorXd& tau);

// Scales the derivative streams of `streams` (laid out like nn::Workspace::out, n points, streams up to
// `order`) between xi- and tau-derivatives; the same factors serve outputs and their adjoints.
void to_tau_derivatives(Eigen::MatrixXd& streams, int n, int order);

}  // namespace pinnbake::fit
