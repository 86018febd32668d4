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
// RopeConstants' mu and rest are unused (the density is uniform along u); theta as physics/rope.h.
#pragma once

#include "physics/model.h"
#include "physics/rope.h"

namespace pinnbake::physics {

class ContinuousRope final : public Model {
 public:
  explicit ContinuousRope(const RopeConstants& c) : c_(c) {}
  int inputs() const override { return 2; }
  int outputs() const override { return 4; }
  std::vector<std::string> terms() const override;  // {"momentum", "constitutive"}
  int num_params() const override { return rope_num_params(c_); }
  std::vector<double> initial_params() const override { return rope_initial_params(c_); }
  Evaluation evaluate(const Streams& f, const double* theta, const std::vector<double>& weights, Streams* df,
                      double* dtheta) const override;
  RopeConstants resolve(const double* theta) const { return resolve_rope(c_, theta); }
  const RopeConstants& constants() const { return c_; }

 private:
  RopeConstants c_;
};

}  // namespace pinnbake::physics
