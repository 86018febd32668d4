// Shared by the rope fit tests (and bench/fit_bench.cpp): the rope acceptance chain, a VRM hair on a turning
// head, and a chain keyed past a collider.
#pragma once

#include <Eigen/Core>
#include <cmath>

#include <algorithm>
#include <memory>
#include <vector>

#include "fit/rope_fit.h"
#include "physics/spring_bone.h"

namespace pinnbake::fit::test {

constexpr int kNodes = 8;
constexpr double kSegment = 0.25, kLength = kSegment * (kNodes - 1);

// 8 nodes hanging straight along -y from (0, 2, 0), the top swinging sideways x = A (1 - cos(pi t)) over
// 2 s (starting at rest), every node starting at rest.
inline RopeProblem test_chain(double amplitude = 0.25) {
  RopeProblem p;
  p.rest.assign(kNodes - 1, kSegment);
  for (int i = 0; i < kNodes; ++i) {
    p.start.x.push_back(Eigen::Vector3d(0, 2 - kSegment * i, 0));
    p.start.v.push_back(Eigen::Vector3d::Zero());
  }
  p.top = [amplitude](double t, Eigen::Vector3d* x, Eigen::Vector3d* v) {
    *x = Eigen::Vector3d(amplitude * (1 - std::cos(M_PI * t)), 2, 0);
    *v = Eigen::Vector3d(amplitude * M_PI * std::sin(M_PI * t), 0, 0);
  };
  p.start_time = 0;
  p.end_time = 2;
  return p;
}

// A VRM hair as bake/vrm.h maps one: 3 bones 6 cm long from a head at (0, 1.5, 0) turning +-40 degrees about
// +y (sin^3(pi t) over 2 s, then still) until end_time; stiffness 1, gravityPower 0.5, dragForce 0.4 into
// *s. spring_bones: a following chain with the spring-bone forces (physics/spring_bone.h) and the wave
// speed that holds its bones; else the plain inextensible rope with the same damping and gravity.
inline RopeProblem turning_hair(double end_time, bool spring_bones, RopeSettings* s) {
  const double l = 0.06, drag = 0.4, gamma = -60 * std::log1p(-drag), gain = gamma / drag;
  const Eigen::Vector3d head(0, 1.5, 0), root(0, 0.06, -0.13);  // the root in the head's frame
  const auto turn = [](double t) { return t >= 2 ? 0.0 : 40 * M_PI / 180 * std::pow(std::sin(M_PI * t), 3); };
  RopeProblem p;
  p.rest.assign(3, l);
  for (int i = 0; i < 4; ++i) {
    p.start.x.push_back(head + root + Eigen::Vector3d(0, -l * i, 0));
    p.start.v.push_back(Eigen::Vector3d::Zero());
  }
  const auto at = [=](double t) { return Eigen::Vector3d(head + Eigen::AngleAxisd(turn(t), Eigen::Vector3d::UnitY()) * root); };
  p.top = [at](double t, Eigen::Vector3d* x, Eigen::Vector3d* v) {
    *x = at(t);
    *v = (at(t + 1e-6) - at(t - 1e-6)) / 2e-6;
  };
  p.end_time = end_time;
  s->damping = gamma;
  s->gravity = {0, -0.5 * gain, 0};
  if (!spring_bones) {
    s->inextensible = true;
    return p;
  }
  auto bones = std::make_shared<physics::SpringBoneChain>();
  for (int j = 0; j < 3; ++j) {
    physics::SpringBoneJoint b;
    b.stiffness = gain;
    b.damping = gamma;
    bones->joints.push_back(b);
  }
  bones->top_parent = [turn, head](double t, Eigen::Quaterniond* r, Eigen::Vector3d* o) {
    *r = Eigen::Quaterniond(Eigen::AngleAxisd(turn(t), Eigen::Vector3d::UnitY()));
    *o = head;
  };
  p.external = [bones](double t, const physics::ChainState& st, std::vector<Eigen::Vector3d>* a) { bones->accelerations(t, st.x, st.v, a); };
  s->follow = true;
  s->node_damping.assign(4, gamma);
  s->wave_speed = std::sqrt(1.5 * gain * l / 1e-3);
  return p;
}

// A 3-node rope hanging from a fixed top, its bottom keyed up and to the side at 0.5 s (so the windows
// train: no integrator under them), and a sphere on the way there that the chain at rest (the integrator's,
// which does not know the key) never touches: only the PINN's penetration term keeps the trained chain out.
inline RopeProblem keyed_past_a_sphere(std::shared_ptr<physics::SpringBoneChain>* bones) {
  RopeProblem p;
  p.rest = {0.25, 0.25};
  for (int i = 0; i < 3; ++i) p.start.x.push_back(Eigen::Vector3d(0, -0.25 * i, 0)), p.start.v.push_back(Eigen::Vector3d::Zero());
  p.top = [](double, Eigen::Vector3d* x, Eigen::Vector3d* v) { x->setZero(), v->setZero(); };
  p.start_time = 0;
  p.end_time = 1;
  p.keys = {{2, 0.5, Eigen::Vector3d(0.3, -0.3, 0)}};
  auto b = std::make_shared<physics::SpringBoneChain>();
  b->joints.resize(2);
  b->frames.push_back([](double, Eigen::Quaterniond* r, Eigen::Vector3d* o) { r->setIdentity(), o->setZero(); });
  physics::SpringBoneCollider sphere;
  sphere.offset = Eigen::Vector3d(0.15, -0.45, 0);
  sphere.radius = 0.06;
  b->colliders = {sphere};
  for (auto& j : b->joints) j.colliders = {0};
  p.external = [b](double t, const physics::ChainState& st, std::vector<Eigen::Vector3d>* a) { b->accelerations(t, st.x, st.v, a); };
  p.colliders = b;
  *bones = b;
  return p;
}

// The deepest entry of a fitted chain's nodes into the colliders over the clip (240 frames).
inline double deepest(const RopeFit& fit, const RopeProblem& p, const physics::SpringBoneChain& bones) {
  std::vector<double> times;
  for (int j = 0; j <= 240; ++j) times.push_back(p.start_time + (p.end_time - p.start_time) * j / 240);
  std::vector<std::vector<Eigen::Vector3d>> pos;
  fit.curve->evaluate(times, &pos);
  double d = 0;
  for (std::size_t j = 0; j < times.size(); ++j)
    for (int i = 1; i < static_cast<int>(pos[j].size()); ++i) d = std::max(d, bones.depth(times[j], i, pos[j][static_cast<std::size_t>(i)]));
  return d;
}

}  // namespace pinnbake::fit::test
