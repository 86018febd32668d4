#include "physics/spring_bone.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <memory>
#include <numbers>

#include "physics/chain.h"

namespace pinnbake::physics {
namespace {

constexpr double kRounding = 1e-12;

// A straight chain hanging along -y from the origin, bones of `l`, identity rest rotations.
SpringBoneChain straight(int bones, double stiffness) {
  SpringBoneChain c;
  for (int j = 0; j < bones; ++j) {
    SpringBoneJoint J;
    J.stiffness = stiffness;
    c.joints.push_back(J);
  }
  return c;
}

NodeFrame fixed_frame(const Eigen::Quaterniond& r, const Eigen::Vector3d& o) {
  return [r, o](double, Eigen::Quaterniond* q, Eigen::Vector3d* p) { *q = r, *p = o; };
}

// VRM's stiffness pulls towards the rest direction in the parent's current frame: the first bone's turns
// with the top's parent, each lower bone's is the direction its parent bone points in (a straight chain).
TEST(SpringBone, RestDirectionsTurnWithTheParentFrame) {
  SpringBoneChain c = straight(2, 1);
  const Eigen::Quaterniond quarter(Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitZ()));
  c.top_parent = fixed_frame(quarter, Eigen::Vector3d::Zero());
  // The first bone points along +z, the second anywhere.
  const std::vector<Eigen::Vector3d> x = {{0, 0, 0}, {0, 0, 0.1}, {0.1, 0, 0.1}};
  const auto e = c.rest_directions(0, x);
  EXPECT_NEAR((e[0] - Eigen::Vector3d(1, 0, 0)).norm(), 0, kRounding);  // -y turned a quarter about z
  EXPECT_NEAR((e[1] - Eigen::Vector3d(0, 0, 1)).norm(), 0, kRounding);  // along bone 0
}

TEST(SpringBone, AccelerationsAreStiffnessAlongTheRestDirectionPlusGravity) {
  SpringBoneChain c = straight(1, 2.5);
  c.joints[0].gravity = {0, -1, 0};
  std::vector<Eigen::Vector3d> a;
  c.accelerations(0, {{0, 0, 0}, {0.1, 0, 0}}, {{0, 0, 0}, {0, 0, 0}}, &a);
  EXPECT_EQ(a[0], Eigen::Vector3d::Zero());
  EXPECT_NEAR((a[1] - Eigen::Vector3d(0, -3.5, 0)).norm(), 0, kRounding);
}

// Sphere: depth = radius + hit radius - distance from the offset centre (in the node's frame, moving with
// it); the capsule measures from the nearest point of its segment.
TEST(SpringBone, CollidersMeasureAndProjectOut) {
  SpringBoneChain c = straight(1, 0);
  c.joints[0].hit_radius = 0.01;
  c.joints[0].colliders = {0, 1};
  c.frames.push_back(fixed_frame(Eigen::Quaterniond::Identity(), Eigen::Vector3d(1, 0, 0)));
  SpringBoneCollider sphere;
  sphere.offset = {0, 0.5, 0};
  sphere.radius = 0.1;
  SpringBoneCollider capsule;
  capsule.capsule = true;
  capsule.offset = {0, -1, 0};
  capsule.tail = {0, -2, 0};
  capsule.radius = 0.2;
  c.colliders = {sphere, capsule};
  // 0.05 from the sphere's centre (1, 0.5, 0): 0.06 deep.
  EXPECT_NEAR(c.depth(0, 1, Eigen::Vector3d(1.05, 0.5, 0)), 0.06, kRounding);
  // Beside the capsule's shaft at y = -1.5, 0.1 from it: 0.11 deep; beyond its tail end, from the end.
  EXPECT_NEAR(c.depth(0, 1, Eigen::Vector3d(1.1, -1.5, 0)), 0.11, kRounding);
  EXPECT_NEAR(c.depth(0, 1, Eigen::Vector3d(1, -2.15, 0)), 0.06, kRounding);
  EXPECT_EQ(c.depth(0, 1, Eigen::Vector3d(3, 0, 0)), 0);  // outside every collider
  // Projected out along the normal (then back to the bone's length from its head, here far away).
  std::vector<Eigen::Vector3d> x = {{1, 100, 0}, {1.05, 0.5, 0}};
  c.project_out(0, &x);
  EXPECT_NEAR(c.depth(0, 1, x[1]), 0, 1e-6);
  EXPECT_NEAR((x[1] - x[0]).norm(), (Eigen::Vector3d(1.05, 0.5, 0) - x[0]).norm(), kRounding);
  // Inside, the penalty pushes along the outward normal.
  std::vector<Eigen::Vector3d> a;
  c.accelerations(0, {{1, 100, 0}, {1.05, 0.5, 0}}, {{0, 0, 0}, {0, 0, 0}}, &a);
  EXPECT_GT(a[1].x(), 0);
  EXPECT_NEAR(a[1].x(), c.collider_stiffness * 0.06, 1e-6 * c.collider_stiffness);
}

// The shapes as the PINN's collider rows take them: start and axis in world space, turned and moved with
// the collider's node (a sphere's axis zero). Fails when the offset or tail is not turned by the frame.
TEST(SpringBone, ShapesMoveWithTheirNodes) {
  SpringBoneChain c = straight(1, 0);
  c.frames.push_back(fixed_frame(Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ())), Eigen::Vector3d(1, 0, 0)));
  SpringBoneCollider sphere;
  sphere.offset = {0, 0.5, 0};
  SpringBoneCollider capsule;
  capsule.capsule = true;
  capsule.offset = {1, 0, 0};
  capsule.tail = {1, 2, 0};
  c.colliders = {sphere, capsule};
  std::vector<Eigen::Vector3d> start, axis;
  c.shapes(0, &start, &axis);
  ASSERT_EQ(start.size(), 2u);
  EXPECT_NEAR((start[0] - Eigen::Vector3d(0.5, 0, 0)).norm(), 0, kRounding);  // (0, 0.5, 0) turned to (-0.5, 0, 0)
  EXPECT_EQ(axis[0], Eigen::Vector3d::Zero());
  EXPECT_NEAR((start[1] - Eigen::Vector3d(1, 1, 0)).norm(), 0, kRounding);
  EXPECT_NEAR((axis[1] - Eigen::Vector3d(-2, 0, 0)).norm(), 0, kRounding);
}

// Following (VRM): a bone's tail never pulls its head, so a chain's upper nodes move the same whatever
// hangs below them.
TEST(SpringBone, AFollowingChainsLowerBonesDoNotMoveItsUpperOnes) {
  const auto run = [](int nodes) {
    ChainSpec spec;
    spec.rest.assign(static_cast<std::size_t>(nodes - 1), 0.1);
    spec.wave_speed = 30;
    spec.follow = true;
    spec.node_damping.assign(static_cast<std::size_t>(nodes), 20);
    auto bones = std::make_shared<SpringBoneChain>(straight(nodes - 1, 40));
    spec.external = [bones](double t, const ChainState& s, std::vector<Eigen::Vector3d>* a) { bones->accelerations(t, s.x, s.v, a); };
    ChainState st;
    for (int i = 0; i < nodes; ++i) st.x.push_back({0, -0.1 * i, 0}), st.v.push_back(Eigen::Vector3d::Zero());
    const TopMotion top = [](double t, Eigen::Vector3d* x, Eigen::Vector3d* v) {
      *x = {0.2 * std::sin(3 * t), 0, 0};
      *v = {0.6 * std::cos(3 * t), 0, 0};
    };
    return simulate_chain(spec, st, top, 0, {0.5, 1.0});
  };
  const auto two = run(3), three = run(4);
  for (std::size_t k = 0; k < two.size(); ++k)
    for (int i = 0; i < 3; ++i) EXPECT_EQ(two[k].x[static_cast<std::size_t>(i)], three[k].x[static_cast<std::size_t>(i)]) << k << " " << i;
  // The bones hold their lengths (critically damped stretch: no ringing down the chain).
  for (int s = 0; s < 3; ++s) EXPECT_NEAR((three[1].x[static_cast<std::size_t>(s + 1)] - three[1].x[static_cast<std::size_t>(s)]).norm(), 0.1, 0.002);
}

// Node scale, as three-vrm takes it: a collider's offset and a capsule's tail go through its node's world
// matrix, the radius does not scale; the rest direction goes through the parent's full matrix (a direction
// (1, -1, 0) under a y scale of 2 points along (1, -2, 0)), and a scaled bone's frame passes its scale on.
TEST(SpringBone, ScaleMovesOffsetsAndTurnsRestDirectionsNotRadii) {
  SpringBoneChain c = straight(2, 0);
  c.joints[0].colliders = {0};
  c.joints[0].axis = Eigen::Vector3d(1, -1, 0).normalized();
  c.joints[1].rest_scale = {1, 1, 3};
  c.joints[1].axis = Eigen::Vector3d(0, -1, 1).normalized();
  Eigen::Matrix4d scaled = Eigen::Matrix4d::Identity();
  scaled.diagonal().head<3>() = Eigen::Vector3d(2, 2, 2);
  scaled.topRightCorner<3, 1>() = Eigen::Vector3d(1, 0, 0);
  c.frames.push_back([scaled](double) { return scaled; });
  SpringBoneCollider capsule;
  capsule.capsule = true;
  capsule.offset = {0, 0.5, 0};
  capsule.tail = {0, 0.5, 1};
  capsule.radius = 0.2;
  c.colliders = {capsule};
  // The capsule runs from (1, 1, 0) to (1, 1, 2), radius 0.2.
  EXPECT_NEAR(c.depth(0, 1, Eigen::Vector3d(1, 1.1, 1.5)), 0.1, kRounding);
  EXPECT_NEAR(c.depth(0, 1, Eigen::Vector3d(1, 1, 2.15)), 0.05, kRounding);
  std::vector<Eigen::Vector3d> start, axis;
  c.shapes(0, &start, &axis);
  EXPECT_NEAR((start[0] - Eigen::Vector3d(1, 1, 0)).norm(), 0, kRounding);
  EXPECT_NEAR((axis[0] - Eigen::Vector3d(0, 0, 2)).norm(), 0, kRounding);

  Eigen::Matrix4d parent = Eigen::Matrix4d::Identity();
  parent(1, 1) = 2;
  c.top_parent = [parent](double) { return parent; };
  // Bone 0 where it rests; bone 1 anywhere: its rest direction is its axis through bone 0's frame (the
  // parent's y scale of 2) and its own z scale of 3: (0, -2, 3).
  const Eigen::Vector3d e0 = Eigen::Vector3d(1, -2, 0).normalized();
  const auto e = c.rest_directions(0, {Eigen::Vector3d::Zero(), 0.1 * e0, 0.1 * e0 + Eigen::Vector3d(0.1, 0, 0)});
  EXPECT_NEAR((e[0] - e0).norm(), 0, kRounding);
  EXPECT_NEAR((e[1] - Eigen::Vector3d(0, -2, 3).normalized()).norm(), 0, kRounding);
}

// The frames' chain of rest_directions() against the definition written with Eigen's own pieces (the rest
// frame's inverse, the shortest arc by Quaternion::FromTwoVectors), on bones with turned rest rotations and
// scales (one mirrored: det < 0), pointing anywhere, all but straight back along their rest direction
// (1 + cos 1e-9 and 1e-5, each side of where the arc leaves Rodrigues' formula), at rest and at a right
// angle. (Straight back the arc's axis is any normal, chosen by rounding: the test below.) Fails if the
// arc's sign or its nearly antiparallel case, the inverse's direction (a mirrored frame) or the frames'
// order is wrong.
TEST(SpringBone, RestDirectionsMatchTheFramesDefinition) {
  const auto reference = [](const SpringBoneChain& c, const std::vector<Eigen::Vector3d>& x) {
    Eigen::Matrix3d M = Eigen::Matrix3d(c.top_parent(0).topLeftCorner<3, 3>());
    std::vector<Eigen::Vector3d> e;
    for (std::size_t j = 0; j < c.joints.size(); ++j) {
      const SpringBoneJoint& J = c.joints[j];
      const Eigen::Matrix3d R = M * J.rest_local.toRotationMatrix(), rest = R * J.rest_scale.asDiagonal();
      e.push_back((rest * J.axis).normalized());
      const Eigen::Vector3d d = rest.inverse() * (x[j + 1] - x[j]);
      const Eigen::Matrix3d swing = d.norm() > 0 ? Eigen::Quaterniond::FromTwoVectors(J.axis, d).toRotationMatrix() : Eigen::Matrix3d::Identity();
      M = R * swing * J.rest_scale.asDiagonal();
    }
    return e;
  };
  SpringBoneChain c = straight(6, 1);
  for (std::size_t j = 0; j < c.joints.size(); ++j) {
    const double a = 0.3 + 0.7 * static_cast<double>(j);
    c.joints[j].rest_local = Eigen::Quaterniond(Eigen::AngleAxisd(a, Eigen::Vector3d(std::sin(a), 1, std::cos(2 * a)).normalized()));
    c.joints[j].rest_scale = Eigen::Vector3d(1 + 0.1 * static_cast<double>(j), 1, j == 2 ? -0.8 : 1.2);
    c.joints[j].axis = Eigen::Vector3d(0.2, -1, 0.1 * static_cast<double>(j)).normalized();
  }
  Eigen::Matrix4d parent = Eigen::Matrix4d::Identity();
  parent.topLeftCorner<3, 3>() = Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitX()).toRotationMatrix() * 1.5;
  c.top_parent = [parent](double) { return parent; };
  // Each bone's tail along d in its rest frame: d = rest_j * (its direction), built top down from the
  // reference's own frames so that the cases are taken where intended.
  const std::vector<std::function<Eigen::Vector3d(const Eigen::Vector3d&)>> in_rest = {
      [](const Eigen::Vector3d& axis) { return Eigen::Vector3d(axis + Eigen::Vector3d(0.3, 0.2, -0.4)); },  // anywhere
      [](const Eigen::Vector3d& axis) { return axis; },                                                   // at rest
      [](const Eigen::Vector3d& axis) { return Eigen::Vector3d(axis.cross(Eigen::Vector3d::UnitZ())); },  // a right angle
      [](const Eigen::Vector3d& axis) { return Eigen::Vector3d(-axis + 4.5e-3 * axis.unitOrthogonal()); },  // 1 + cos ~ 1e-5
      [](const Eigen::Vector3d& axis) { return Eigen::Vector3d(-axis + 4.5e-5 * axis.unitOrthogonal()); },  // 1 + cos ~ 1e-9
      [](const Eigen::Vector3d& axis) { return Eigen::Vector3d(axis + Eigen::Vector3d(0.1, 0, 0.2)); },
  };
  // Near straight back the arc turns the bones below it by rounding over (1 + cos), in either construction
  // and as each compiler contracts it: bone 4 sits below the 1e-5 arc, bone 5 below the 1e-9 one. Ten
  // times that bound.
  constexpr double kEps = std::numeric_limits<double>::epsilon();
  const double tolerance[] = {kRounding, kRounding, kRounding, kRounding, 10 * kEps / 1e-5, 10 * kEps / 1e-9};
  std::vector<Eigen::Vector3d> x = {Eigen::Vector3d(0.1, 0.2, 0.3)};
  Eigen::Matrix3d M = Eigen::Matrix3d(parent.topLeftCorner<3, 3>());
  for (std::size_t j = 0; j < c.joints.size(); ++j) {
    const SpringBoneJoint& J = c.joints[j];
    const Eigen::Matrix3d R = M * J.rest_local.toRotationMatrix(), rest = R * J.rest_scale.asDiagonal();
    const Eigen::Vector3d d = in_rest[j](J.axis);
    x.push_back(x.back() + 0.05 * rest * d);
    M = R * Eigen::Quaterniond::FromTwoVectors(J.axis, d).toRotationMatrix() * J.rest_scale.asDiagonal();
  }
  const std::vector<Eigen::Vector3d> e = c.rest_directions(0, x), want = reference(c, x);
  ASSERT_EQ(e.size(), want.size());
  for (std::size_t j = 0; j < e.size(); ++j) EXPECT_NEAR((e[j] - want[j]).norm(), 0, tolerance[j]) << j;
}

// A bone turned straight back along its rest direction: the shortest arc is a half turn about some normal
// of it, and whichever it is, the bone below rests along the turned bone.
TEST(SpringBone, RestDirectionsBelowABoneTurnedStraightBack) {
  const SpringBoneChain c = straight(2, 1);
  const std::vector<Eigen::Vector3d> e = c.rest_directions(0, {Eigen::Vector3d::Zero(), Eigen::Vector3d(0, 0.1, 0), Eigen::Vector3d(0, 0.2, 0)});
  EXPECT_NEAR((e[0] - Eigen::Vector3d(0, -1, 0)).norm(), 0, kRounding);
  EXPECT_NEAR((e[1] - Eigen::Vector3d(0, 1, 0)).norm(), 0, kRounding);
}

// A center that turns about z and moves in the xy plane, smoothly (its central differences are close).
Eigen::Matrix4d moving_center(double t) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = Eigen::AngleAxisd(0.8 * std::sin(3 * t), Eigen::Vector3d::UnitZ()).toRotationMatrix();
  m.topRightCorner<3, 1>() = Eigen::Vector3d(0.3 * std::sin(2 * t), 0.1 * t * t, 0);
  return m;
}

// With a center, a tail at rest in the center's space is carried by it: the center's terms less the drag
// the chain applies (-gamma v) are that point's acceleration (the frame's acceleration, centripetal
// included), whatever gamma.
TEST(SpringBone, CenterCarriesATailAtRestInItsSpace) {
  SpringBoneChain c = straight(1, 0);
  c.joints[0].damping = 7;
  c.center = moving_center;
  const Eigen::Vector3d y(0.1, -0.2, 0.05);
  const auto x = [&](double t) { return Eigen::Vector3d((moving_center(t) * y.homogeneous()).head<3>()); };
  const double t = 0.4, e = 1e-4;
  const Eigen::Vector3d v = (x(t + e) - x(t - e)) / (2 * e), truth = (x(t + e) - 2 * x(t) + x(t - e)) / (e * e);
  std::vector<Eigen::Vector3d> a;
  c.center_accelerations(t, {Eigen::Vector3d::Zero(), x(t)}, {Eigen::Vector3d::Zero(), v}, &a);
  EXPECT_EQ(a[0], Eigen::Vector3d::Zero());
  EXPECT_LT((a[1] - 7 * v - truth).norm(), 1e-3 * truth.norm()) << a[1].transpose() << " vs " << (truth + 7 * v).transpose();
  // accelerations() includes them.
  std::vector<Eigen::Vector3d> all;
  c.accelerations(t, {Eigen::Vector3d::Zero(), x(t)}, {Eigen::Vector3d::Zero(), v}, &all);
  EXPECT_NEAR((all[1] - a[1]).norm(), 0, kRounding);
}

// A center that moves uniformly through a clip and holds its end pose outside it (as glTF does) gave
// the chain an acceleration kick of |v| / kCenterStep at the clip's ends, where the central differences
// reach past them; continued at its end velocities it gives the mid-clip value there too.
TEST(SpringBone, RegressionCenterHeldPastTheClipKickedTheChainAtItsEnds) {
  const double t0 = 0.5, t1 = 2, e = 1e-6;
  const Eigen::Vector3d velocity(0.6, -0.2, 0.3), y(0.1, -0.2, 0.05);
  const NodeTransform held = [&](double t) -> Eigen::Matrix4d {
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    m.topRightCorner<3, 1>() = std::clamp(t, t0, t1) * velocity;
    return m;
  };
  SpringBoneChain c = straight(1, 0);
  c.joints[0].damping = 3;
  // A tail at rest in the center's space: carried at the center's velocity, so only the drag term acts.
  const auto at = [&](double t) {
    const Eigen::Vector3d x = (held(t) * y.homogeneous()).head<3>();
    std::vector<Eigen::Vector3d> a;
    c.center_accelerations(t, {Eigen::Vector3d::Zero(), x}, {Eigen::Vector3d::Zero(), velocity}, &a);
    return Eigen::Vector3d(a[1]);
  };
  c.center = continued_past_ends(held, t0, t1, e);
  const Eigen::Vector3d mid = at(1);
  EXPECT_LT((mid - 3 * velocity).norm(), 1e-9);
  EXPECT_LT((at(t0) - mid).norm(), 1e-6) << at(t0).transpose();
  EXPECT_LT((at(t1) - mid).norm(), 1e-6) << at(t1).transpose();
  // The held pose alone: the kick this guards against.
  c.center = held;
  EXPECT_GT((at(t0) - mid).norm(), 0.5 * velocity.norm() / kCenterStep);
  EXPECT_GT((at(t1) - mid).norm(), 0.5 * velocity.norm() / kCenterStep);
}

// The runtime's step (three-vrm's: tails kept in the center's space, verlet there, stiffness and the length
// constraint in world space), with its per-frame drag and pull rescaled so that every rate is the same
// physics (drag 1 - (1 - d)^(f0 / f), pull (s e + p g) d_f / d), converges to the continuous model as the
// frame rate f rises: the error shrinks with the step.
TEST(SpringBone, CenterChainConvergesToTheRuntimeStep) {
  const double f0 = 60, d = 0.4, s = 1, p = 0.5, l = 0.1, T = 1.5;
  const double gamma = -f0 * std::log1p(-d), gain = gamma / d;
  const Eigen::Vector3d g(0, -1, 0);
  auto bones = std::make_shared<SpringBoneChain>(straight(1, s * gain));
  bones->joints[0].damping = gamma;
  bones->joints[0].gravity = p * gain * g;
  bones->center = moving_center;
  bones->top_parent = [](double t, Eigen::Quaterniond* q, Eigen::Vector3d* o) {
    const Eigen::Matrix4d m = moving_center(t);
    *q = Eigen::Quaterniond(Eigen::Matrix3d(m.topLeftCorner<3, 3>()));
    *o = m.topRightCorner<3, 1>();
  };
  const TopMotion top = [](double t, Eigen::Vector3d* x, Eigen::Vector3d* v) {
    *x = moving_center(t).topRightCorner<3, 1>();
    *v = (moving_center(t + 1e-6).topRightCorner<3, 1>() - moving_center(t - 1e-6).topRightCorner<3, 1>()) / 2e-6;
  };
  // The tail starts at rest in the center's space, 0.8 rad off its rest direction (-y in the center's frame).
  const Eigen::Vector3d y0 = l * Eigen::Vector3d(std::sin(0.8), -std::cos(0.8), 0);
  const auto carried = [&](double t) { return Eigen::Vector3d((moving_center(t) * y0.homogeneous()).head<3>()); };
  ChainSpec spec;
  spec.rest = {l};
  spec.follow = true;
  spec.gravity.setZero();
  spec.node_damping = {gamma, gamma};
  spec.wave_speed = std::sqrt((s + p) * gain * l / 1e-6);  // stretch ~1e-6 of the bone: below the steps' error
  spec.external = [bones](double t, const ChainState& st, std::vector<Eigen::Vector3d>* a) { bones->accelerations(t, st.x, st.v, a); };
  ChainState st;
  st.x = {Eigen::Vector3d::Zero(), y0};
  st.v = {Eigen::Vector3d::Zero(), (carried(1e-6) - carried(-1e-6)) / 2e-6};
  top(0, &st.x[0], &st.v[0]);
  const Eigen::Vector3d continuous = simulate_chain(spec, st, top, 0, {T})[0].x[1];

  const auto runtime = [&](double f) {
    const double dt = 1 / f, df = 1 - std::pow(1 - d, f0 / f);
    Eigen::Vector3d cur = y0, prev = y0;  // center space
    const int frames = static_cast<int>(std::lround(T * f));
    Eigen::Vector3d world;
    for (int k = 1; k <= frames; ++k) {
      const Eigen::Matrix4d C = moving_center(k * dt);
      const Eigen::Vector3d head = C.topRightCorner<3, 1>(), e = C.topLeftCorner<3, 3>() * Eigen::Vector3d(0, -1, 0);
      world = (C * (cur + (1 - df) * (cur - prev)).homogeneous()).head<3>() + dt * (s * e + p * g) * df / d;
      world = head + (world - head).normalized() * l;
      prev = cur;
      cur = (C.inverse() * world.homogeneous()).head<3>();
    }
    return world;
  };
  const double e60 = (runtime(60) - continuous).norm(), e240 = (runtime(240) - continuous).norm(), e960 = (runtime(960) - continuous).norm();
  std::printf("  observed: tail from the continuous model at 60 / 240 / 960 frames/s: %.3g / %.3g / %.3g m; from where the center "
              "carries its start: %.3g m\n",
              e60, e240, e960, (carried(T) - continuous).norm());
  EXPECT_LT(e240, e60 / 2);
  EXPECT_LT(e960, e240 / 2);
  EXPECT_LT(e960, 0.01 * l);
}

}  // namespace
}  // namespace pinnbake::physics
