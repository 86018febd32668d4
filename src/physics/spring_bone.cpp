#include "physics/spring_bone.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>

namespace pinnbake::physics {

namespace {

using Frame = Eigen::Matrix4d;

Eigen::Vector3d apply(const Frame& f, const Eigen::Vector3d& p) { return (f * p.homogeneous()).head<3>(); }

// The vector from a collider's shape (its centre, or the nearest point of the capsule's segment) to x.
Eigen::Vector3d from_shape(const SpringBoneCollider& c, const Frame& f, const Eigen::Vector3d& x) {
  const Eigen::Vector3d head = apply(f, c.offset);
  if (!c.capsule) return x - head;
  const Eigen::Vector3d axis = apply(f, c.tail) - head;
  const double L2 = axis.squaredNorm();
  const double s = L2 > 0 ? std::clamp(axis.dot(x - head) / L2, 0.0, 1.0) : 0.0;
  return x - (head + s * axis);
}

std::vector<Frame> frames_at(const SpringBoneChain& chain, double t) {
  std::vector<Frame> out(chain.frames.size());
  for (std::size_t k = 0; k < out.size(); ++k) out[k] = chain.frames[k](t);
  return out;
}

}  // namespace

std::vector<Eigen::Vector3d> SpringBoneChain::rest_directions(double t, const std::vector<Eigen::Vector3d>& x) const {
  Eigen::Matrix3d M = top_parent ? Eigen::Matrix3d(top_parent(t).topLeftCorner<3, 3>()) : Eigen::Matrix3d::Identity();
  std::vector<Eigen::Vector3d> e;
  for (std::size_t j = 0; j < joints.size(); ++j) {
    const SpringBoneJoint& J = joints[j];
    const Eigen::Matrix3d R = M * J.rest_local.toRotationMatrix(), rest = R * J.rest_scale.asDiagonal();
    e.push_back((rest * J.axis).normalized());
    // The bone's frame as the runtime turns it: its rest rotation, then the shortest arc (in its rest
    // frame) from its rest direction to where it points, then its scale.
    const Eigen::Vector3d d = rest.inverse() * (x[j + 1] - x[j]);
    const Eigen::Matrix3d swing = d.norm() > 0 ? Eigen::Quaterniond::FromTwoVectors(J.axis, d).toRotationMatrix() : Eigen::Matrix3d::Identity();
    M = R * swing * J.rest_scale.asDiagonal();
  }
  return e;
}

void SpringBoneChain::accelerations(double t, const std::vector<Eigen::Vector3d>& x, const std::vector<Eigen::Vector3d>& v,
                                    std::vector<Eigen::Vector3d>* a) const {
  a->assign(x.size(), Eigen::Vector3d::Zero());
  const std::vector<Eigen::Vector3d> e = rest_directions(t, x);
  const std::vector<Frame> f = colliders.empty() ? std::vector<Frame>{} : frames_at(*this, t);
  const double k = collider_stiffness, c = 2 * std::sqrt(collider_stiffness);
  if (center) center_accelerations(t, x, v, a);
  for (std::size_t j = 0; j < joints.size(); ++j) {
    const SpringBoneJoint& J = joints[j];
    Eigen::Vector3d& aj = (*a)[j + 1];
    aj += J.stiffness * e[j] + J.gravity;
    for (int ci : J.colliders) {
      const SpringBoneCollider& col = colliders[static_cast<std::size_t>(ci)];
      const Eigen::Vector3d d = from_shape(col, f[static_cast<std::size_t>(col.frame)], x[j + 1]);
      const double len = d.norm(), depth = col.radius + J.hit_radius - len;
      if (depth <= 0 || len == 0) continue;
      const Eigen::Vector3d n = d / len;
      aj += (k * depth - c * std::min(0.0, v[j + 1].dot(n))) * n;
    }
  }
}

NodeTransform continued_past_ends(NodeTransform c, double t0, double t1, double step) {
  return [c = std::move(c), t0, t1, step](double t) -> Eigen::Matrix4d {
    const double s = std::clamp(t, t0, t1), e = t < t0 ? step : -step;
    const Eigen::Matrix4d m = c(s);
    return t == s ? m : Eigen::Matrix4d(m + (t - s) / e * (c(s + e) - m));
  };
}

void SpringBoneChain::center_accelerations(double t, const std::vector<Eigen::Vector3d>& x, const std::vector<Eigen::Vector3d>& v,
                                           std::vector<Eigen::Vector3d>* a) const {
  a->assign(x.size(), Eigen::Vector3d::Zero());
  if (!center) return;
  const double h = kCenterStep;
  const Eigen::Matrix4d before = center(t - h), now = center(t), after = center(t + h);
  const Eigen::Matrix4d rate = (after - before) / (2 * h), accel = (after - 2 * now + before) / (h * h);
  const Eigen::Matrix4d inverse = now.inverse();
  const Eigen::Matrix3d coriolis = 2 * rate.topLeftCorner<3, 3>() * inverse.topLeftCorner<3, 3>();
  for (std::size_t j = 0; j < joints.size() && j + 1 < x.size(); ++j) {
    const Eigen::Vector4d y = inverse * x[j + 1].homogeneous();
    const Eigen::Vector3d carried = (rate * y).head<3>(), relative = v[j + 1] - carried;
    (*a)[j + 1] = joints[j].damping * carried + (accel * y).head<3>() + coriolis * relative;
  }
}

double SpringBoneChain::depth(double t, int node, const Eigen::Vector3d& x) const {
  if (node < 1 || node > static_cast<int>(joints.size())) return 0;
  const SpringBoneJoint& J = joints[static_cast<std::size_t>(node - 1)];
  if (J.colliders.empty()) return 0;
  const std::vector<Frame> f = frames_at(*this, t);
  double deepest = 0;
  for (int ci : J.colliders) {
    const SpringBoneCollider& col = colliders[static_cast<std::size_t>(ci)];
    deepest = std::max(deepest, col.radius + J.hit_radius - from_shape(col, f[static_cast<std::size_t>(col.frame)], x).norm());
  }
  return deepest;
}

double SpringBoneChain::project_out(double t, std::vector<Eigen::Vector3d>* x) const {
  if (colliders.empty()) return 0;
  const std::vector<Frame> f = frames_at(*this, t);
  double moved = 0;
  for (std::size_t j = 0; j < joints.size() && j + 1 < x->size(); ++j) {
    Eigen::Vector3d& tail = (*x)[j + 1];
    const Eigen::Vector3d head = (*x)[j], before = tail;
    const double length = (tail - head).norm();
    for (int ci : joints[j].colliders) {
      const SpringBoneCollider& col = colliders[static_cast<std::size_t>(ci)];
      const Eigen::Vector3d d = from_shape(col, f[static_cast<std::size_t>(col.frame)], tail);
      const double len = d.norm(), depth = col.radius + joints[j].hit_radius - len;
      if (depth <= 0 || len == 0) continue;
      tail += depth * d / len;
      if ((tail - head).norm() > 0) tail = head + (tail - head).normalized() * length;
    }
    moved = std::max(moved, (tail - before).norm());
  }
  return moved;
}

void SpringBoneChain::shapes(double t, std::vector<Eigen::Vector3d>* start, std::vector<Eigen::Vector3d>* axis) const {
  const std::vector<Frame> f = frames_at(*this, t);
  start->clear();
  axis->clear();
  for (const SpringBoneCollider& c : colliders) {
    const Frame& fr = f[static_cast<std::size_t>(c.frame)];
    start->push_back(apply(fr, c.offset));
    axis->push_back(c.capsule ? Eigen::Vector3d(fr.topLeftCorner<3, 3>() * (c.tail - c.offset)) : Eigen::Vector3d::Zero());
  }
}

}  // namespace pinnbake::physics
