// Shared by the rope fit tests: the rope acceptance chain, and a chain keyed past a collider.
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
