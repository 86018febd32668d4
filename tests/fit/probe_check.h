// Shared by the fit tests: an objective's exact gradient against central differences.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>

#include "fit/train.h"

namespace pinnbake::fit::test {

// The worst relative error of probe's gradient over every coordinate, at a point moved off the start (a
// start can sit where some terms vanish). Components below 1e-7 of the gradient's largest are compared
// absolutely against that scale and never count.
inline double worst_gradient_error(const ObjectiveProbe& probe) {
  Eigen::VectorXd x = probe.x0;
  for (Eigen::Index i = 0; i < x.size(); ++i) x[i] += 0.05 * std::sin(1.7 * static_cast<double>(i) + 0.3);
  Eigen::VectorXd g;
  probe.f(x, &g);
  if (g.size() != x.size()) return INFINITY;
  double worst = 0;
  for (Eigen::Index i = 0; i < x.size(); ++i) {
    const double h = 1e-6 * std::max(1.0, std::abs(x[i]));
    Eigen::VectorXd a = x, b = x;
    a[i] += h;
    b[i] -= h;
    const double fd = (probe.f(a, nullptr) - probe.f(b, nullptr)) / (2 * h);
    const double rel = std::abs(fd - g[i]) / std::max(1e-8, std::max(std::abs(fd), std::abs(g[i])));
    if (std::abs(fd - g[i]) > 1e-7 * g.cwiseAbs().maxCoeff()) worst = std::max(worst, rel);
  }
  return worst;
}

// The least-squares form of a probe (ObjectiveProbe::residuals) at a point moved off the start: the worst of
// | |R|^2 - f | / f, |2 J^T R - grad f| / |grad f| and, along `directions` seeded directions v, the
// Jacobian's J v against central differences of R (relative to |J v|). INFINITY without the form.
inline double worst_residual_error(const ObjectiveProbe& probe, int directions = 6) {
  if (!probe.residuals) return INFINITY;
  Eigen::VectorXd x = probe.x0;
  for (Eigen::Index i = 0; i < x.size(); ++i) x[i] += 0.05 * std::sin(1.7 * static_cast<double>(i) + 0.3);
  Eigen::VectorXd R, g, Rp, Rm;
  Eigen::MatrixXd Jt;
  if (!probe.residuals(x, R, &Jt)) return INFINITY;
  const double loss = probe.f(x, &g);
  double worst = std::abs(R.squaredNorm() - loss) / loss;
  worst = std::max(worst, (2 * Jt * R - g).norm() / g.norm());
  for (int d = 0; d < directions; ++d) {
    Eigen::VectorXd v(x.size());
    for (Eigen::Index i = 0; i < x.size(); ++i) v[i] = std::sin(2.3 * static_cast<double>(i) * (d + 1) + 0.7 * d);
    const double h = 1e-6;
    probe.residuals(x + h * v, Rp, nullptr);
    probe.residuals(x - h * v, Rm, nullptr);
    const Eigen::VectorXd Jv = Jt.transpose() * v;
    worst = std::max(worst, ((Rp - Rm) / (2 * h) - Jv).norm() / Jv.norm());
  }
  return worst;
}

}  // namespace pinnbake::fit::test
