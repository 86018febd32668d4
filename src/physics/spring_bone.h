// VRM spring bones (VRMC_springBone 1.0, VRM 0.x secondaryAnimation) as continuous-time forces on a chain
// whose segments follow their heads (physics/chain.h ChainSpec::follow): what the VRM runtime's per-frame
// update does, in accelerations.
//
// The runtime moves the tail of bone j (chain node j + 1, the bone from node j to node j + 1) once per
// frame of dt: next = tail + (1 - d)(tail - prev) + dt (s e_j + p g), puts it back at the bone's length from
// the bone's head (node j, already moved this frame), pushes it out of the colliders, then turns the bone to
// point at it. In velocities v = (tail - prev) / dt that is v' = (1 - d) v + s e_j + p g per frame, the exact
// one-frame step of dv/dt = A_j - gamma_j v with
//     gamma_j = -f0 ln(1 - d)                   (f0 the frame rate the constants are read at)
//     A_j     = (s e_j + p g) gamma_j / d       (the same terminal velocity (s e_j + p g) / d; f0 (...) at d = 0)
// where e_j is bone j's rest direction turned with its parent's CURRENT frame: the top's parent's world
// rotation for bone 0, bone j - 1's rotation as the runtime sets it (its rest rotation turned by the
// shortest arc from its rest direction to where it points) for the bones below. So stiffness is a pull
// towards the rest pose relative to the parent, which turns with the head; for a straight chain it is a
// bending stiffness (e_j is the direction of bone j - 1).
//
// A `center` (VRM's spring.center / boneGroups' center: a node, e.g. the hips) keeps the tails' current
// and previous positions in that node's space: the runtime's inertia term (1 - d)(tail - prev) is taken
// there, while stiffness, gravity, the length constraint and the colliders act in world space as without
// it. With y = C^-1 x (C the center's world matrix) the frame step is y' += C^-1 dt (s e_j + p g) on
// (1 - d) y', whose limit as dt -> 0 is y'' = C^-1 A_j - gamma_j y'; in world space
//     x'' = A_j - gamma_j (v - C' y) + C'' y + 2 C'_lin C_lin^-1 (v - C' y)
// (C' y the velocity the center's motion gives the point x, the rest the frame's acceleration and Coriolis
// terms): a tail at rest in the center's space moves with it and the drag acts on the velocity relative
// to it. The chain's own damping supplies -gamma_j v; accelerations() adds the rest. C' and C'' are
// central differences of C with step kCenterStep: glTF interpolates an animation piecewise, so the
// center's velocity jumps at its keys and each jump's impulse is spread over 2 kCenterStep (well inside one
// runtime frame) with its total kept.
//
// Node scale (as three-vrm): a collider's offset and a capsule's tail go through its node's full world
// matrix (scale included), its radius and the joints' hit radii are taken as they are; the rest direction
// e_j goes through the full matrices too (the parent's world matrix times the joint's rest rotation and
// scale), and each bone's frame below is its parent's matrix times its rest rotation, the swing and its rest
// scale. The bones' lengths are their world lengths (the chain's, physics/chain.h).
//
// Colliders (spheres and capsules with their offsets in their node's frame, moving with the node) push a
// tail out by a stiff penalty, with the normal velocity damped critically while inside (the runtime's
// projection is inelastic): acceleration k depth n - 2 sqrt(k) (v.n) n, depth = the tail's hit radius
// plus the collider's radius minus its distance from the shape, k = collider_stiffness. project_out() moves
// points out of every collider as the runtime does after each step.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <functional>
#include <type_traits>
#include <utility>
#include <vector>

namespace pinnbake::physics {

struct SpringBoneCollider {
  int frame = 0;              // index into SpringBoneChain::frames: the node it is attached to
  bool capsule = false;       // sphere: offset and radius; capsule: offset to tail, radius
  Eigen::Vector3d offset = Eigen::Vector3d::Zero(), tail = Eigen::Vector3d::Zero();
  double radius = 0;
};

struct SpringBoneJoint {
  Eigen::Quaterniond rest_local = Eigen::Quaterniond::Identity();  // the joint's rest rotation in its parent's frame
  Eigen::Vector3d rest_scale = Eigen::Vector3d::Ones();            // the joint's rest scale
  Eigen::Vector3d axis{0, -1, 0};  // unit: the bone's rest direction in its own frame (its tail's rest translation)
  double stiffness = 0;            // A's stiffness part, m/s^2 along e_j: s gamma_j / d
  Eigen::Vector3d gravity = Eigen::Vector3d::Zero();  // A's gravity part, m/s^2: p g gamma_j / d
  double damping = 0;              // gamma_j, 1/s
  double hit_radius = 0;           // m
  std::vector<int> colliders;      // into SpringBoneChain::colliders
};

// A node's rigid world frame at a time: rotation (unit quaternion) and origin.
using NodeFrame = std::function<void(double t, Eigen::Quaterniond* rotation, Eigen::Vector3d* origin)>;

// A node's world matrix at a time (scale included), made from a function of t that returns it or from a
// NodeFrame-like function that gives a rigid frame; empty: none.
class NodeTransform {
 public:
  NodeTransform() = default;
  template <class F>
    requires std::is_invocable_r_v<Eigen::Matrix4d, F, double>
  NodeTransform(F f) : f_(std::move(f)) {}  // NOLINT: converting, as std::function
  template <class F>
    requires std::is_invocable_v<F, double, Eigen::Quaterniond*, Eigen::Vector3d*>
  NodeTransform(F f)  // NOLINT
      : f_([f = std::move(f)](double t) {
          Eigen::Quaterniond r = Eigen::Quaterniond::Identity();
          Eigen::Vector3d o = Eigen::Vector3d::Zero();
          f(t, &r, &o);
          Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
          m.topLeftCorner<3, 3>() = r.normalized().toRotationMatrix();
          m.topRightCorner<3, 1>() = o;
          return m;
        }) {}
  explicit operator bool() const { return static_cast<bool>(f_); }
  Eigen::Matrix4d operator()(double t) const { return f_(t); }

 private:
  std::function<Eigen::Matrix4d(double)> f_;
};

// The step of the central differences that give the center's velocity and acceleration, s (half a frame
// of the VRM runtime at 60 frames/s).
constexpr double kCenterStep = 1.0 / 120;

// c held inside [t0, t1] and continued past each end at its end velocity (a one-sided difference over
// `step`, s, inward). A clip's center holds its end pose outside the clip, and that stop would enter
// center_accelerations()' central differences near the ends as a kick the runtime never sees inside it.
NodeTransform continued_past_ends(NodeTransform c, double t0, double t1, double step);

struct SpringBoneChain {
  std::vector<SpringBoneJoint> joints;  // bone j: chain node j to j + 1
  NodeTransform top_parent;             // the world matrix of the top's parent (it turns e_0), or identity
  std::vector<NodeTransform> frames;    // the colliders' nodes
  std::vector<SpringBoneCollider> colliders;
  double collider_stiffness = 1e6;      // k, 1/s^2: a tail pressed with 100 m/s^2 enters by 0.1 mm
  NodeTransform center;                 // the center's world matrix, or none (inertia in world space)

  // Per chain node (top first) the acceleration the center's motion adds at t (the drag on the velocity
  // relative to the center, the frame's acceleration and Coriolis terms); zero without a center.
  void center_accelerations(double t, const std::vector<Eigen::Vector3d>& x, const std::vector<Eigen::Vector3d>& v,
                            std::vector<Eigen::Vector3d>* a) const;

  // Per chain node (top first) the acceleration (stiffness, gravity, colliders, the center's terms) at t for
  // positions x and velocities v; the top's entry is zero. The bone directions e_j: rest_directions().
  void accelerations(double t, const std::vector<Eigen::Vector3d>& x, const std::vector<Eigen::Vector3d>& v,
                     std::vector<Eigen::Vector3d>* a) const;
  // e_j of every bone at t for positions x (unit vectors, world space).
  std::vector<Eigen::Vector3d> rest_directions(double t, const std::vector<Eigen::Vector3d>& x) const;
  void rest_directions(double t, const std::vector<Eigen::Vector3d>& x, std::vector<Eigen::Vector3d>* e) const;
  // The deepest entry (m, >= 0) of chain node i (>= 1) into one of its bone's colliders at t.
  double depth(double t, int node, const Eigen::Vector3d& x) const;
  // Moves chain nodes below the top out of their colliders (each tail along the shape's normal, then back
  // to its bone's length from its head, head first, as the runtime does); returns the largest move, m.
  double project_out(double t, std::vector<Eigen::Vector3d>* x) const;
  // Every collider's shape at t, world space: its start (a sphere's centre, a capsule's offset end) and
  // axis (the capsule's tail minus its start; zero for a sphere).
  void shapes(double t, std::vector<Eigen::Vector3d>* start, std::vector<Eigen::Vector3d>* axis) const;
};

// How deep a fitted chain may enter a collider before the projection that moves the output's points out
// (m): the bake warns beyond it (the report's collider_depth). The runtime's own deepest entry on the
// generated avatars is ~0.01 mm; 1 mm is the scale at which a hair strand visibly sinks into a head.
constexpr double kColliderTolerance = 1e-3;
// The depth the PINN's penetration term lets pass (m; physics/rope.h takes the reach less this): the
// integrator's own stiff contact enters by a / collider_stiffness (0.1 mm under 100 m/s^2), and a window that
// sits on the integrator's chain must stay a zero of its loss.
constexpr double kColliderSlack = 2.5e-4;

}  // namespace pinnbake::physics
