#include "fit/interpolant.h"

#include <algorithm>

namespace pinnbake::fit {

namespace {

// Tangents of the natural cubic spline through (tau_i, y_i), i.e. the C2 interpolant with zero end
// curvature (Thomas algorithm on the second derivatives).
std::vector<Eigen::Vector3d> natural_spline_tangents(const std::vector<double>& t, const std::vector<Eigen::Vector3d>& y) {
  const int K = static_cast<int>(t.size());
  std::vector<Eigen::Vector3d> m(K, Eigen::Vector3d::Zero());
  if (K < 2) return m;
  if (K == 2) {
    m[0] = m[1] = (y[1] - y[0]) / (t[1] - t[0]);
    return m;
  }
  std::vector<double> h(K - 1);
  for (int i = 0; i + 1 < K; ++i) h[i] = t[i + 1] - t[i];
  // Interior equations i = 1..K-2: h_{i-1} M_{i-1} + 2 (h_{i-1} + h_i) M_i + h_i M_{i+1} = rhs_i, M_0 = M_{K-1} = 0.
  std::vector<Eigen::Vector3d> M(K, Eigen::Vector3d::Zero()), rhs(K, Eigen::Vector3d::Zero());
  std::vector<double> diag(K, 0), upper(K, 0);
  for (int i = 1; i + 1 < K; ++i) {
    diag[i] = 2 * (h[i - 1] + h[i]);
    upper[i] = h[i];
    rhs[i] = 6 * ((y[i + 1] - y[i]) / h[i] - (y[i] - y[i - 1]) / h[i - 1]);
  }
  for (int i = 2; i + 1 < K; ++i) {
    const double w = h[i - 1] / diag[i - 1];
    diag[i] -= w * upper[i - 1];
    rhs[i] -= w * rhs[i - 1];
  }
  for (int i = K - 2; i >= 1; --i) M[i] = (rhs[i] - upper[i] * M[i + 1]) / diag[i];
  for (int i = 0; i + 1 < K; ++i) m[i] = (y[i + 1] - y[i]) / h[i] - h[i] * (2 * M[i] + M[i + 1]) / 6;
  m[K - 1] = (y[K - 1] - y[K - 2]) / h[K - 2] + h[K - 2] * (M[K - 2] + 2 * M[K - 1]) / 6;
  return m;
}

}  // namespace

KeyInterpolant::KeyInterpolant(const std::vector<UnitKey>& keys) {
  const int K = static_cast<int>(keys.size());
  Y_.setZero(3, K);
  V_.setZero(3, K);
  T_.setZero(K, K);
  U_.setZero(K, K);
  for (int k = 0; k < K; ++k) {
    const UnitKey& key = keys[static_cast<std::size_t>(k)];
    tau_.push_back(key.tau);
    if (key.has_position) Y_.col(k) = key.y;
    else no_position_.push_back(k);
    if (key.has_velocity) {
      V_.col(k) = key.v;
      U_(k, k) = 1;
    }
  }
  // The spline's tangents are linear in the key values: one solve per three unit data columns.
  for (int k0 = 0; k0 < K; k0 += 3) {
    std::vector<Eigen::Vector3d> y(static_cast<std::size_t>(K), Eigen::Vector3d::Zero());
    for (int c = 0; c < 3 && k0 + c < K; ++c) y[static_cast<std::size_t>(k0 + c)][c] = 1;
    const std::vector<Eigen::Vector3d> m = natural_spline_tangents(tau_, y);
    for (int i = 0; i < K; ++i)
      if (U_(i, i) == 0)
        for (int c = 0; c < 3 && k0 + c < K; ++c) T_(i, k0 + c) = m[static_cast<std::size_t>(i)][c];
  }
}

KeyInterpolant::Weights KeyInterpolant::weights(const Eigen::VectorXd& tau) const {
  const int n = static_cast<int>(tau.size()), K = keys();
  Weights w;
  for (int j = 0; j < 3; ++j) {
    w.A[j].setZero(n, K);
    w.B[j].setZero(n, K);
  }
  if (K == 0) return w;
  for (int p = 0; p < n; ++p) {
    const double t = tau[p];
    // The weights of y and m (dy/dtau) at the interval's ends a, b in g, g', g''.
    int ends[2] = {0, 0}, count = 2;
    double wy[3][2] = {}, wm[3][2] = {};
    if (K == 1 || t < tau_.front() || t > tau_.back()) {
      ends[0] = (K == 1 || t < tau_.front()) ? 0 : K - 1;
      count = 1;
      wy[0][0] = 1;
      wm[0][0] = t - tau_[static_cast<std::size_t>(ends[0])];
      wm[1][0] = 1;
    } else {
      // The key times themselves belong to the interval on their right (the last to the last interval),
      // so the curvature at a key is the inside one.
      const int a = std::clamp(static_cast<int>(std::upper_bound(tau_.begin(), tau_.end(), t) - tau_.begin()) - 1, 0, K - 2);
      ends[0] = a;
      ends[1] = a + 1;
      const double h = tau_[static_cast<std::size_t>(a + 1)] - tau_[static_cast<std::size_t>(a)];
      const double s = (t - tau_[static_cast<std::size_t>(a)]) / h, s2 = s * s, s3 = s2 * s;
      wy[0][0] = 2 * s3 - 3 * s2 + 1, wy[0][1] = -2 * s3 + 3 * s2;
      wm[0][0] = (s3 - 2 * s2 + s) * h, wm[0][1] = (s3 - s2) * h;
      wy[1][0] = (6 * s2 - 6 * s) / h, wy[1][1] = (-6 * s2 + 6 * s) / h;
      wm[1][0] = 3 * s2 - 4 * s + 1, wm[1][1] = 3 * s2 - 2 * s;
      wy[2][0] = (12 * s - 6) / (h * h), wy[2][1] = (-12 * s + 6) / (h * h);
      wm[2][0] = (6 * s - 4) / h, wm[2][1] = (6 * s - 2) / h;
    }
    for (int j = 0; j < 3; ++j)
      for (int e = 0; e < count; ++e) {
        const int k = ends[e];
        w.A[j](p, k) += wy[j][e];
        w.A[j].row(p) += wm[j][e] * T_.row(k);
        w.B[j](p, k) += wm[j][e] * U_(k, k);
      }
  }
  for (int k : no_position_)
    for (int j = 0; j < 3; ++j) w.A[j].col(k).setZero();
  return w;
}

Eigen::MatrixXd KeyInterpolant::values(const Weights& w) const {
  const int n = static_cast<int>(w.A[0].rows());
  Eigen::MatrixXd g(3, 3 * n);
  for (int j = 0; j < 3; ++j) g.middleCols(j * n, n) = Y_ * w.A[j].transpose() + V_ * w.B[j].transpose();
  return g;
}

std::vector<UnitKey> misses_of(std::vector<UnitKey> keys, const Baseline& b) {
  for (UnitKey& k : keys) {
    const Eigen::Matrix3d at = b(k.tau);
    if (k.has_position) k.y -= at.col(0);
    if (k.has_velocity) k.v -= at.col(1);
  }
  return keys;
}

}  // namespace pinnbake::fit
