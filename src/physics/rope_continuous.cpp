#include "physics/rope_continuous.h"

#include <algorithm>
#include <cmath>

#include "physics/spring.h"

namespace pinnbake::physics {

namespace {

// Below this |y_u| the direction along the rope is undefined (a rope folded onto itself).
constexpr double kMinStretch = 1e-12;

}  // namespace

std::vector<std::string> ContinuousRope::terms() const {
  if (c_.contacts.empty()) return {"momentum", "constitutive"};
  return {"momentum", "constitutive", "collider"};
}

Eigen::MatrixXd ContinuousRope::depths(const Streams& fs, Eigen::MatrixXd* dir) const {
  const int n = fs.n, C = static_cast<int>(c_.contacts.size());
  const Eigen::MatrixXd& f = fs.data;
  Eigen::MatrixXd p = Eigen::MatrixXd::Zero(C, n);
  if (dir) dir->setZero(3 * C, n);
  // The nodes' u: cumulative rest lengths (the last one 1 by construction of u).
  std::vector<double> u_node(c_.rest.size() + 1, 0.0);
  for (std::size_t s = 0; s < c_.rest.size(); ++s) u_node[s + 1] = u_node[s] + c_.rest[s];
  for (int j = 0; j < n; ++j) {
    const double u = f(kPlaceRow, j);
    const Eigen::Vector3d y = f.block<3, 1>(0, j);
    for (int c = 0; c < C; ++c) {
      const RopeConstants::Contact& k = c_.contacts[static_cast<std::size_t>(c)];
      const auto i = static_cast<std::size_t>(k.node);
      const bool last = i + 1 == u_node.size();
      if (!(u > u_node[i - 1] && (u <= u_node[i] || last))) continue;
      const int row = collider_row() + 6 * k.collider;
      const Eigen::Vector3d h = f.block<3, 1>(row, j), a = f.block<3, 1>(row + 3, j);
      const double a2 = a.squaredNorm();
      const double s = a2 > 0 ? std::clamp(a.dot(y - h) / a2, 0.0, 1.0) : 0.0;
      const Eigen::Vector3d d = y - (h + s * a);
      const double len = d.norm(), depth = k.reach - len;
      if (depth <= 0 || len < kMinStretch) continue;
      p(c, j) = depth;
      // The distance to a convex shape has the gradient d / |d| (physics/rope.h).
      if (dir) dir->block<3, 1>(3 * c, j) = d / len;
    }
  }
  return p;
}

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
  if (!c_.contacts.empty()) {
    const double w = weights.size() > 2 ? weights[2] : 0;
    Eigen::MatrixXd dir;
    const Eigen::MatrixXd p = w != 0 ? depths(fs, df ? &dir : nullptr) : Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(c_.contacts.size()), n);
    ev.pointwise.conservativeResize(3, n);
    ev.pointwise.row(2) = p.colwise().squaredNorm();
    ev.terms.push_back(p.squaredNorm() / n);
    if (df && w != 0)
      for (int j = 0; j < n; ++j)
        for (Eigen::Index c = 0; c < p.rows(); ++c) df->block<3, 1>(0, V + j) -= w * 2.0 / n * p(c, j) * dir.block<3, 1>(3 * c, j);
  }
  if (df && dtheta) {
    int i = 0;
    if (c_.learn_omega && !c_.inextensible) dtheta[i++] += g_omega2 * k.omega2;
    if (c_.learn_gamma) dtheta[i] += g_gamma * sigmoid(theta[i]);
  }
  return ev;
}

bool ContinuousRope::least_squares(const Streams& fs, const double* theta, const std::vector<double>& weights, LeastSquares* ls) const {
  if (fs.order < 2 || fs.dims != 2) return false;
  const int n = fs.n, O = outputs(), K = O * fs.count(), C = static_cast<int>(c_.contacts.size());
  const Eigen::MatrixXd& f = fs.data;
  const RopeConstants k = resolve(theta);
  const auto [inv2, kc, inv_omega2] = RopeFactors(k);
  const double wm = std::sqrt(weights[0] * inv2), wc = std::sqrt(weights[1]), wp = C > 0 && weights.size() > 2 ? std::sqrt(weights[2]) : 0;
  const int R = 4 + C, Q = num_params();
  const bool learn_omega = c_.learn_omega && !c_.inextensible;
  const int V = 0, T1 = n, U1 = 2 * n, T2 = 3 * n, U2 = 4 * n;
  // Stream columns within a point's block: output o of stream s at o + O s.
  const int cV = 0, cT = O, cU = 2 * O, cTT = 3 * O, cUU = 4 * O;
  ls->rows = R;
  ls->r.setZero(R, n);
  ls->dstreams.setZero(R, static_cast<Eigen::Index>(K) * n);
  ls->dtheta.setZero(static_cast<Eigen::Index>(R) * n, Q);
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  Eigen::MatrixXd dir;
  const Eigen::MatrixXd p = C > 0 && wp > 0 ? depths(fs, &dir) : Eigen::MatrixXd::Zero(C, n);
  for (int j = 0; j < n; ++j) {
    auto J = ls->dstreams.middleCols(static_cast<Eigen::Index>(K) * j, K);
    const Eigen::Vector3d yt = f.block<3, 1>(0, T1 + j), yu = f.block<3, 1>(0, U1 + j);
    const Eigen::Vector3d ytt = f.block<3, 1>(0, T2 + j), yuu = f.block<3, 1>(0, U2 + j);
    const double P = f(3, V + j), Pu = f(3, U1 + j);
    const double len = std::max(yu.norm(), kMinStretch);
    const Eigen::Vector3d e = yu / len;
    const Eigen::Matrix3d Pi = I - e * e.transpose();
    const Eigen::Vector3d Pi_yuu = Pi * yuu, eu = Pi_yuu / len;
    ls->r.block<3, 1>(0, j) = wm * (ytt + k.gamma * yt - (Pu * e + P * eu) - k.gravity);
    J.block<3, 3>(0, cTT) = wm * I;
    J.block<3, 3>(0, cT) = wm * k.gamma * I;
    J.block<3, 1>(0, cU + 3) = -wm * e;
    J.block<3, 1>(0, cV + 3) = -wm * eu;
    J.block<3, 3>(0, cUU) = -wm * P / len * Pi;
    // d e / d y_u = Pi / len; d e_u / d y_u = -((e.y_uu) Pi + e (Pi y_uu)^T + (Pi y_uu) e^T) / len^2.
    const Eigen::Matrix3d deu = -(e.dot(yuu) * Pi + e * Pi_yuu.transpose() + Pi_yuu * e.transpose()) / (len * len);
    J.block<3, 3>(0, cU) = -wm * (Pu / len * Pi + P * deu);
    if (c_.learn_gamma) ls->dtheta.block<3, 1>(static_cast<Eigen::Index>(R) * j, learn_omega ? 1 : 0) = wm * yt * sigmoid(theta[learn_omega ? 1 : 0]);
    ls->r(3, j) = wc * kc * (len - 1 - P * inv_omega2);
    J.block<1, 3>(3, cU) = wc * kc * e.transpose();
    J(3, cV + 3) = -wc * kc * inv_omega2;
    if (learn_omega) ls->dtheta(static_cast<Eigen::Index>(R) * j + 3, 0) = wc * kc * P * inv_omega2;
    for (int c = 0; c < C; ++c) {
      if (p(c, j) <= 0) continue;
      ls->r(4 + c, j) = wp * p(c, j);
      J.block<1, 3>(4 + c, cV) = -wp * dir.block<3, 1>(3 * c, j).transpose();
    }
  }
  return ls->r.allFinite() && ls->dstreams.allFinite();
}

}  // namespace pinnbake::physics
