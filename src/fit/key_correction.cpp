#include "fit/key_correction.h"

namespace pinnbake::fit {

KeyCorrection::KeyCorrection(const std::vector<UnitKey>& keys, Baseline baseline)
    : baseline_(std::move(baseline)), interpolant_(baseline_ ? misses_of(keys, baseline_) : keys), measure_(keys, KeyMode::soft) {}

Eigen::MatrixXd KeyCorrection::network_points(const Eigen::MatrixXd& points) const {
  const int n = static_cast<int>(points.cols()), K = interpolant_.keys();
  Eigen::MatrixXd all(1, n + K);
  all.leftCols(n) = points.row(0);
  for (int k = 0; k < K; ++k) all(0, n + k) = interpolant_.times()[static_cast<std::size_t>(k)];
  return all;
}

std::unique_ptr<KeyConstraint::Table> KeyCorrection::table(const Eigen::MatrixXd& points) const {
  auto t = std::make_unique<Table>();
  t->n = static_cast<int>(points.cols());
  t->w = interpolant_.weights(points.row(0).transpose());
  t->g = interpolant_.values(t->w);
  if (baseline_)
    for (int j = 0; j < t->n; ++j) {
      const Eigen::Matrix3d b = baseline_(points(0, j));
      for (int d = 0; d < 3; ++d) t->g.col(d * t->n + j) += b.col(d);
    }
  return t;
}

double KeyCorrection::baseline_correction(const Eigen::MatrixXd& points) const {
  const Eigen::MatrixXd g = interpolant_.values(interpolant_.weights(points.row(0).transpose()));
  return g.leftCols(points.cols()).colwise().norm().maxCoeff();
}

// N holds (1 + order) blocks of n + K columns: the points, then the keys.
void KeyCorrection::wrap(const KeyConstraint::Table& table, const Eigen::MatrixXd& N, int order, physics::Streams* f) const {
  const Table& t = static_cast<const Table&>(table);
  const int n = t.n, K = interpolant_.keys(), m = n + K;
  f->n = n;
  f->dims = 1;
  f->order = order;
  f->data.resize(3, (1 + order) * n);
  const auto key_values = N.middleCols(n, K), key_rates = N.middleCols(m + n, K);
  for (int j = 0; j <= order; ++j) {
    auto fj = f->data.middleCols(j * n, n);
    fj = N.middleCols(j * m, n) + t.g.middleCols(j * n, n);
    fj.noalias() -= key_values * t.w.A[j].transpose();
    fj.noalias() -= key_rates * t.w.B[j].transpose();
  }
}

bool KeyCorrection::linear_wrap(const KeyConstraint::Table& table, const Eigen::MatrixXd& N, int order, Eigen::MatrixXd* f) const {
  const Table& t = static_cast<const Table&>(table);
  const int n = t.n, K = interpolant_.keys(), m = n + K;
  f->resize(N.rows(), (1 + order) * n);
  const auto key_values = N.middleCols(n, K), key_rates = N.middleCols(m + n, K);
  for (int j = 0; j <= order; ++j) {
    auto fj = f->middleCols(j * n, n);
    fj = N.middleCols(j * m, n);
    fj.noalias() -= key_values * t.w.A[j].transpose();
    fj.noalias() -= key_rates * t.w.B[j].transpose();
  }
  return true;
}

void KeyCorrection::adjoint(const KeyConstraint::Table& table, const physics::Streams& df, Eigen::MatrixXd* dN) const {
  const Table& t = static_cast<const Table&>(table);
  const int n = t.n, K = interpolant_.keys(), m = n + K;
  dN->setZero(3, (1 + df.order) * m);
  for (int j = 0; j <= df.order; ++j) {
    const auto F = df.data.middleCols(j * n, n);
    dN->middleCols(j * m, n) = F;
    dN->middleCols(n, K).noalias() -= F * t.w.A[j];
    dN->middleCols(m + n, K).noalias() -= F * t.w.B[j];
  }
}

}  // namespace pinnbake::fit
