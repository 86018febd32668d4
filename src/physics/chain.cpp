#include "physics/chain.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace pinnbake::physics {

double ChainSpec::mass(int i) const {
  const int S = static_cast<int>(rest.size());
  const double left = i > 0 ? rest[static_cast<std::size_t>(i - 1)] : 0;
  const double right = i < S ? rest[static_cast<std::size_t>(i)] : 0;
  return (left + right) / 2;
}

void chain_accelerations(const ChainSpec& spec, const ChainState& s, std::vector<Eigen::Vector3d>* a) {
  const int N = spec.nodes();
  a->assign(static_cast<std::size_t>(N), Eigen::Vector3d::Zero());
  const double c2 = spec.wave_speed * spec.wave_speed;
  for (int seg = 0; seg + 1 < N; ++seg) {
    const Eigen::Vector3d d = s.x[static_cast<std::size_t>(seg + 1)] - s.x[static_cast<std::size_t>(seg)];
    const double len = d.norm();
    const double l = spec.rest[static_cast<std::size_t>(seg)];
    // Tension per unit density along the segment: c^2 strain, times the unit direction.
    const Eigen::Vector3d F = len > 0 ? Eigen::Vector3d(d * (c2 * (len / l - 1) / len)) : Eigen::Vector3d::Zero();
    (*a)[static_cast<std::size_t>(seg)] += F;
    (*a)[static_cast<std::size_t>(seg + 1)] -= F;
  }
  for (int i = 1; i < N; ++i) {
    auto& ai = (*a)[static_cast<std::size_t>(i)];
    ai = ai / spec.mass(i) + spec.gravity - spec.damping * s.v[static_cast<std::size_t>(i)];
  }
  (*a)[0].setZero();
}

namespace {

void check(const ChainSpec& spec, const ChainState& s) {
  if (spec.rest.empty()) fail(Exit::internal, "chain: a chain needs at least two nodes");
  for (double l : spec.rest)
    if (!(l > 0) || !std::isfinite(l)) fail(Exit::internal, "chain: segment rest lengths must be > 0");
  if (!(spec.wave_speed > 0) || !std::isfinite(spec.wave_speed) || !(spec.damping >= 0))
    fail(Exit::internal, "chain: wave speed must be > 0 and damping >= 0");
  if (s.x.size() != static_cast<std::size_t>(spec.nodes()) || s.v.size() != s.x.size())
    fail(Exit::internal, "chain: the state has the wrong node count");
}

double step_for(const ChainSpec& spec, double max_step) {
  const double lmin = *std::min_element(spec.rest.begin(), spec.rest.end());
  return std::min(max_step, kStabilityFraction * lmin / spec.wave_speed);
}

// Velocity Verlet from s at t over `steps` steps of h; the top is set from the motion at every step.
void advance(const ChainSpec& spec, ChainState& s, std::vector<Eigen::Vector3d>& a, const TopMotion& top, double t,
             double h, long steps) {
  const int N = spec.nodes();
  for (long k = 0; k < steps; ++k) {
    for (int i = 1; i < N; ++i) {
      s.v[static_cast<std::size_t>(i)] += 0.5 * h * a[static_cast<std::size_t>(i)];
      s.x[static_cast<std::size_t>(i)] += h * s.v[static_cast<std::size_t>(i)];
    }
    const double tn = t + static_cast<double>(k + 1) * h;
    top(tn, &s.x[0], &s.v[0]);
    // Damping makes the acceleration depend on v: the half-step velocity stands in for it (the usual
    // explicit treatment; its error is O(h gamma), far below the test tolerances at these steps).
    chain_accelerations(spec, s, &a);
    for (int i = 1; i < N; ++i) s.v[static_cast<std::size_t>(i)] += 0.5 * h * a[static_cast<std::size_t>(i)];
  }
}

}  // namespace

std::vector<ChainState> simulate_chain(const ChainSpec& spec, const ChainState& start, const TopMotion& top, double t0,
                                       const std::vector<double>& times, double max_step) {
  check(spec, start);
  const double hmax = step_for(spec, max_step);
  ChainState s = start;
  top(t0, &s.x[0], &s.v[0]);
  std::vector<Eigen::Vector3d> a;
  chain_accelerations(spec, s, &a);
  std::vector<ChainState> out;
  double t = t0;
  for (double target : times) {
    if (target < t) fail(Exit::internal, "chain: output times must ascend from t0");
    const long steps = static_cast<long>(std::ceil((target - t) / hmax - 1e-9));
    if (steps > 0) advance(spec, s, a, top, t, (target - t) / static_cast<double>(steps), steps);
    t = target;
    out.push_back(s);
  }
  return out;
}

ChainState hanging_rest(const ChainSpec& spec, const Eigen::Vector3d& top) {
  ChainSpec relax = spec;
  const double L = [&] {
    double sum = 0;
    for (double l : spec.rest) sum += l;
    return sum;
  }();
  // Critically damp the slowest swing (~sqrt(g / L)) so relaxation takes a few of its periods.
  const double g = std::max(spec.gravity.norm(), 1e-9);
  relax.damping = std::max(spec.damping, 4 * std::sqrt(g / L));
  const Eigen::Vector3d down = spec.gravity.norm() > 0 ? Eigen::Vector3d(spec.gravity.normalized()) : Eigen::Vector3d(0, -1, 0);
  ChainState s;
  s.x.push_back(top);
  for (double l : spec.rest) s.x.push_back(s.x.back() + l * down);
  s.v.assign(s.x.size(), Eigen::Vector3d::Zero());
  const TopMotion fixed = [top](double, Eigen::Vector3d* x, Eigen::Vector3d* v) {
    *x = top;
    v->setZero();
  };
  const double chunk = 1.0;
  for (int round = 0; round < 200; ++round) {
    s = simulate_chain(relax, s, fixed, 0, {chunk})[0];
    double vmax = 0;
    for (const auto& v : s.v) vmax = std::max(vmax, v.norm());
    if (vmax < kRestSpeed) break;
  }
  for (auto& v : s.v) v.setZero();
  return s;
}

double chain_energy(const ChainSpec& spec, const ChainState& s) {
  const int N = spec.nodes();
  const double c2 = spec.wave_speed * spec.wave_speed;
  double e = 0;
  for (int i = 1; i < N; ++i)
    e += spec.mass(i) * (0.5 * s.v[static_cast<std::size_t>(i)].squaredNorm() - spec.gravity.dot(s.x[static_cast<std::size_t>(i)]));
  for (int seg = 0; seg + 1 < N; ++seg) {
    const double l = spec.rest[static_cast<std::size_t>(seg)];
    const double strain = (s.x[static_cast<std::size_t>(seg + 1)] - s.x[static_cast<std::size_t>(seg)]).norm() / l - 1;
    e += 0.5 * c2 * l * strain * strain;
  }
  return e;
}

}  // namespace pinnbake::physics
