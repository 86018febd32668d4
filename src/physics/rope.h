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
//
// Colliders (VRM's, or config spheres and capsules, physics/spring_bone.h): with `colliders` > 0 the
// streams carry, after the forcing rows (when forced), 6 prescribed rows per collider c in their value
// block (rows C0 + 6c .. C0 + 6c + 5, C0 = collider_row()): the shape's start h_c (a sphere's centre, a
// capsule's offset end) and its axis a_c (tail minus start; zero for a sphere), nondimensional like the
// positions. Each contact (node i, collider c, reach r: radius + hit radius, less physics/spring_bone.h's
// kColliderSlack, over S) adds to a third term
//     collider      p = max(0, r - |y_i - (h_c + s a_c)|),   s in [0, 1] the nearest point of the segment
// the mean over points of the sum over contacts of p^2 (the penetration depth per chain length, squared):
// the network's own chain is kept out at the collocation points, not only the integrator's whose
// accelerations the forcing rows carry. Its weight is the fit's (fit/rope_fit.h RopeSettings::collider_weight,
// kColliderWeight below).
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
  int colliders = 0;               // prescribed shape rows per collider (above)
  struct Contact {
    int node = 1, collider = 0;
    double reach = 0;  // (collider radius + the node's hit radius - a slack, fit/rope_fit.cpp) / S
  };
  std::vector<Contact> contacts;   // the term "collider" when not empty

  int nodes() const { return static_cast<int>(mu.size()); }
  int collider_row() const { return 4 * nodes() - 1 + (forced ? 3 * nodes() : 0); }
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

// The collider term's weight against the momentum (whose unit is an acceleration miss of g): a node 1 % of
// the chain length inside a collider at every point weighs as an acceleration miss of 10 g on every node.
// On the trained chain keyed past a sphere (tests/fit/rope_fit_test.cpp) it leaves 1.9 mm at 1e4, 0.74 mm
// at 1e5, 0.43 mm at 1e6 and 0.35 mm at 1e8 (the slack and what falls between the collocation points).
constexpr double kColliderWeight = 1e6;

class Rope final : public Model {
 public:
  explicit Rope(const RopeConstants& c);
  int inputs() const override { return 1; }
  int outputs() const override { return 3 * c_.nodes() + c_.nodes() - 1; }
  std::vector<std::string> terms() const override;  // {"momentum", "constitutive"}, then "collider" with contacts
  int num_params() const override;
  std::vector<double> initial_params() const override;
  Evaluation evaluate(const Streams& f, const double* theta, const std::vector<double>& weights, Streams* df,
                      double* dtheta) const override;
  // Every term is a sum of squares: per point the free nodes' momentum vectors (3 (N - 1) rows, scaled by
  // sqrt(w_0 / ((N - 1) residual_scale^2))), the segments' constitutive misses (N - 1 rows, sqrt(w_1 / (N - 1)))
  // and, with contacts, each contact's depth max(0, r - |y - nearest|) (one row each, sqrt(w_2)).
  bool least_squares(const Streams& f, const double* theta, const std::vector<double>& weights, LeastSquares* ls) const override;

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
  // The collider term at f, adding each point's to row 2 of *pointwise (3 rows, row 2 zero on entry); with
  // dfs, adds its weighted adjoint.
  double penetration(const Streams& f, double weight, Streams* dfs, Eigen::MatrixXd* pointwise) const;
  RopeConstants c_;
};

}  // namespace pinnbake::physics
