// The rope's physics on one time window as a continuous field (the u-input model, `--rope-model
// continuous`): the network maps (tau, u) to the rope's position and tension at the point u along the
// chain (u in [0, 1] by cumulative rest length), and the residual is the rope PDE itself, not the lumped
// chain of physics/rope.h:
//     rho f_tt = d/ds (T f_s / |f_s|) + rho g - rho gamma f_t,   T = rho c^2 (|f_s| - 1)   (uniform rho)
// Nondimensional as physics/rope.h: tau = (t - t_w) / T_w, u = s / S, y = (x - center) / S (S the chain's
// rest length), P = T T_w^2 / (rho S^2), omega2 = (c T_w / S)^2, gam = gamma T_w, g = g T_w^2 / S. Rows of
// the streams: 0 .. 2 the position y, 3 the tension P; streams (physics/model.h, dims 2): value, d/dtau,
// d/du, d2/dtau2, d2/du2. With e = y_u / |y_u| and e_u = (y_uu - e (e.y_uu)) / |y_u| the terms are
//     momentum      r = y_tautau + gam y_tau - (P_u e + P e_u) - g
//     constitutive  q = kc (|y_u| - 1 - P / omega2)            (inextensible: omega2 = infinity)
// each the mean over the points of the squared residual, the momentum divided by residual_scale^2. The
// free end's zero tension and the top's motion are the key constraint's (fit/rope_continuous_fit.h).
// RopeConstants' mu is unused (the density is uniform along u); theta as physics/rope.h.
//
// Colliders (RopeConstants::colliders, contacts as physics/rope.h): with contacts the streams carry, after
// the 4 network rows, prescribed rows in their value block: row 4 the point's u, then 6 rows per collider c
// from collider_row() + 6 c (its start and axis, as physics/rope.h). Contact (node i, collider c, reach r)
// holds at the points of the segment above node i, u in (u_{i-1}, u_i] (u_i the nodes' cumulative rest
// lengths, RopeConstants::rest), and adds to a third term
//     collider      p = max(0, r - |y - (h_c + s a_c)|)
// the mean over the points of the sum over their contacts of p^2, weighted as the segment model's.
//
// Every term is a sum of squares (least_squares, physics/model.h): per point the momentum vector (3 rows,
// sqrt(w_0) / residual_scale), the constitutive miss (sqrt(w_1)) and one row per contact (sqrt(w_2) p, 0
// where the contact does not hold).
#pragma once

#include "physics/model.h"
#include "physics/rope.h"

namespace pinnbake::physics {

class ContinuousRope final : public Model {
 public:
  explicit ContinuousRope(const RopeConstants& c) : c_(c) {}
  int inputs() const override { return 2; }
  int outputs() const override { return 4; }
  std::vector<std::string> terms() const override;  // {"momentum", "constitutive"}, then "collider" with contacts
  int num_params() const override { return rope_num_params(c_); }
  std::vector<double> initial_params() const override { return rope_initial_params(c_); }
  Evaluation evaluate(const Streams& f, const double* theta, const std::vector<double>& weights, Streams* df,
                      double* dtheta) const override;
  bool least_squares(const Streams& f, const double* theta, const std::vector<double>& weights, LeastSquares* ls) const override;
  // The prescribed rows with contacts (above): u, then the colliders' shapes.
  static constexpr int kPlaceRow = 4;
  static constexpr int collider_row() { return kPlaceRow + 1; }
  RopeConstants resolve(const double* theta) const { return resolve_rope(c_, theta); }
  const RopeConstants& constants() const { return c_; }

 private:
  // Each contact's depth p (contacts x n) at the points, 0 where it does not hold; with d, the unit
  // directions from the shapes (3 rows per contact), p's gradient in y being -d.
  Eigen::MatrixXd depths(const Streams& f, Eigen::MatrixXd* d) const;
  RopeConstants c_;
};

}  // namespace pinnbake::physics
