// The rope's physics on one time window, as a physics::Model: the chain of physics/chain.h (same lumped
// masses, same springs) in the mixed form, which is what trains at realistic stiffness (the displacement
// form, tension from the strain, does not: the stiff stretch modes dominate its residual). Semi-discrete:
// the network maps the window's time tau to every node's position and every segment's tension (one small
// network per window, the previous window's end state carried over exactly: one network over the whole
// clip, f(t) or f(t, u), does not train).
//
// Nondimensional: tau = (t - t_w) / T_w on the window, y = (x - center) / S (S the chain's rest length).
// Rows of the streams: node i's position in rows 3i .. 3i+2 (N nodes, top first; the top's rows are the
// prescribed motion), then segment s's tension P_s = T_s T_w^2 / (rho S^2) in row 3N + s. With
//     mu_i = m_i / (rho S),   l_s = rest / S,   omega2 = (c T_w / S)^2,   gam = gamma T_w,   g = g T_w^2 / S
// the terms are
//     momentum      r_i = y_i'' + gam y_i' - (P_i e_i - P_{i-1} e_{i-1}) / mu_i - g      (free nodes i >= 1)
//     constitutive  q_s = kc (|d_s| / l_s - 1 - P_s / omega2)                                 (segments)
// with d_s = y_{s+1} - y_s, e_s = d_s / |d_s|, and no segment below the last node (the free end's zero
// tension holds by construction). The inextensible limit is omega2 = infinity: q_s = kc (|d_s| / l_s - 1).
// Each term is the mean over points and over nodes (segments) of the squared residual; the momentum is
// divided by residual_scale^2.
// Follow-the-leader chains (VRM's spring bones, physics/chain.h ChainSpec::follow): P_i e_i leaves r_i (a
// segment pulls its lower node only), r_i gains the stretch damping of the segment above,
// (2 sqrt(omega2) / l_{i-1}) ((y_i' - y_{i-1}').e_{i-1}) e_{i-1} (physics/chain.h), gam is per node
// (node_gamma), and with `forced` the streams carry,
// after the tensions, 3 prescribed rows per node (top first) in their value block: the node's external
// acceleration a_i (nondimensional, a T_w^2 / S) at the point, subtracted from r_i like g. They are not
// network outputs (the constraint fills them: fit/rope_fit.cpp takes them from the window's integrator).
#pragma once

#include <Eigen/Core>
#include <vector>

#include "physics/model.h"

namespace pinnbake::physics {

struct RopeConstants {
  std::vector<double> mu;    // per node (N), the top's unused
  std::vector<double> rest;  // per segment (N - 1)
  double omega2 = 1;         // initial value when learned; ignored when inextensible
  bool inextensible = false;
  double gamma = 0;          // initial value when learned
  Eigen::Vector3d gravity = Eigen::Vector3d::Zero();
  double constitutive_scale = 1;  // kc
  double residual_scale = 1;
  bool learn_omega = false;
  bool learn_gamma = false;
  bool follow = false;
  std::vector<double> node_gamma;  // per node, replacing gamma when not empty (not learned)
  bool forced = false;             // the streams' rows 4N - 1 + 3i: node i's external acceleration

  int nodes() const { return static_cast<int>(mu.size()); }
  double gamma_of(int i) const { return node_gamma.empty() ? gamma : node_gamma[static_cast<std::size_t>(i)]; }
};

// theta layout: [log omega2]? [softplus^-1 gamma]?, each present when learned (both rope models).
int rope_num_params(const RopeConstants& c);
std::vector<double> rope_initial_params(const RopeConstants& c);
// c with the learned values of theta.
RopeConstants resolve_rope(const RopeConstants& c, const double* theta);
// The residuals' factors of resolved constants k: 1 / residual_scale^2, kc, 1 / omega2 (0 inextensible).
struct RopeFactors {
  double inv2 = 1, kc = 1, inv_omega2 = 0;
  explicit RopeFactors(const RopeConstants& k)
      : inv2(1 / (k.residual_scale * k.residual_scale)), kc(k.constitutive_scale), inv_omega2(k.inextensible ? 0 : 1 / k.omega2) {}
};

class Rope final : public Model {
 public:
  explicit Rope(const RopeConstants& c);
  int inputs() const override { return 1; }
  int outputs() const override { return 3 * c_.nodes() + c_.nodes() - 1; }
  std::vector<std::string> terms() const override;  // {"momentum", "constitutive"}
  int num_params() const override;
  std::vector<double> initial_params() const override;
  Evaluation evaluate(const Streams& f, const double* theta, const std::vector<double>& weights, Streams* df,
                      double* dtheta) const override;

  // Per point, each node's squared residuals as the terms weigh them: rows 0 .. N-1 the momentum of node i
  // (divided by residual_scale^2; 0 for the top), rows N .. 2N-1 the constitutive miss of the segment above
  // node i (0 for the top). Columns: the points. The terms are these rows' means over nodes and points.
  Eigen::MatrixXd node_residuals(const Streams& f, const double* theta) const;

  // Per point (columns) every node's momentum residual vector r_i in rows 3i .. 3i+2 (the top's zero).
  Eigen::MatrixXd momentum_residuals(const Streams& f, const double* theta) const;

  RopeConstants resolve(const double* theta) const;
  const RopeConstants& constants() const { return c_; }

 private:
  Evaluation residuals(const Streams& f, const double* theta, const std::vector<double>& weights, Streams* df,
                       double* dtheta, Eigen::MatrixXd* per_node, Eigen::MatrixXd* vectors = nullptr) const;
  RopeConstants c_;
};

}  // namespace pinnbake::physics
