#include "physics/chain.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "core/error.h"
#include "core/text.h"

namespace pinnbake::physics {

double ChainSpec::mass(int i) const {
  const int S = static_cast<int>(rest.size());
  if (follow) return i > 0 ? rest[static_cast<std::size_t>(i - 1)] : 0;
  const double left = i > 0 ? rest[static_cast<std::size_t>(i - 1)] : 0;
  const double right = i < S ? rest[static_cast<std::size_t>(i)] : 0;
  return (left + right) / 2;
}

void chain_accelerations(const ChainSpec& spec, double t, const ChainState& s, std::vector<Eigen::Vector3d>* a) {
  const int N = spec.nodes();
  a->assign(static_cast<std::size_t>(N), Eigen::Vector3d::Zero());
  const double c2 = spec.wave_speed * spec.wave_speed;
  for (int seg = 0; seg + 1 < N; ++seg) {
    const Eigen::Vector3d d = s.x[static_cast<std::size_t>(seg + 1)] - s.x[static_cast<std::size_t>(seg)];
    const double len = d.norm();
    const double l = spec.rest[static_cast<std::size_t>(seg)];
    // Tension per unit density along the segment: c^2 strain, times the unit direction.
    Eigen::Vector3d F = len > 0 ? Eigen::Vector3d(d * (c2 * (len / l - 1) / len)) : Eigen::Vector3d::Zero();
    // Following, every bone's stretch mode has the same frequency c / l and the one above drives it at
    // resonance: the segment is critically damped along its axis (its swing is not touched).
    if (spec.follow && len > 0) {
      const Eigen::Vector3d e = d / len;
      const double rate = (s.v[static_cast<std::size_t>(seg + 1)] - s.v[static_cast<std::size_t>(seg)]).dot(e);
      F += 2 * spec.wave_speed * rate * e;
    }
    if (!spec.follow) (*a)[static_cast<std::size_t>(seg)] += F;
    (*a)[static_cast<std::size_t>(seg + 1)] -= F;
  }
  for (int i = 1; i < N; ++i) {
    auto& ai = (*a)[static_cast<std::size_t>(i)];
    ai = ai / spec.mass(i) + spec.gravity - spec.damping_of(i) * s.v[static_cast<std::size_t>(i)];
  }
  if (spec.external) {
    thread_local std::vector<Eigen::Vector3d> extra;
    spec.external(t, s, &extra);
    for (int i = 1; i < N; ++i) (*a)[static_cast<std::size_t>(i)] += extra[static_cast<std::size_t>(i)];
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
  if (!spec.node_damping.empty() && spec.node_damping.size() != static_cast<std::size_t>(spec.nodes()))
    fail(Exit::internal, "chain: per-node damping needs one value per node");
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
    chain_accelerations(spec, tn, s, &a);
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
  chain_accelerations(spec, t0, s, &a);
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

ChainTrajectory::ChainTrajectory(const ChainSpec& spec, const ChainState& start, const TopMotion& top, double t0,
                                 double t1, double max_step)
    : nodes_(spec.nodes()), t0_(t0) {
  check(spec, start);
  if (!(t1 > t0)) fail(Exit::internal, "chain: a trajectory needs t1 > t0");
  const double lmin = *std::min_element(spec.rest.begin(), spec.rest.end());
  const double hmax = std::min(max_step, kTrajectoryStepFraction * lmin / spec.wave_speed);
  const double steps = std::max(1.0, std::ceil((t1 - t0) / hmax - 1e-9));
  if (!(steps * nodes_ <= kMaxTrajectoryEntries))
    fail(Exit::bad_input, "chain: " + format_number("%.6g", steps) + " steps of " + format_number("%.3g", hmax) +
                              " s over " + std::to_string(nodes_) + " nodes (wave speed " +
                              format_number("%g", spec.wave_speed) + " m/s, shortest segment " + format_number("%g", lmin) +
                              " m, " + format_number("%g", t1 - t0) + " s) exceed " +
                              format_number("%g", kMaxTrajectoryEntries) + " table entries");
  steps_ = static_cast<int>(steps);
  h_ = (t1 - t0) / steps_;
  table_.resize(static_cast<std::size_t>(steps_ + 1) * static_cast<std::size_t>(nodes_) * 9);
  const auto N = static_cast<std::size_t>(nodes_);
  ChainState s = start, stage = start;
  std::vector<Eigen::Vector3d> a[4], v[4];
  const auto accelerations = [&](double t, ChainState& st, std::vector<Eigen::Vector3d>* acc) {
    top(t, &st.x[0], &st.v[0]);
    chain_accelerations(spec, t, st, acc);
  };
  // Stage j >= 1 of RK4: the state at s + c h (v, a) of the previous stage.
  const auto at_stage = [&](int j, double c) {
    for (std::size_t i = 1; i < N; ++i) {
      stage.x[i] = s.x[i] + c * h_ * v[j - 1][i];
      stage.v[i] = s.v[i] + c * h_ * a[j - 1][i];
    }
    v[j] = stage.v;
  };
  for (int k = 0;; ++k) {
    const double t = t0 + k * h_;
    accelerations(t, s, &a[0]);  // the first stage is the acceleration at the state itself
    v[0] = s.v;
    for (std::size_t i = 0; i < N; ++i) {
      double* row = table_.data() + (static_cast<std::size_t>(k) * N + i) * 9;
      Eigen::Map<Eigen::Vector3d> x(row), vel(row + 3), acc(row + 6);
      x = s.x[i];
      vel = s.v[i];
      acc = a[0][i];
    }
    if (k == steps_) break;
    at_stage(1, 0.5);
    accelerations(t + 0.5 * h_, stage, &a[1]);
    v[1][0] = stage.v[0];
    at_stage(2, 0.5);
    accelerations(t + 0.5 * h_, stage, &a[2]);
    v[2][0] = stage.v[0];
    at_stage(3, 1);
    accelerations(t + h_, stage, &a[3]);
    for (std::size_t i = 1; i < N; ++i) {
      s.x[i] += h_ / 6 * (v[0][i] + 2 * v[1][i] + 2 * v[2][i] + v[3][i]);
      s.v[i] += h_ / 6 * (a[0][i] + 2 * a[1][i] + 2 * a[2][i] + a[3][i]);
    }
  }
}

Eigen::Matrix3d ChainTrajectory::at(double t, int node) const {
  const double u = (t - t0_) / h_;
  const int k = std::clamp(static_cast<int>(std::floor(u)), 0, steps_ - 1);
  const double s = u - k, s2 = s * s, s3 = s2 * s, s4 = s3 * s, s5 = s4 * s;
  // Quintic Hermite basis on [0, 1] (value, first and second derivative in s) for p0, v0, a0, p1, v1, a1.
  const double H[3][6] = {
      {1 - 10 * s3 + 15 * s4 - 6 * s5, s - 6 * s3 + 8 * s4 - 3 * s5, (s2 - 3 * s3 + 3 * s4 - s5) / 2,
       10 * s3 - 15 * s4 + 6 * s5, -4 * s3 + 7 * s4 - 3 * s5, (s3 - 2 * s4 + s5) / 2},
      {-30 * s2 + 60 * s3 - 30 * s4, 1 - 18 * s2 + 32 * s3 - 15 * s4, (2 * s - 9 * s2 + 12 * s3 - 5 * s4) / 2,
       30 * s2 - 60 * s3 + 30 * s4, -12 * s2 + 28 * s3 - 15 * s4, (3 * s2 - 8 * s3 + 5 * s4) / 2},
      {-60 * s + 180 * s2 - 120 * s3, -36 * s + 96 * s2 - 60 * s3, (2 - 18 * s + 36 * s2 - 20 * s3) / 2,
       60 * s - 180 * s2 + 120 * s3, -24 * s + 84 * s2 - 60 * s3, (6 * s - 24 * s2 + 20 * s3) / 2}};
  const auto row = [&](int step) {
    return table_.data() + (static_cast<std::size_t>(step) * static_cast<std::size_t>(nodes_) + static_cast<std::size_t>(node)) * 9;
  };
  const double* a = row(k);
  const double* b = row(k + 1);
  // Entry j (its derivative order j % 3) enters derivative d scaled by h^(j % 3 - d); the power 0 is
  // exactly 1, so the start state comes out exactly.
  const double power[5] = {1 / (h_ * h_), 1 / h_, 1, h_, h_ * h_};
  const double* src[6] = {a, a + 3, a + 6, b, b + 3, b + 6};
  Eigen::Matrix3d out = Eigen::Matrix3d::Zero();
  for (int d = 0; d < 3; ++d)
    for (int j = 0; j < 6; ++j) out.col(d) += (H[d][j] * power[j % 3 - d + 2]) * Eigen::Map<const Eigen::Vector3d>(src[j]);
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
