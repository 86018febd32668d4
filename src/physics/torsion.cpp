#include "physics/torsion.h"

#include <cmath>

namespace pinnbake::physics {

namespace {

// Below this half-angle (radians) sin(a)/a and its derivative are taken from their Taylor series, which
// are exact to double precision there.
constexpr double kSeriesAngle = 1e-4;
// Below this |sin| of the half-angle a rotation has no axis of its own (the identity, or a whole turn).
constexpr double kMinAxis = 1e-12;

// sin(a)/a and (d/da (sin(a)/a)) / a.
void sinc_terms(double a, double* s, double* ds_over_a) {
  if (a < kSeriesAngle) {
    *s = 1 - a * a / 6;
    *ds_over_a = -1.0 / 3 + a * a / 30;
  } else {
    *s = std::sin(a) / a;
    *ds_over_a = (a * std::cos(a) - std::sin(a)) / (a * a * a);
  }
}

}  // namespace

Eigen::Vector4d to_xyzw(const Eigen::Quaterniond& q) { return {q.x(), q.y(), q.z(), q.w()}; }
Eigen::Quaterniond from_xyzw(const double* v) { return Eigen::Quaterniond(v[3], v[0], v[1], v[2]); }

Eigen::Quaterniond rotation_exp(const Eigen::Vector3d& theta) {
  const Eigen::Vector3d v = 0.5 * theta;
  double s = 0, ds = 0;
  sinc_terms(v.norm(), &s, &ds);
  const Eigen::Vector3d xyz = s * v;
  return Eigen::Quaterniond(std::cos(v.norm()), xyz[0], xyz[1], xyz[2]);
}

Eigen::Matrix<double, 4, 3> rotation_exp_jacobian(const Eigen::Vector3d& theta) {
  const Eigen::Vector3d v = 0.5 * theta;
  double s = 0, ds = 0;
  sinc_terms(v.norm(), &s, &ds);
  Eigen::Matrix<double, 4, 3> J;
  J.topRows<3>() = s * Eigen::Matrix3d::Identity() + ds * v * v.transpose();
  J.row(3) = -s * v.transpose();
  return 0.5 * J;  // d v / d theta = 1/2
}

Eigen::Vector3d rotation_log(const Eigen::Quaterniond& q_in) {
  const Eigen::Quaterniond q = q_in.w() < 0 ? Eigen::Quaterniond(-q_in.coeffs()) : q_in;
  const Eigen::Vector3d xyz = q.vec();
  const double sn = xyz.norm();
  if (sn < kMinAxis) return 2 * xyz;  // atan2(sn, w) ~ sn
  return xyz * (2 * std::atan2(sn, q.w()) / sn);
}

std::vector<Eigen::Vector3d> rotation_vectors(const Eigen::Quaterniond& anchor,
                                              const std::vector<Eigen::Quaterniond>& rotations,
                                              std::vector<double>* signs) {
  std::vector<Eigen::Vector3d> out;
  if (signs) signs->clear();
  const Eigen::Quaterniond inv = anchor.conjugate();
  // The equivalent of q's principal rotation vector closest to `near`.
  const auto closest = [&](const Eigen::Quaterniond& q, const Eigen::Vector3d& prev, const Eigen::Vector3d& near) {
    const Eigen::Vector3d principal = rotation_log(inv * q.normalized());
    const double angle = principal.norm();
    // Without an axis of its own (identity relative to the anchor) whole turns go along the previous axis.
    const Eigen::Vector3d axis = angle > kMinAxis ? Eigen::Vector3d(principal / angle)
                                 : prev.norm() > kMinAxis ? Eigen::Vector3d(prev.normalized())
                                                          : Eigen::Vector3d::UnitX();
    const double m0 = std::round((axis.dot(near) - angle) / (2 * M_PI));
    Eigen::Vector3d best = principal;
    for (double m = m0 - 1; m <= m0 + 1; ++m) {
      const Eigen::Vector3d c = principal + 2 * M_PI * m * axis;
      if ((c - near).norm() < (best - near).norm()) best = c;
    }
    return best;
  };
  for (std::size_t k = 0; k < rotations.size(); ++k) {
    const Eigen::Quaterniond& q = rotations[k];
    Eigen::Vector3d best = rotation_log(inv * q.normalized());
    if (!out.empty()) {
      // The way playback turns: the slerp between the keys, on the short side (q_k negated when the
      // keys' dot product is negative; at exactly 180 degrees, as the keys' signs have it). Its midpoint
      // picks, of the equivalents, the one the played turn reaches, which at 180 degrees is not decided
      // by the distance to the previous key alone.
      const Eigen::Vector3d& prev = out.back();
      const Eigen::Vector4d a = rotations[k - 1].normalized().coeffs(), b = q.normalized().coeffs();
      const Eigen::Vector4d mid = a + (a.dot(b) < 0 ? -b : b);
      if (mid.norm() > kMinAxis) {
        const Eigen::Vector3d half = closest(Eigen::Quaterniond(mid.normalized()), prev, prev);
        best = closest(q, prev, 2 * half - prev);
      } else {
        best = closest(q, prev, prev);
      }
    }
    out.push_back(best);
    if (signs) signs->push_back((anchor * rotation_exp(best)).coeffs().dot(q.coeffs()) < 0 ? -1.0 : 1.0);
  }
  return out;
}

Eigen::Vector3d rotation_vector_rate(const Eigen::Quaterniond& anchor, const Eigen::Vector3d& theta,
                                     const Eigen::Vector4d& dq) {
  // anchor^-1 (as a left product) on the quaternion rate
  const Eigen::Quaterniond r = anchor.conjugate() * Eigen::Quaterniond(dq[3], dq[0], dq[1], dq[2]);
  const Eigen::Matrix<double, 4, 3> J = rotation_exp_jacobian(theta);
  return (J.transpose() * J).ldlt().solve(J.transpose() * to_xyzw(r));
}

double rotation_angle(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b) {
  // From |a - b| and |a + b| (as the slerp does): accurate for nearly equal rotations, where acos is not.
  const Eigen::Vector4d u = a.normalized().coeffs(), w = b.normalized().coeffs();
  const double d = (u - w).norm(), s = (u + w).norm();
  return 4 * std::atan2(std::min(d, s), std::max(d, s));
}

}  // namespace pinnbake::physics
