#include "physics/rope_continuous.h"

#include <algorithm>
#include <cmath>

#include "physics/spring.h"

namespace pinnbake::physics {

namespace {

// Below this |y_u| the direction along the rope is undefined (a rope folded onto itself).
constexpr double kMinStretch = 1e-12;

}  // namespace

std::vector<std::string> ContinuousRope::terms() const { return {"momentum", "constitutive"}; }

Evaluation ContinuousRope::evaluate(const Streams& fs, const double* theta, const std::vector<double>& weights, Streams* dfs,
                                    double* dtheta) const {
  const int n = fs.n;
  const Eigen::MatrixXd& f = fs.data;
  Eigen::MatrixXd* df = dfs ? &dfs->data : nullptr;
  const RopeConstants k = resolve(theta);
  const auto [inv2, kc, inv_omega2] = RopeFactors(k);
  const double cm = weights[0] * 2.0 / n * inv2, cc = weights[1] * 2.0 / n;
  // Stream column offsets: value, d/dtau, d/du, d2/dtau2, d2/du2.
  const int V = 0, T1 = n, U1 = 2 * n, T2 = 3 * n, U2 = 4 * n;
  Evaluation ev;
  ev.pointwise.setZero(2, n);
  double mom = 0, con = 0, g_omega2 = 0, g_gamma = 0;
  for (int j = 0; j < n; ++j) {
    const Eigen::Vector3d yt = f.block<3, 1>(0, T1 + j), yu = f.block<3, 1>(0, U1 + j);
    const Eigen::Vector3d ytt = f.block<3, 1>(0, T2 + j), yuu = f.block<3, 1>(0, U2 + j);
    const double P = f(3, V + j), Pu = f(3, U1 + j);
    const double len = std::max(yu.norm(), kMinStretch);
    const Eigen::Vector3d e = yu / len;
    const Eigen::Vector3d Pi_yuu = yuu - e * e.dot(yuu);  // (I - e e^T) y_uu
    const Eigen::Vector3d eu = Pi_yuu / len;
    const Eigen::Vector3d r = ytt + k.gamma * yt - (Pu * e + P * eu) - k.gravity;
    const double q = kc * (len - 1 - P * inv_omega2);
    ev.pointwise(0, j) = r.squaredNorm() * inv2;
    ev.pointwise(1, j) = q * q;
    mom += r.squaredNorm();
    con += q * q;
    if (!df) continue;
    const Eigen::Vector3d rho = cm * r;  // dL/dr
    const double kappa = cc * q;        // dL/dq
    df->block<3, 1>(0, T2 + j) += rho;
    df->block<3, 1>(0, T1 + j) += k.gamma * rho;
    g_gamma += rho.dot(yt);
    // F = Pu e + P e_u enters r with -1: its adjoint a = -rho.
    const Eigen::Vector3d a = -rho;
    const Eigen::Vector3d Pi_a = a - e * e.dot(a);
    (*df)(3, U1 + j) += a.dot(e);
    (*df)(3, V + j) += a.dot(eu) - kappa * kc * inv_omega2;
    if (!k.inextensible) g_omega2 += kappa * kc * P * inv_omega2 * inv_omega2;
    // d/dy_uu of a.(P e_u) = P (I - e e^T) a / len.
    df->block<3, 1>(0, U2 + j) += P * Pi_a / len;
    // d/dy_u: through e in Pu e and in P e_u, and through |y_u| in e_u and in q.
    const double ey = e.dot(yuu), ae = a.dot(e), aP = a.dot(Pi_yuu);
    Eigen::Vector3d gu = Pu * Pi_a / len;
    gu += P * (-ey * Pi_a - ae * Pi_yuu - aP * e) / (len * len);
    gu += kappa * kc * e;
    df->block<3, 1>(0, U1 + j) += gu;
  }
  ev.terms = {mom * inv2 / n, weights[1] != 0 ? con / n : 0};
  if (df && dtheta) {
    int i = 0;
    if (c_.learn_omega && !c_.inextensible) dtheta[i++] += g_omega2 * k.omega2;
    if (c_.learn_gamma) dtheta[i] += g_gamma * sigmoid(theta[i]);
  }
  return ev;
}

}  // namespace pinnbake::physics
