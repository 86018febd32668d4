// The keys' interpolant as a linear map. Through unit keys (tau_k, y_k, and v_k = dy/dtau where a key
// has a velocity) the curve g is the C1 piecewise-cubic Hermite interpolant with tangents v_k where
// given and the natural cubic spline's elsewhere (C2 where no key has a velocity); before the first and
// after the last key it is the end tangent's straight line. A key without a position (fit/problem.h)
// is a node of value 0 with its velocity as tangent: its value weights A_j(.)_k are zero, so g(tau_k) = 0
// and, interpolating a network's misses, the correction leaves the network's value there alone.
// g is linear in the key data:
//     g^(j)(tau) = sum_k A_j(tau)_k y_k + sum_k B_j(tau)_k v_k,   j = 0, 1, 2 (value, d/dtau, d2/dtau2)
// so the same weights interpolate the keys (the Ansatz's g, fit/ansatz.h) and a network's misses at the
// keys (fit/key_correction.h).
#pragma once

#include <Eigen/Core>
#include <functional>
#include <vector>

#include "fit/problem.h"

namespace pinnbake::fit {

// A curve put under a fit's network, b | b' | b'' as columns at tau: the spring's free oscillation
// (fit/key_correction.h), the rope's integrated chain (fit/rope_fit.h). The keys' interpolant then carries
// the keys' misses of b.
using Baseline = std::function<Eigen::Matrix3d(double tau)>;
// The keys with b taken off: positions where a key has one, velocities where it has one.
std::vector<UnitKey> misses_of(std::vector<UnitKey> keys, const Baseline& b);

class KeyInterpolant {
 public:
  KeyInterpolant() = default;
  explicit KeyInterpolant(const std::vector<UnitKey>& keys);

  struct Weights {
    Eigen::MatrixXd A[3], B[3];  // n x K: the weights of key values and of key velocities in g, g', g''
  };
  Weights weights(const Eigen::VectorXd& tau) const;
  // g | g' | g'' at the weights' points (3 x 3n) for the keys' own data.
  Eigen::MatrixXd values(const Weights& w) const;

  int keys() const { return static_cast<int>(tau_.size()); }
  const std::vector<double>& times() const { return tau_; }

 private:
  std::vector<double> tau_;
  std::vector<int> no_position_;  // keys without a position: their columns of A are 0
  Eigen::MatrixXd Y_, V_;  // 3 x K key values and velocities (0 where a key has none)
  Eigen::MatrixXd T_, U_;  // K x K: the Hermite tangents m = T y + U v
};

}  // namespace pinnbake::fit
