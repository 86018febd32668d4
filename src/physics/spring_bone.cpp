#include "physics/spring_bone.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>

namespace pinnbake::physics {

namespace {

using Frame = Eigen::Matrix4d;

// 1 + cos of the arc below which swing() leaves Rodrigues' formula (its 1 / (1 + c) loses the digits) for
// Eigen's construction of an arc about a normal of the start.
constexpr double kAntiparallel = 1e-6;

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

void frames_at(const SpringBoneChain& chain, double t, std::vector<Frame>* out) {
  out->resize(chain.frames.size());
  for (std::size_t k = 0; k < out->size(); ++k) (*out)[k] = chain.frames[k](t);
}

std::vector<Frame> frames_at(const SpringBoneChain& chain, double t) {
  std::vector<Frame> out;
  frames_at(chain, t, &out);
  return out;
}

// A vector along A^-1 b (a positive multiple of it; zero where b is): the rows of A^-1 are the cross
// products of A's columns over det A, and only the direction is wanted.
Eigen::Vector3d along(const Eigen::Matrix3d& A, const Eigen::Vector3d& b) {
  const Eigen::Vector3d c12 = A.col(1).cross(A.col(2)), c20 = A.col(2).cross(A.col(0)), c01 = A.col(0).cross(A.col(1));
  const Eigen::Vector3d d(c12.dot(b), c20.dot(b), c01.dot(b));
  return A.col(0).dot(c12) < 0 ? Eigen::Vector3d(-d) : d;
}

// The rotation of the shortest arc from unit a to the direction of d (Rodrigues' formula with the cross
// product v = a x d^ and cosine c: c I + [v]x + v v^T / (1 + c)); identity for d = 0, and Eigen's
// construction where d points back along a and the arc's axis is any normal of a.
Eigen::Matrix3d swing(const Eigen::Vector3d& a, const Eigen::Vector3d& d) {
  const double n = d.norm();
  if (!(n > 0)) return Eigen::Matrix3d::Identity();
  const Eigen::Vector3d b = d / n, v = a.cross(b);
  const double c = a.dot(b);
  if (c < -1 + kAntiparallel) return Eigen::Quaterniond::FromTwoVectors(a, d).toRotationMatrix();
  Eigen::Matrix3d R = (v / (1 + c)) * v.transpose();
  R.diagonal().array() += c;
  R(0, 1) -= v.z(), R(1, 0) += v.z();
  R(0, 2) += v.y(), R(2, 0) -= v.y();
  R(1, 2) -= v.x(), R(2, 1) += v.x();
  return R;
}

}  // namespace

std::vector<Eigen::Vector3d> SpringBoneChain::rest_directions(double t, const std::vector<Eigen::Vector3d>& x) const {
  std::vector<Eigen::Vector3d> e;
  rest_directions(t, x, &e);
  return e;
}

void SpringBoneChain::rest_directions(double t, const std::vector<Eigen::Vector3d>& x, std::vector<Eigen::Vector3d>* e) const {
  Eigen::Matrix3d M = top_parent ? Eigen::Matrix3d(top_parent(t).topLeftCorner<3, 3>()) : Eigen::Matrix3d::Identity();
  e->resize(joints.size());
  for (std::size_t j = 0; j < joints.size(); ++j) {
    const SpringBoneJoint& J = joints[j];
    const Eigen::Matrix3d R = M * J.rest_local.toRotationMatrix(), rest = R * J.rest_scale.asDiagonal();
    (*e)[j] = (rest * J.axis).normalized();
    if (j + 1 == joints.size()) break;  // the last bone's frame turns no bone below it
    // The bone's frame as the runtime turns it: its rest rotation, then the shortest arc (in its rest
    // frame) from its rest direction to where it points, then its scale.
    M = R * swing(J.axis, along(rest, x[j + 1] - x[j])) * J.rest_scale.asDiagonal();
  }
}

void SpringBoneChain::accelerations(double t, const std::vector<Eigen::Vector3d>& x, const std::vector<Eigen::Vector3d>& v,
                                    std::vector<Eigen::Vector3d>* a) const {
  a->assign(x.size(), Eigen::Vector3d::Zero());
  // Called at every stage of the integrator's steps: kept buffers, not fresh vectors per call.
  thread_local std::vector<Eigen::Vector3d> e;
  rest_directions(t, x, &e);
  thread_local std::vector<Frame> f;
  if (!colliders.empty()) frames_at(*this, t, &f);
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
