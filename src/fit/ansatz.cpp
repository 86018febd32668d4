#include "fit/ansatz.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace pinnbake::fit {

namespace {

// sin(pi s) that is exactly 0 at s = 0 and s = 1, so D vanishes exactly at the key times.
double sin_pi(double s) { return std::sin(M_PI * std::min(s, 1 - s)); }

}  // namespace

Ansatz::Ansatz(const std::vector<UnitKey>& keys, KeyMode mode) : mode_(mode), keys_(keys) {
  key_points_.resize(1, static_cast<Eigen::Index>(keys.size()));
  for (std::size_t i = 0; i < keys.size(); ++i) {
    key_points_(0, static_cast<Eigen::Index>(i)) = keys[i].tau;
    position_keys_ += keys[i].has_position ? 1 : 0;
    velocity_keys_ += keys[i].has_velocity ? 1 : 0;
  }
  if (mode_ == KeyMode::soft) return;
  if (position_keys_ < static_cast<int>(keys.size())) fail(Exit::internal, "fit: the Ansatz's exact keys need a position at every key");
  interpolant_ = KeyInterpolant(keys);
  for (const UnitKey& k : keys) {
    tau_.push_back(k.tau);
    order_.push_back(k.has_velocity ? 2 : 1);
  }
}

void Ansatz::at(double tau, Eigen::Matrix3d* g, Eigen::Vector3d* D) const {
  const Tabulated t = tabulate(Eigen::VectorXd::Constant(1, tau));
  *g = t.g;
  *D = t.D.col(0);
}

Eigen::Vector3d Ansatz::D_at(double tau) const {
  if (mode_ == KeyMode::soft) return Eigen::Vector3d(1, 0, 0);
  const int K = static_cast<int>(tau_.size());
  if (K == 1 || tau < tau_.front() || tau > tau_.back()) {
    const int e = (K == 1 || tau < tau_.front()) ? 0 : K - 1;
    const double dt = tau - tau_[e];
    // Sign: D' must match the neighbouring interval's D' at the key (see the header).
    const double sign = (K == 1 || e == 0) ? 1.0 : ((K - 2) % 2 == 0 ? -1.0 : 1.0);
    if (order_[e] == 1) return Eigen::Vector3d(sign * dt, sign, 0);
    return Eigen::Vector3d(dt * dt, 2 * dt, 2);
  }
  const int i = std::clamp(static_cast<int>(std::upper_bound(tau_.begin(), tau_.end(), tau) - tau_.begin()) - 1, 0, K - 2);
  const double h = tau_[i + 1] - tau_[i];
  const double s = (tau - tau_[i]) / h;
  // phi(s) = sin(pi s)/pi * a(s) * b(s), a = s or 1, b = 1 - s or 1.
  const double sn = sin_pi(s) / M_PI, sn1 = std::cos(M_PI * s), sn2 = -M_PI * std::sin(M_PI * s);
  const bool left = order_[i] == 2, right = order_[i + 1] == 2;
  const double a = left ? s : 1, a1 = left ? 1 : 0;
  const double b = right ? 1 - s : 1, b1 = right ? -1 : 0;
  const double ab = a * b, ab1 = a1 * b + a * b1, ab2 = 2 * a1 * b1;
  const double phi = sn * ab, phi1 = sn1 * ab + sn * ab1, phi2 = sn2 * ab + 2 * sn1 * ab1 + sn * ab2;
  const double sigma = (i % 2 == 0) ? 1.0 : -1.0;
  return Eigen::Vector3d(sigma * h * phi, sigma * phi1, sigma * phi2 / h);
}

Ansatz::Tabulated Ansatz::tabulate(const Eigen::VectorXd& tau) const {
  Tabulated t;
  t.n = static_cast<int>(tau.size());
  t.g = mode_ == KeyMode::soft ? Eigen::MatrixXd::Zero(3, 3 * t.n) : interpolant_.values(interpolant_.weights(tau));
  t.D.resize(3, t.n);
  for (int j = 0; j < t.n; ++j) t.D.col(j) = D_at(tau[j]);
  return t;
}

void Ansatz::wrap(const Tabulated& t, const Eigen::MatrixXd& N, int order, Eigen::MatrixXd* f) {
  const int n = t.n;
  f->resize(3, (1 + order) * n);
  const auto D = t.D.row(0).replicate<3, 1>().array();
  const auto D1 = t.D.row(1).replicate<3, 1>().array();
  const auto N0 = N.middleCols(0, n).array();
  const auto N1 = N.middleCols(n, n).array();
  f->middleCols(0, n) = t.g.middleCols(0, n).array() + D * N0;
  f->middleCols(n, n) = t.g.middleCols(n, n).array() + D1 * N0 + D * N1;
  if (order == 2) {
    const auto D2 = t.D.row(2).replicate<3, 1>().array();
    const auto N2 = N.middleCols(2 * n, n).array();
    f->middleCols(2 * n, n) = t.g.middleCols(2 * n, n).array() + D2 * N0 + 2 * D1 * N1 + D * N2;
  }
}

void Ansatz::linear_wrap(const Tabulated& t, const Eigen::Ref<const Eigen::MatrixXd>& N, int order, Eigen::Ref<Eigen::MatrixXd> f) {
  const int n = t.n;
  const auto D = t.D.row(0).transpose().asDiagonal();
  const auto D1 = t.D.row(1).transpose().asDiagonal();
  f.middleCols(0, n) = N.middleCols(0, n) * D;
  f.middleCols(n, n) = N.middleCols(0, n) * D1 + N.middleCols(n, n) * D;
  if (order == 2) {
    const auto D2 = t.D.row(2).transpose().asDiagonal();
    f.middleCols(2 * n, n) = N.middleCols(0, n) * D2 + 2 * (N.middleCols(n, n) * D1) + N.middleCols(2 * n, n) * D;
  }
}

void Ansatz::adjoint(const Tabulated& t, const Eigen::MatrixXd& df, int order, Eigen::MatrixXd* dN) {
  const int n = t.n;
  dN->resize(3, (1 + order) * n);
  const auto D = t.D.row(0).replicate<3, 1>().array();
  const auto D1 = t.D.row(1).replicate<3, 1>().array();
  const auto F0 = df.middleCols(0, n).array();
  const auto F1 = df.middleCols(n, n).array();
  if (order == 2) {
    const auto D2 = t.D.row(2).replicate<3, 1>().array();
    const auto F2 = df.middleCols(2 * n, n).array();
    dN->middleCols(0, n) = D * F0 + D1 * F1 + D2 * F2;
    dN->middleCols(n, n) = D * F1 + 2 * D1 * F2;
    dN->middleCols(2 * n, n) = D * F2;
  } else {
    dN->middleCols(0, n) = D * F0 + D1 * F1;
    dN->middleCols(n, n) = D * F1;
  }
}

std::unique_ptr<KeyConstraint::Table> Ansatz::table(const Eigen::MatrixXd& points) const {
  return std::make_unique<Tabulated>(tabulate(points.row(0).transpose()));
}

void Ansatz::wrap(const Table& t, const Eigen::MatrixXd& N, int order, physics::Streams* f) const {
  f->n = t.n;
  f->dims = 1;
  f->order = order;
  wrap(static_cast<const Tabulated&>(t), N, order, &f->data);
}

void Ansatz::adjoint(const Table& t, const physics::Streams& df, Eigen::MatrixXd* dN) const {
  adjoint(static_cast<const Tabulated&>(t), df.data, df.order, dN);
}

double Ansatz::key_loss(const physics::Streams& f, double weight, physics::Streams* df, std::vector<double>* per_key) const {
  const int K = static_cast<int>(keys_.size());
  if (per_key) per_key->assign(static_cast<std::size_t>(K), 0.0);
  double Lp = 0, Lv = 0;
  for (int k = 0; k < K; ++k) {
    const UnitKey& key = keys_[static_cast<std::size_t>(k)];
    double miss = 0;
    if (key.has_position) {
      const Eigen::Vector3d e = f.data.col(k) - key.y;
      Lp += e.squaredNorm() / position_keys_;
      miss = e.squaredNorm();
      if (df) df->data.col(k) += weight * 2 * e / position_keys_;
    }
    if (key.has_velocity) {
      const Eigen::Vector3d ev = f.data.col(K + k) - key.v;
      Lv += ev.squaredNorm() / velocity_keys_;
      miss += ev.squaredNorm();
      if (df) df->data.col(K + k) += weight * 2 * ev / velocity_keys_;
    }
    if (per_key) (*per_key)[static_cast<std::size_t>(k)] = miss;
  }
  return Lp + Lv;
}

}  // namespace pinnbake::fit
