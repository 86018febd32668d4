#include "fit/problem.h"

#include <cmath>
#include <string>

#include "core/error.h"

namespace pinnbake::fit {

void check_problem(const Problem& p) {
  if (p.keys.empty()) fail(Exit::bad_input, "fit: no keys");
  if (!(std::isfinite(p.start) && std::isfinite(p.end) && p.end > p.start))
    fail(Exit::bad_input, "fit: empty or non-finite clip [" + std::to_string(p.start) + ", " + std::to_string(p.end) + "]");
  for (std::size_t i = 0; i < p.keys.size(); ++i) {
    const Key& k = p.keys[i];
    const std::string at = "fit: key " + std::to_string(i);
    if (!std::isfinite(k.time) || k.time < p.start || k.time > p.end) fail(Exit::bad_input, at + ": time outside the clip");
    if (i > 0 && !(k.time > p.keys[i - 1].time)) fail(Exit::bad_input, at + ": times not strictly increasing");
    if (!k.position && !k.velocity) fail(Exit::bad_input, at + ": neither a position nor a velocity");
    if ((k.position && !k.position->allFinite()) || (k.velocity && !k.velocity->allFinite()))
      fail(Exit::bad_input, at + ": non-finite value");
  }
}

Scaling make_scaling(const Problem& p, const Eigen::Vector3d& anchor) {
  Scaling s;
  s.t0 = p.start;
  s.T = p.end - p.start;
  Eigen::Vector3d lo = anchor, hi = anchor;
  bool first = true;
  for (const Key& k : p.keys) {
    if (!k.position) continue;
    lo = first ? *k.position : Eigen::Vector3d(lo.cwiseMin(*k.position));
    hi = first ? *k.position : Eigen::Vector3d(hi.cwiseMax(*k.position));
    first = false;
  }
  s.center = 0.5 * (lo + hi);
  double S = 0.5 * (hi - lo).maxCoeff();
  for (const Key& k : p.keys) {
    if (k.position) S = std::max(S, (*k.position - anchor).norm());
    // A key velocity sweeps |v| T / (2 pi) per radian of a one-period clip: the motion's likely extent.
    if (k.velocity) S = std::max(S, k.velocity->norm() * s.T / (2 * M_PI));
  }
  // Everything at the anchor and at rest: any positive scale is right.
  s.S = S > 0 ? S : 1;
  return s;
}

std::vector<UnitKey> unit_keys(const Problem& p, const Scaling& s) {
  std::vector<UnitKey> out;
  out.reserve(p.keys.size());
  for (const Key& k : p.keys) {
    UnitKey u;
    u.tau = s.tau(k.time);
    u.has_position = k.position.has_value();
    if (k.position) u.y = s.y(*k.position);
    if (k.velocity) {
      u.has_velocity = true;
      u.v = *k.velocity * (s.T / s.S);
    }
    out.push_back(u);
  }
  return out;
}

}  // namespace pinnbake::fit
