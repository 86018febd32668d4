#include "physics/rope.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "physics/spring.h"

namespace pinnbake::physics {

namespace {

// Below this nondimensional segment length the direction is undefined (two nodes on top of each other).
constexpr double kMinSegment = 1e-12;

}  // namespace

Rope::Rope(const RopeConstants& c) : c_(c) {
  if (c_.nodes() < 2 || c_.rest.size() + 1 != c_.mu.size()) fail(Exit::internal, "rope: a chain needs N >= 2 nodes and N - 1 segments");
  if (!c_.node_gamma.empty() && (c_.node_gamma.size() != c_.mu.size() || c_.learn_gamma))
    fail(Exit::internal, "rope: per-node damping needs one value per node and is not learned");
  if (c_.follow && c_.learn_omega) fail(Exit::internal, "rope: a following chain's wave speed is not learned");
  for (const RopeConstants::Contact& k : c_.contacts)
    if (k.node < 1 || k.node >= c_.nodes() || k.collider < 0 || k.collider >= c_.colliders)
      fail(Exit::internal, "rope: a collider contact names no free node or no collider");
}

std::vector<std::string> Rope::terms() const {
  if (c_.contacts.empty()) return {"momentum", "constitutive"};
  return {"momentum", "constitutive", "collider"};
}

int rope_num_params(const RopeConstants& c) { return (c.learn_omega && !c.inextensible ? 1 : 0) + (c.learn_gamma ? 1 : 0); }

std::vector<double> rope_initial_params(const RopeConstants& c) {
  std::vector<double> p;
  if (c.learn_omega && !c.inextensible) p.push_back(std::log(c.omega2));
  if (c.learn_gamma) p.push_back(softplus_inverse(std::max(c.gamma, 1e-3)));
  return p;
}

RopeConstants resolve_rope(const RopeConstants& c, const double* theta) {
  RopeConstants k = c;
  int i = 0;
  if (c.learn_omega && !c.inextensible) k.omega2 = std::exp(theta[i++]);
  if (c.learn_gamma) k.gamma = softplus(theta[i++]);
  return k;
}

int Rope::num_params() const { return rope_num_params(c_); }

std::vector<double> Rope::initial_params() const { return rope_initial_params(c_); }

RopeConstants Rope::resolve(const double* theta) const { return resolve_rope(c_, theta); }

Evaluation Rope::evaluate(const Streams& fs, const double* theta, const std::vector<double>& weights, Streams* dfs,
                          double* dtheta) const {
  Evaluation ev = residuals(fs, theta, weights, dfs, dtheta, nullptr);
  if (!c_.contacts.empty()) {
    // A row per term, the term off or not: the waterfall reads one per term.
    ev.pointwise.conservativeResize(3, fs.n);
    ev.pointwise.row(2).setZero();
    ev.terms.push_back(weights.size() > 2 && weights[2] != 0 ? penetration(fs, weights[2], dfs, &ev.pointwise) : 0);
  }
  return ev;
}

double Rope::penetration(const Streams& fs, double weight, Streams* dfs, Eigen::MatrixXd* pointwise) const {
  const int n = fs.n, C0 = c_.collider_row();
  const Eigen::MatrixXd& f = fs.data;
  double sum = 0;
  for (int j = 0; j < n; ++j)
    for (const RopeConstants::Contact& k : c_.contacts) {
      const Eigen::Vector3d y = f.block<3, 1>(3 * k.node, j);
      const Eigen::Vector3d h = f.block<3, 1>(C0 + 6 * k.collider, j), a = f.block<3, 1>(C0 + 6 * k.collider + 3, j);
      const double a2 = a.squaredNorm();
      const double s = a2 > 0 ? std::clamp(a.dot(y - h) / a2, 0.0, 1.0) : 0.0;
      const Eigen::Vector3d d = y - (h + s * a);
      const double len = d.norm(), p = k.reach - len;
      if (p <= 0 || len < kMinSegment) continue;
      (*pointwise)(2, j) += p * p;
      sum += p * p;
      // The distance to a convex shape has the gradient d / |d| (the nearest point's own move is along the shape).
      if (dfs) dfs->data.block<3, 1>(3 * k.node, j) -= weight * 2.0 / n * p * d / len;
    }
  return sum / n;
}

bool Rope::least_squares(const Streams& fs, const double* theta, const std::vector<double>& weights, LeastSquares* ls) const {
  if (fs.order < 2 || fs.dims != 1) return false;
  const int n = fs.n, N = c_.nodes(), S = N - 1, O = outputs(), K = O * fs.count();
  const Eigen::MatrixXd& f = fs.data;
  const RopeConstants k = resolve(theta);
  const auto [inv2, kc, inv_omega2] = RopeFactors(k);
  const double wm = std::sqrt(weights[0] * inv2 / S), wc = std::sqrt(weights[1] / S);
  const double wp = weights.size() > 2 ? std::sqrt(weights[2]) : 0;
  const int P0 = 3 * N, A0 = 4 * N - 1, C0 = c_.collider_row();
  const int Q0 = 3 * S, X0 = 4 * S;  // first constitutive row, first contact row
  const int R = X0 + static_cast<int>(c_.contacts.size());
  const bool learn_omega = c_.learn_omega && !c_.inextensible;
  const int gamma_param = learn_omega ? 1 : 0;
  const double kd = k.follow && !k.inextensible ? 2 * std::sqrt(k.omega2) : 0;
  ls->rows = R;
  ls->r.setZero(R, n);
  ls->dstreams.setZero(R, static_cast<Eigen::Index>(K) * n);
  ls->dtheta.setZero(static_cast<Eigen::Index>(R) * n, num_params());
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  std::vector<Eigen::Vector3d> e(static_cast<std::size_t>(S));
  std::vector<Eigen::Matrix3d> E(static_cast<std::size_t>(S));  // d e_s / d d_s = (I - e e^T) / |d_s|
  std::vector<double> len(static_cast<std::size_t>(S));
  for (int j = 0; j < n; ++j) {
    auto J = ls->dstreams.middleCols(static_cast<Eigen::Index>(j) * K, K);
    // The column of stream st of output row o; a node's 3 rows are adjacent.
    auto col = [&](int o, int st) { return o + O * st; };
    auto add = [&](int row, int node, int st, const Eigen::Matrix3d& M) { J.block<3, 3>(row, col(3 * node, st)) += M; };
    auto y = [&](int i) { return f.block<3, 1>(3 * i, j); };
    auto y1 = [&](int i) { return f.block<3, 1>(3 * i, n + j); };
    auto y2 = [&](int i) { return f.block<3, 1>(3 * i, 2 * n + j); };
    for (int s = 0; s < S; ++s) {
      const auto ss = static_cast<std::size_t>(s);
      const Eigen::Vector3d d = y(s + 1) - y(s);
      len[ss] = std::max(d.norm(), kMinSegment);
      e[ss] = d / len[ss];
      E[ss] = (I - e[ss] * e[ss].transpose()) / len[ss];
    }
    for (int i = 1; i < N; ++i) {
      const auto ii = static_cast<std::size_t>(i);
      const int b = 3 * (i - 1);
      const double mu = k.mu[ii];
      // F = P_i e_i - P_{i-1} e_{i-1} enters r as - F / mu.
      const double Pl = f(P0 + i - 1, j);
      Eigen::Vector3d r = y2(i) + k.gamma_of(i) * y1(i) + Pl * e[ii - 1] / mu - k.gravity;
      add(b, i, 2, I);
      add(b, i, 1, k.gamma_of(i) * I);
      J.block<3, 1>(b, col(P0 + i - 1, 0)) += e[ii - 1] / mu;
      add(b, i, 0, Pl / mu * E[ii - 1]);
      add(b, i - 1, 0, -Pl / mu * E[ii - 1]);
      if (i < S && !k.follow) {
        const double Pi = f(P0 + i, j);
        r -= Pi * e[ii] / mu;
        J.block<3, 1>(b, col(P0 + i, 0)) -= e[ii] / mu;
        add(b, i + 1, 0, -Pi / mu * E[ii]);
        add(b, i, 0, Pi / mu * E[ii]);
      }
      if (k.forced) r -= f.block<3, 1>(A0 + 3 * i, j);
      if (kd > 0) {  // c ((y_i' - y_{i-1}').e) e, e = e_{i-1}, c = kd / l_{i-1}
        const double cd = kd / k.rest[ii - 1];
        const Eigen::Vector3d& es = e[ii - 1];
        const Eigen::Vector3d u = y1(i) - y1(i - 1);
        const double w = u.dot(es);
        r += cd * w * es;
        const Eigen::Matrix3d du = cd * es * es.transpose();
        add(b, i, 1, du);
        add(b, i - 1, 1, -du);
        const Eigen::Matrix3d dd = cd * (es * u.transpose() + w * I) * E[ii - 1];
        add(b, i, 0, dd);
        add(b, i - 1, 0, -dd);
      }
      ls->r.block<3, 1>(b, j) = wm * r;
      J.middleRows(b, 3) *= wm;
      if (c_.learn_gamma)
        ls->dtheta.block<3, 1>(static_cast<Eigen::Index>(R) * j + b, gamma_param) = wm * y1(i) * sigmoid(theta[gamma_param]);
    }
    for (int s = 0; s < S; ++s) {
      const auto ss = static_cast<std::size_t>(s);
      const double P = f(P0 + s, j), l = k.rest[ss];
      ls->r(Q0 + s, j) = wc * kc * (len[ss] / l - 1 - P * inv_omega2);
      J.block<1, 3>(Q0 + s, col(3 * (s + 1), 0)) += wc * kc / l * e[ss].transpose();
      J.block<1, 3>(Q0 + s, col(3 * s, 0)) -= wc * kc / l * e[ss].transpose();
      J(Q0 + s, col(P0 + s, 0)) -= wc * kc * inv_omega2;
      if (learn_omega) ls->dtheta(static_cast<Eigen::Index>(R) * j + Q0 + s, 0) = wc * kc * P * inv_omega2;  // d / d log omega2
    }
    for (std::size_t c = 0; c < c_.contacts.size(); ++c) {
      const RopeConstants::Contact& ct = c_.contacts[c];
      const Eigen::Vector3d h = f.block<3, 1>(C0 + 6 * ct.collider, j), a = f.block<3, 1>(C0 + 6 * ct.collider + 3, j);
      const double a2 = a.squaredNorm();
      const double s = a2 > 0 ? std::clamp(a.dot(y(ct.node) - h) / a2, 0.0, 1.0) : 0.0;
      const Eigen::Vector3d d = y(ct.node) - (h + s * a);
      const double dist = d.norm(), p = ct.reach - dist;
      if (p <= 0 || dist < kMinSegment) continue;
      const int row = X0 + static_cast<int>(c);
      ls->r(row, j) = wp * p;
      // As penetration(): the distance to a convex shape has the gradient d / |d|.
      J.block<1, 3>(row, col(3 * ct.node, 0)) -= wp / dist * d.transpose();
    }
  }
  return ls->r.allFinite() && ls->dstreams.allFinite();
}

Eigen::MatrixXd Rope::node_residuals(const Streams& f, const double* theta) const {
  Eigen::MatrixXd out;
  residuals(f, theta, {1, 1}, nullptr, nullptr, &out);
  return out;
}

Eigen::MatrixXd Rope::momentum_residuals(const Streams& f, const double* theta) const {
  Eigen::MatrixXd out;
  residuals(f, theta, {1, 1}, nullptr, nullptr, nullptr, &out);
  return out;
}

Evaluation Rope::residuals(const Streams& fs, const double* theta, const std::vector<double>& weights, Streams* dfs,
                           double* dtheta, Eigen::MatrixXd* per_node, Eigen::MatrixXd* vectors) const {
  const int n = fs.n, N = c_.nodes(), S = N - 1;
  const Eigen::MatrixXd& f = fs.data;
  Eigen::MatrixXd* df = dfs ? &dfs->data : nullptr;
  const RopeConstants k = resolve(theta);
  const auto [inv2, kc, inv_omega2] = RopeFactors(k);
  const double cm = weights[0] * 2.0 / (n * S) * inv2, cc = weights[1] * 2.0 / (n * S);
  const int P0 = 3 * N;  // first tension row
  const int A0 = 4 * N - 1;  // first external acceleration row (forced)
  // Following: segment s's stretch damping 2 c / l_s (nondimensional 2 sqrt(omega2) / l_s) on its lower node.
  const double kd = k.follow && !k.inextensible ? 2 * std::sqrt(k.omega2) : 0;

  Evaluation ev;
  ev.pointwise.setZero(2, n);
  if (per_node) per_node->setZero(2 * N, n);
  if (vectors) vectors->setZero(3 * N, n);
  double mom = 0, con = 0, g_omega2 = 0, g_gamma = 0;
  std::vector<Eigen::Vector3d> e(static_cast<std::size_t>(S)), r(static_cast<std::size_t>(N));
  std::vector<double> len(static_cast<std::size_t>(S)), q(static_cast<std::size_t>(S));
  std::vector<Eigen::Vector3d> rho(static_cast<std::size_t>(N), Eigen::Vector3d::Zero());
  for (int j = 0; j < n; ++j) {
    auto y = [&](int i) { return f.block<3, 1>(3 * i, j); };
    auto y1 = [&](int i) { return f.block<3, 1>(3 * i, n + j); };
    auto y2 = [&](int i) { return f.block<3, 1>(3 * i, 2 * n + j); };
    auto P = [&](int s) { return s < S ? f(P0 + s, j) : 0.0; };
    for (int s = 0; s < S; ++s) {
      const Eigen::Vector3d d = y(s + 1) - y(s);
      len[static_cast<std::size_t>(s)] = std::max(d.norm(), kMinSegment);
      e[static_cast<std::size_t>(s)] = d / len[static_cast<std::size_t>(s)];
    }
    double pm = 0, pc = 0;
    for (int i = 1; i < N; ++i) {
      const Eigen::Vector3d F = P(i) * (i < S && !k.follow ? e[static_cast<std::size_t>(i)] : Eigen::Vector3d::Zero()) -
                                P(i - 1) * e[static_cast<std::size_t>(i - 1)];
      r[static_cast<std::size_t>(i)] = y2(i) + k.gamma_of(i) * y1(i) - F / k.mu[static_cast<std::size_t>(i)] - k.gravity;
      if (k.forced) r[static_cast<std::size_t>(i)] -= f.block<3, 1>(A0 + 3 * i, j);
      if (kd > 0) {  // the segment above critically damped along its axis (physics/chain.h, following)
        const Eigen::Vector3d& es = e[static_cast<std::size_t>(i - 1)];
        r[static_cast<std::size_t>(i)] += kd / k.rest[static_cast<std::size_t>(i - 1)] * (y1(i) - y1(i - 1)).dot(es) * es;
      }
      pm += r[static_cast<std::size_t>(i)].squaredNorm();
    }
    for (int s = 0; s < S; ++s) {
      q[static_cast<std::size_t>(s)] =
          kc * (len[static_cast<std::size_t>(s)] / k.rest[static_cast<std::size_t>(s)] - 1 - P(s) * inv_omega2);
      pc += q[static_cast<std::size_t>(s)] * q[static_cast<std::size_t>(s)];
    }
    if (vectors)
      for (int i = 1; i < N; ++i) vectors->block<3, 1>(3 * i, j) = r[static_cast<std::size_t>(i)];
    if (per_node)
      for (int i = 1; i < N; ++i) {
        (*per_node)(i, j) = r[static_cast<std::size_t>(i)].squaredNorm() * inv2;
        (*per_node)(N + i, j) = q[static_cast<std::size_t>(i - 1)] * q[static_cast<std::size_t>(i - 1)];
      }
    ev.pointwise(0, j) = pm * inv2 / S;
    ev.pointwise(1, j) = pc / S;
    mom += pm;
    con += pc;
    if (!df) continue;
    // Adjoints: rho_i = dL/dr_i, kappa_s = dL/dq_s.
    for (int i = 1; i < N; ++i) {
      rho[static_cast<std::size_t>(i)] = cm * r[static_cast<std::size_t>(i)];
      df->block<3, 1>(3 * i, 2 * n + j) += rho[static_cast<std::size_t>(i)];
      df->block<3, 1>(3 * i, n + j) += k.gamma_of(i) * rho[static_cast<std::size_t>(i)];
      g_gamma += rho[static_cast<std::size_t>(i)].dot(y1(i));
    }
    for (int s = 0; s < S; ++s) {
      const auto ss = static_cast<std::size_t>(s);
      // P_s e_s enters r_s with -1/mu_s (s >= 1) and r_{s+1} with +1/mu_{s+1}.
      Eigen::Vector3d a = rho[ss + 1] / k.mu[ss + 1];
      if (s >= 1 && !k.follow) a -= rho[ss] / k.mu[ss];
      const double kappa = cc * q[ss];
      (*df)(P0 + s, j) += a.dot(e[ss]) - kappa * kc * inv_omega2;
      if (!k.inextensible) g_omega2 += kappa * kc * P(s) * inv_omega2 * inv_omega2;
      Eigen::Vector3d dd = P(s) * (a - e[ss] * e[ss].dot(a)) / len[ss] + kappa * kc / k.rest[ss] * e[ss];
      if (kd > 0) {
        // D = kd_s (u.e) e on node s + 1, u = y'_{s+1} - y'_s.
        const double kds = kd / k.rest[ss];
        const Eigen::Vector3d& rs = rho[ss + 1];
        const Eigen::Vector3d u = y1(s + 1) - y1(s);
        const double er = e[ss].dot(rs), w = u.dot(e[ss]);
        df->block<3, 1>(3 * (s + 1), n + j) += kds * er * e[ss];
        df->block<3, 1>(3 * s, n + j) -= kds * er * e[ss];
        const Eigen::Vector3d ge = kds * (w * rs + er * u);
        dd += (ge - e[ss] * e[ss].dot(ge)) / len[ss];
      }
      df->block<3, 1>(3 * (s + 1), j) += dd;
      df->block<3, 1>(3 * s, j) -= dd;
    }
  }
  ev.terms = {mom * inv2 / (n * S), weights[1] != 0 ? con / (n * S) : 0};
  if (df && dtheta) {
    int i = 0;
    if (c_.learn_omega && !c_.inextensible) dtheta[i++] += g_omega2 * k.omega2;  // d omega2 / d log omega2
    if (c_.learn_gamma) dtheta[i] += g_gamma * sigmoid(theta[i]);
  }
  return ev;
}

}  // namespace pinnbake::physics
