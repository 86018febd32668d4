// The rotation-vector maps of the rotational spring against closed forms and finite differences, and the
// linearised torsion physics (theta'' + gamma theta' + omega^2 theta = 0 on the rotation vector) against
// the exact rigid-body torsion on SO(3), integrated independently here.
#include "physics/torsion.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>

namespace pinnbake::physics {
namespace {

using Eigen::Quaterniond;
using Eigen::Vector3d;

Quaterniond axis_angle(const Vector3d& axis, double angle) { return Quaterniond(Eigen::AngleAxisd(angle, axis.normalized())); }

TEST(Torsion, ExpIsTheAxisAngleRotationAndLogInvertsIt) {
  const Vector3d axis = Vector3d(1, -2, 0.5).normalized();
  for (double a : {0.0, 1e-9, 1e-5, 0.3, 1.0, 2.0, 3.0}) {
    const Quaterniond q = rotation_exp(a * axis), want = axis_angle(axis, a);
    EXPECT_LT((q.coeffs() - want.coeffs()).norm(), 1e-15) << a;
    EXPECT_LT((rotation_log(q) - a * axis).norm(), 1e-14) << a;
    EXPECT_LT((rotation_log(Quaterniond(-q.coeffs())) - a * axis).norm(), 1e-14) << a;  // sign-free
  }
}

TEST(Torsion, ExpJacobianMatchesCentralDifferences) {
  const double h = 1e-6;
  for (const Vector3d& theta : {Vector3d(0, 0, 0), Vector3d(1e-5, 0, 2e-5), Vector3d(0.3, -0.2, 0.9), Vector3d(2, 1, -1.5)}) {
    const Eigen::Matrix<double, 4, 3> J = rotation_exp_jacobian(theta);
    for (int i = 0; i < 3; ++i) {
      const Vector3d e = Vector3d::Unit(i) * h;
      const Eigen::Vector4d fd = (to_xyzw(rotation_exp(theta + e)) - to_xyzw(rotation_exp(theta - e))) / (2 * h);
      EXPECT_LT((J.col(i) - fd).norm(), 1e-9) << theta.transpose() << " column " << i;
    }
  }
}

TEST(Torsion, SignFlippedKeysGiveTheSameRotationVectorsNoSpin) {
  const Quaterniond anchor = axis_angle(Vector3d(0, 0, 1), 0.5);
  const Vector3d axis = Vector3d(1, 2, 2).normalized();
  std::vector<Quaterniond> plain, flipped;
  for (int k = 0; k < 9; ++k) {
    const Quaterniond q = anchor * axis_angle(axis, 2.0 * std::cos(0.7 * k));
    plain.push_back(q);
    flipped.push_back(k % 2 ? Quaterniond(-q.coeffs()) : q);
  }
  std::vector<double> signs;
  const auto a = rotation_vectors(anchor, plain), b = rotation_vectors(anchor, flipped, &signs);
  for (int k = 0; k < 9; ++k) {
    EXPECT_LT((a[static_cast<size_t>(k)] - 2.0 * std::cos(0.7 * k) * axis).norm(), 1e-12) << k;
    EXPECT_LT((a[static_cast<size_t>(k)] - b[static_cast<size_t>(k)]).norm(), 1e-12) << k;
    EXPECT_EQ(signs[static_cast<size_t>(k)], k % 2 ? -1.0 : 1.0) << k;
  }
}

TEST(Torsion, ATurnPastHalfARevolutionKeepsGoing) {
  // 0, 100, ..., 700 degrees about one axis: the principal logs wrap at 180, the rotation vectors must not.
  const Vector3d axis = Vector3d(0.2, 1, -0.3).normalized();
  std::vector<Quaterniond> q;
  for (int k = 0; k < 8; ++k) q.push_back(axis_angle(axis, k * 100 * M_PI / 180));
  const auto theta = rotation_vectors(Quaterniond::Identity(), q);
  for (int k = 0; k < 8; ++k) EXPECT_LT((theta[static_cast<size_t>(k)] - k * 100 * M_PI / 180 * axis).norm(), 1e-12) << k;
}

TEST(Torsion, RotationVectorRateInvertsTheExpDerivative) {
  const Quaterniond anchor = axis_angle(Vector3d(1, 1, 0), 0.8);
  const Vector3d theta(0.4, -1.1, 0.7), rate(0.3, 0.9, -2.0);
  const Eigen::Vector4d de = rotation_exp_jacobian(theta) * rate;
  const Eigen::Vector4d dq = to_xyzw(anchor * Quaterniond(de[3], de[0], de[1], de[2]));
  EXPECT_LT((rotation_vector_rate(anchor, theta, dq) - rate).norm(), 1e-12);
  // A radial part (off the unit sphere, which playback normalises away) changes nothing.
  const Eigen::Vector4d radial = 0.7 * to_xyzw(anchor * rotation_exp(theta));
  EXPECT_LT((rotation_vector_rate(anchor, theta, dq + radial) - rate).norm(), 1e-12);
}

TEST(Torsion, RotationAngleIsSignFreeAndAccurateForTinyAngles) {
  const Quaterniond a = axis_angle(Vector3d(0, 1, 0), 0.3);
  for (double d : {1e-10, 1e-4, 0.5, 3.0}) {
    const Quaterniond b = a * axis_angle(Vector3d(1, 0, 0), d);
    EXPECT_NEAR(rotation_angle(a, b), d, 1e-15 + 1e-12 * d);
    EXPECT_NEAR(rotation_angle(a, Quaterniond(-b.coeffs())), d, 1e-15 + 1e-12 * d);
  }
}

// ---- the linearisation against the exact SO(3) torsion.
// Exact: q' = q (0, w/2) (body angular velocity w), I w' = -c w - kappa theta(q) (the potential
// kappa |theta|^2/2 exerts the body torque -kappa theta: J_r(theta)^-T theta = theta), isotropic inertia.
// Linear: theta'' = -gamma theta' - omega2 theta. Same start: theta(0), w(0) = J_r(theta0) theta'(0).

Eigen::Matrix3d hat(const Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}
// Right Jacobian of the exponential: body angular velocity w = J_r(theta) theta'.
Eigen::Matrix3d right_jacobian(const Vector3d& t) {
  const double a = t.norm();
  if (a < 1e-8) return Eigen::Matrix3d::Identity() - 0.5 * hat(t);
  return Eigen::Matrix3d::Identity() - (1 - std::cos(a)) / (a * a) * hat(t) + (a - std::sin(a)) / (a * a * a) * hat(t) * hat(t);
}

using State = Eigen::Matrix<double, 7, 1>;  // q (x, y, z, w), w

template <class F, class S>
S rk4(const F& f, const S& y, double h) {
  const S k1 = f(y), k2 = f(S(y + 0.5 * h * k1)), k3 = f(S(y + 0.5 * h * k2)), k4 = f(S(y + h * k3));
  return y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4);
}

// Max rotation angle between the exact and the linear motion over [0, duration].
double linearisation_error(const Vector3d& theta0, const Vector3d& rate0, double omega2, double gamma, double duration) {
  const int steps = 20000;
  const double h = duration / steps;
  auto exact = [&](const State& y) {
    const Quaterniond q(y[3], y[0], y[1], y[2]);
    const Vector3d w = y.tail<3>();
    const Quaterniond dq = q * Quaterniond(0, 0.5 * w.x(), 0.5 * w.y(), 0.5 * w.z());
    State d;
    d.head<4>() = to_xyzw(dq);
    d.tail<3>() = -gamma * w - omega2 * rotation_log(q.normalized());
    return d;
  };
  using Lin = Eigen::Matrix<double, 6, 1>;
  auto linear = [&](const Lin& y) {
    Lin d;
    d.head<3>() = y.tail<3>();
    d.tail<3>() = -gamma * y.tail<3>() - omega2 * y.head<3>();
    return d;
  };
  State e;
  e.head<4>() = to_xyzw(rotation_exp(theta0));
  e.tail<3>() = right_jacobian(theta0) * rate0;
  Lin l;
  l << theta0, rate0;
  double worst = 0;
  for (int i = 0; i < steps; ++i) {
    e = rk4(exact, e, h);
    l = rk4(linear, l, h);
    worst = std::max(worst, rotation_angle(Quaterniond(e[3], e[0], e[1], e[2]), rotation_exp(l.head<3>())));
  }
  return worst;
}

TEST(Torsion, LinearModelIsExactForASingleAxisAtAnyAngle) {
  const Vector3d axis = Vector3d(1, 2, 2).normalized();
  // 120 and 170 degrees, undamped and damped, starting with a velocity along the axis.
  EXPECT_LT(linearisation_error(2 * M_PI / 3 * axis, Vector3d::Zero(), 4.0, 0.0, M_PI), 1e-9);
  EXPECT_LT(linearisation_error(170 * M_PI / 180 * axis, 0.5 * axis, 4.0, 0.4, M_PI), 1e-9);
}

// The linear model's price, measured: for the worst start (velocity across the rotation axis, so the
// rotation vector circles: a cone, and the exact body rate picks up the spin theta x theta' / 2) the linear
// motion departs from the exact SO(3) torsion within one period by (observed) 0.40 % of the amplitude at
// 5 degrees, 14 % at 30, 53 % at 60 and 106 % at 90 degrees: about (amplitude / 9 degrees)^2 % up to
// 30 degrees. The bounds are those figures plus 20 %. Within a fit the keys pin the motion (exact keys);
// only the physics prior between keys carries this error. Single-axis motion has none (test above).
TEST(Torsion, LinearisationErrorAgainstTheExactSO3FormUpToNinetyDegrees) {
  const double omega2 = 4.0, period = M_PI;
  const std::vector<std::pair<double, double>> bounds = {{5.0, 0.0048}, {30.0, 0.17}, {60.0, 0.64}, {90.0, 1.27}};
  for (const auto& [degrees, bound] : bounds) {
    const double a = degrees * M_PI / 180;
    const Vector3d theta0 = a * Vector3d(1, 0, 0), rate0 = a * std::sqrt(omega2) * Vector3d(0, 1, 0);
    const double err = linearisation_error(theta0, rate0, omega2, 0.0, period);
    std::printf("  observed linearisation error at %4.0f degrees: %.3g rad (%.2f %% of the amplitude)\n", degrees, err,
                100 * err / a);
    EXPECT_LT(err / a, bound) << degrees;
    // Not zero: the test can tell the two forms apart.
    EXPECT_GT(err / a, bound / 2) << degrees;
  }
}

}  // namespace
}  // namespace pinnbake::physics
