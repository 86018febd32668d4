// The network's input coordinates. The fit feeds the network xi = 2 c - 1 in [-1, 1] for every unit
// coordinate c in [0, 1] (tau, and u for the rope: tanh nets train better on centred inputs) and converts
// its derivative streams to unit-coordinate derivatives right after the forward pass and back before the
// backward pass (the same factors: d/dc = 2 d/dxi). Exposed so the benchmark runs the fit's exact epoch.
#pragma once

#include <Eigen/Core>

namespace pinnbake::fit {

// The network input for unit coordinates (dims x n, or a vector of taus for one input).
Eigen::MatrixXd net_input(const Eigen::MatrixXd& points);
Eigen::MatrixXd net_input(const Eigen::VectorXd& tau);

// Scales the derivative streams of `streams` (nn::Workspace::out layout, n points over `dims` inputs, up to
// `order`) between xi- and unit-coordinate derivatives; the same factors serve outputs and their adjoints.
void to_unit_derivatives(Eigen::MatrixXd& streams, int n, int dims, int order);
inline void to_tau_derivatives(Eigen::MatrixXd& streams, int n, int order) { to_unit_derivatives(streams, n, 1, order); }

}  // namespace pinnbake::fit
