#include "physics/spring.h"

#include <cmath>

namespace pinnbake::physics {

namespace {

// Below this nondimensional distance from the anchor the direction (x - a)/|x - a| is undefined; with a
// rest length the force is then taken along the last finite direction's magnitude only.
constexpr double kMinAnchorDistance = 1e-12;

struct SpringForce {
  Eigen::Vector3d F;  // (|d| - L0) d/|d|
  double rho;         // |d|
  // J v for the Jacobian dF/dy (symmetric).
  Eigen::Vector3d apply_jacobian(const Eigen::Vector3d& d, double L0, const Eigen::Vector3d& v) const {
    if (L0 == 0) return v;
    return v - L0 * (v / rho - d * (d.dot(v) / (rho * rho * rho)));
  }
};

SpringForce spring_force(const Eigen::Vector3d& d, double L0) {
  SpringForce s;
  s.rho = std::max(d.norm(), kMinAnchorDistance);
  s.F = L0 == 0 ? d : Eigen::Vector3d(d * ((s.rho - L0) / s.rho));
  return s;
}

}  // namespace

double softplus(double x) { return x > 30 ? x : std::log1p(std::exp(x)); }
double softplus_inverse(double y) { return y > 30 ? y : std::log(std::expm1(y)); }
double sigmoid(double x) { return 1 / (1 + std::exp(-x)); }

Spring::Spring(const SpringConstants& c) : c_(c) {}

int Spring::num_params() const { return (c_.learn_omega ? 1 : 0) + (c_.learn_gamma ? 1 : 0) + (c_.learn_anchor ? 3 : 0); }

std::vector<double> Spring::initial_params() const {
  std::vector<double> p;
  if (c_.learn_omega) p.push_back(std::log(c_.omega2));
  // softplus^-1 of 0 is -inf: a learnable damping starts slightly above zero.
  if (c_.learn_gamma) p.push_back(softplus_inverse(std::max(c_.gamma, 1e-3)));
  if (c_.learn_anchor)
    for (int i = 0; i < 3; ++i) p.push_back(c_.anchor[i]);
  return p;
}

SpringConstants Spring::resolve(const double* theta) const {
  SpringConstants k = c_;
  int i = 0;
  if (c_.learn_omega) k.omega2 = std::exp(theta[i++]);
  if (c_.learn_gamma) k.gamma = softplus(theta[i++]);
  if (c_.learn_anchor) {
    k.anchor = Eigen::Vector3d(theta[i], theta[i + 1], theta[i + 2]);
    i += 3;
  }
  return k;
}

std::vector<std::string> Spring::terms() const { return {"momentum", "energy"}; }

Evaluation Spring::evaluate(const Streams& fs, const double* theta, const std::vector<double>& weights, Streams* dfs,
                            double* dtheta) const {
  const int n = fs.n;
  const Eigen::MatrixXd& f = fs.data;
  Eigen::MatrixXd* df = dfs ? &dfs->data : nullptr;
  const double w_m = weights[0], w_e = weights[1];
  const SpringConstants k = resolve(theta);
  const double inv2 = 1 / (c_.residual_scale * c_.residual_scale);
  const double L0 = k.rest_length;
  const bool from_key = !k.energy && k.energy_key_position && k.energy_key_velocity;
  const bool energy_on = w_e != 0 && (k.energy || from_key);

  // Reference energy and its derivatives (it moves with omega2 and the anchor when taken from a key).
  double h0 = 0, dh0_domega2 = 0;
  Eigen::Vector3d dh0_danchor = Eigen::Vector3d::Zero();
  if (energy_on) {
    if (k.energy) {
      h0 = *k.energy;
    } else {
      const Eigen::Vector3d d = *k.energy_key_position - k.anchor;
      const SpringForce s = spring_force(d, L0);
      h0 = 0.5 * k.energy_key_velocity->squaredNorm() + 0.5 * k.omega2 * (s.rho - L0) * (s.rho - L0) -
           k.gravity.dot(*k.energy_key_position);
      dh0_domega2 = 0.5 * (s.rho - L0) * (s.rho - L0);
      dh0_danchor = -k.omega2 * s.F;
    }
  }

  Evaluation t;
  t.pointwise.setZero(2, n);
  double mom = 0, en = 0;
  double g_omega2 = 0, g_gamma = 0;
  Eigen::Vector3d g_anchor = Eigen::Vector3d::Zero();
  const double cm = w_m * 2.0 / n * inv2;
  const double ce_base = w_e * 2.0 / n * inv2;
  for (int j = 0; j < n; ++j) {
    const Eigen::Vector3d y = f.col(j), y1 = f.col(n + j), y2 = f.col(2 * n + j);
    const Eigen::Vector3d d = y - k.anchor;
    const SpringForce s = spring_force(d, L0);
    const Eigen::Vector3d r = y2 + k.gamma * y1 + k.omega2 * s.F - k.gravity;
    t.pointwise(0, j) = (r * std::sqrt(inv2)).squaredNorm();
    mom += r.squaredNorm();
    double e = 0;
    if (energy_on) {
      const double h = 0.5 * y1.squaredNorm() + 0.5 * k.omega2 * (s.rho - L0) * (s.rho - L0) - k.gravity.dot(y);
      e = h - h0;
      const double es = e * std::sqrt(inv2);
      t.pointwise(1, j) = es * es;
      en += e * e;
    }
    if (!df) continue;
    const Eigen::Vector3d dr = cm * r;
    df->col(2 * n + j) += dr;
    df->col(n + j) += k.gamma * dr;
    const Eigen::Vector3d Jdr = s.apply_jacobian(d, L0, dr);
    df->col(j) += k.omega2 * Jdr;
    g_omega2 += s.F.dot(dr);
    g_gamma += y1.dot(dr);
    g_anchor -= k.omega2 * Jdr;
    if (energy_on) {
      const double ce = ce_base * e;
      df->col(n + j) += ce * y1;
      df->col(j) += ce * (k.omega2 * s.F - k.gravity);
      g_omega2 += ce * (0.5 * (s.rho - L0) * (s.rho - L0) - dh0_domega2);
      g_anchor += ce * (-k.omega2 * s.F - dh0_danchor);
    }
  }
  t.terms = {mom * inv2 / n, energy_on ? en * inv2 / n : 0};
  if (df && dtheta) {
    int i = 0;
    if (c_.learn_omega) dtheta[i++] += g_omega2 * k.omega2;  // d omega2 / d log omega2 = omega2
    if (c_.learn_gamma) dtheta[i++] += g_gamma * sigmoid(theta[c_.learn_omega ? 1 : 0]);
    if (c_.learn_anchor)
      for (int a = 0; a < 3; ++a) dtheta[i++] += g_anchor[a];
  }
  return t;
}

bool Spring::linear_residual(const Streams& fs, const double* theta, const std::vector<double>& weights,
                             LinearResidual* out) const {
  const bool energy_on = weights[1] != 0 && (c_.energy || (c_.energy_key_position && c_.energy_key_velocity));
  if (c_.rest_length != 0 || energy_on) return false;
  const SpringConstants k = resolve(theta);
  const double s = 1 / c_.residual_scale;
  const double w = std::sqrt(weights[0]);
  const int n = fs.n;
  out->coef = {w * s * k.omega2, w * s * k.gamma, w * s};
  const auto y = fs.value(), y1 = fs.d(0), y2 = fs.dd(0);
  Eigen::MatrixXd r = y2 + k.gamma * y1 + k.omega2 * (y.colwise() - k.anchor);
  r.colwise() -= k.gravity;
  out->r = (w * s) * r;
  out->dtheta.setZero(3 * n, num_params());
  int i = 0;
  if (c_.learn_omega) out->dtheta.col(i++) = Eigen::Map<const Eigen::VectorXd>(Eigen::MatrixXd((w * s * k.omega2) * (y.colwise() - k.anchor)).data(), 3 * n);
  if (c_.learn_gamma) out->dtheta.col(i++) = Eigen::Map<const Eigen::VectorXd>(Eigen::MatrixXd((w * s * sigmoid(theta[c_.learn_omega ? 1 : 0])) * y1).data(), 3 * n);
  if (c_.learn_anchor)
    for (int a = 0; a < 3; ++a, ++i)
      for (int j = 0; j < n; ++j) out->dtheta(a + 3 * j, i) = -w * s * k.omega2;
  return true;
}

}  // namespace pinnbake::physics
