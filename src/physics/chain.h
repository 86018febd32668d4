// The reference integrator of the rope: a discrete chain of point masses joined by springs, the top node
// driven along a given motion, under gravity and velocity damping. It is the rope bake's oracle (the tests
// and the report's "distance to the integrator"), the start state's source and (ChainTrajectory, RK4) the
// baseline under the rope fit's networks.
//
// Discretisation (the same one physics/rope.h's residual uses): node i carries the lumped mass
// rho (l_{i-1} + l_i) / 2 of the rope around it (the bottom node half its segment), segment s the tension
// T_s = k (|x_{s+1} - x_s| / l_s - 1) with k = rho c^2 (tension per unit strain, c the wave speed), so
//     m_i x_i'' = T_i e_i - T_{i-1} e_{i-1} + m_i g - m_i gamma x_i',   e_s = (x_{s+1} - x_s) / |x_{s+1} - x_s|
// and rho cancels: only c, gamma, g and the rest lengths matter. Springs pull and push (a rope under
// compression is a spring too, as in the continuous model).
//
// Follow-the-leader chains (ChainSpec::follow, VRM's spring bones, physics/spring_bone.h): each segment's
// spring acts on its lower node only (a bone's tail follows its head and never pulls it), node i's mass is
// then its segment's rest length l_{i-1}, each segment is critically damped along its axis (2 c / l times
// its stretch rate: the bones' stretch modes, all at c / l, would otherwise drive each other at resonance
// down the chain; the rope residual of physics/rope.h leaves this term out, zero where the bones keep their
// lengths), each node may have its own damping, and `external` adds
// accelerations that depend on the time and the state (stiffness towards a rest pose, colliders).
//
// Velocity Verlet with a fixed step no longer than kStabilityFraction of the fastest segment's wave
// crossing time (l / c) and no longer than max_step: the step depends on the chain, never on a frame rate.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <vector>

namespace pinnbake::physics {

struct ChainState {
  std::vector<Eigen::Vector3d> x, v;  // per node, top first
};

// Accelerations added per node (top first; the top's entry is ignored) at time t in state s.
using ChainForce = std::function<void(double t, const ChainState& s, std::vector<Eigen::Vector3d>* a)>;

struct ChainSpec {
  std::vector<double> rest;  // segment rest lengths l_s > 0 (m), nodes - 1 of them
  double wave_speed = 50;    // c = sqrt(k / rho), m/s
  double damping = 1;        // gamma, 1/s
  Eigen::Vector3d gravity{0, -9.81, 0};
  bool follow = false;                // each segment pulls its lower node only
  std::vector<double> node_damping;   // per node (top first), replacing `damping` when not empty
  ChainForce external;                // added accelerations, or none

  int nodes() const { return static_cast<int>(rest.size()) + 1; }
  // Lumped mass of node i per unit line density (m): (l_{i-1} + l_i) / 2, or l_{i-1} when following.
  double mass(int i) const;
  double damping_of(int i) const { return node_damping.empty() ? damping : node_damping[static_cast<std::size_t>(i)]; }
};

// The top node's prescribed motion: position and velocity at time t.
using TopMotion = std::function<void(double t, Eigen::Vector3d* x, Eigen::Vector3d* v)>;

// Fraction of l / c a step may take (Verlet is stable below 2 / omega_max ~ l / c).
constexpr double kStabilityFraction = 0.2;
// Longest step whatever the stiffness, s: keeps the swing (~10 rad/s) resolved to ~1e-7.
constexpr double kMaxChainStep = 1e-3;

// Accelerations of every node at time t (the top's entry is unused, set to zero).
void chain_accelerations(const ChainSpec& spec, double t, const ChainState& s, std::vector<Eigen::Vector3d>* a);

// The state at each of `times` (ascending, >= t0), integrated from `start` at t0. The top follows `top`.
std::vector<ChainState> simulate_chain(const ChainSpec& spec, const ChainState& start, const TopMotion& top, double t0,
                                       const std::vector<double>& times, double max_step = kMaxChainStep);

// The chain's trajectory over [t0, t1] as a dense table: classical Runge-Kutta (RK4) states at equal steps
// no longer than kTrajectoryStepFraction l / c (and max_step), with the equation of motion's acceleration
// at each, interpolated per node by quintic Hermite, so position, velocity and acceleration are
// continuous and match the table at every step: the curve starts on `start` exactly. The rope fit's
// baseline under its network (fit/rope_fit.h), whose residual is evaluated between the steps: there a
// quintic through Verlet's states misses the equation of motion by ~h omega / 12 of the acceleration
// (Verlet's velocities are off by O(h^2 omega^3): 3 % for the fastest stretch mode at simulate_chain's
// step), RK4's data by ~(h omega)^4 / 120. Memory: 9 doubles per node and step.
// RK4's step as a fraction of l / c: h omega <= 0.2 for the fastest stretch mode (omega ~ 2 c / l). A
// coarser step leaves the baseline's error to the network, and the inextensible fit then needs several
// times the iterations.
constexpr double kTrajectoryStepFraction = 0.1;
// Table entries (steps x nodes, 72 bytes each) a trajectory may hold: 720 MB. Beyond is Error bad_input
// (a wave speed far above the chain's, or a long window), checked before anything is allocated.
constexpr double kMaxTrajectoryEntries = 1e7;
class ChainTrajectory {
 public:
  ChainTrajectory(const ChainSpec& spec, const ChainState& start, const TopMotion& top, double t0, double t1,
                  double max_step = kMaxChainStep);
  int steps() const { return steps_; }
  // Node i's position, velocity and acceleration at t (columns). Outside [t0, t1] the end interval's
  // polynomial continues.
  Eigen::Matrix3d at(double t, int node) const;

 private:
  int nodes_ = 0, steps_ = 0;
  double t0_ = 0, h_ = 1;
  std::vector<double> table_;  // per step k, per node: x, v, a
};

// The chain hanging at rest under gravity below a fixed top at `top` (the static solution, by damped
// relaxation until the largest speed is below kRestSpeed), from the straight pose along gravity.
constexpr double kRestSpeed = 1e-10;  // m/s
ChainState hanging_rest(const ChainSpec& spec, const Eigen::Vector3d& top);

// Total energy per unit line density (kinetic + elastic + gravity), m^3/s^2: conserved without damping
// when the top is fixed.
double chain_energy(const ChainSpec& spec, const ChainState& s);

}  // namespace pinnbake::physics
