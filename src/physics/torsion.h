// The rotational (torsional) spring's kinematics: a node's rotation relative to its anchor orientation
// written as a rotation vector theta in R^3, q(t) = q_anchor * exp(theta(t)/2), where exp(v) of a pure
// quaternion v is (sin|v| v/|v|, cos|v|) and theta = angle * axis.
//
// Physics (the Model). The torsional spring I theta'' + c theta' + kappa theta = 0 with omega^2 = kappa/I
// learned is, in the unit problem, exactly the translation spring (physics/spring.h) with zero rest length,
// no gravity and its anchor at theta = 0: physics::Spring on the rotation vector is the rotational
// spring's Model, so the residual, its exact derivatives and adjoints are written once.
// Linearisation (a model choice, documented): the exact rigid-body equation for an isotropic inertia I and
// the potential kappa |theta|^2 / 2 is  I d/dt(J(theta) theta') + c J(theta) theta' + kappa theta = 0  with
// J the Jacobian of the exponential map (body angular velocity w = J theta'). The model replaces w by
// theta'. That is exact whenever theta keeps one axis (a single-axis torsional oscillator, at any angle:
// then J theta' = theta'); for motion about changing axes it is a small-angle model: a conical motion
// drifts from the exact SO(3) one by ~(amplitude / 9 degrees)^2 % of the amplitude per period up to 30
// degrees and by about the amplitude at 90 (tests/physics/torsion_test.cpp measures it).
//
// Quaternions are Eigen's (w, x, y, z internally; glTF stores x, y, z, w: see to_xyzw/from_xyzw).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <vector>

namespace pinnbake::physics {

// exp(theta / 2) as a unit quaternion: the rotation by |theta| about theta / |theta|.
Eigen::Quaterniond rotation_exp(const Eigen::Vector3d& theta);
// d exp(theta/2) / d theta, rows x, y, z, w (4 x 3), exact also at theta = 0.
Eigen::Matrix<double, 4, 3> rotation_exp_jacobian(const Eigen::Vector3d& theta);
// The rotation vector of a unit quaternion with angle in [0, pi] (the sign of q does not matter).
Eigen::Vector3d rotation_log(const Eigen::Quaterniond& q);

// The rotation vectors of rotations relative to `anchor`: anchor^-1 q_k = exp(theta_k / 2) up to the sign
// of q_k, each theta_k the one of its equivalents theta + 2 pi m axis (m integer: q and -q, and whole
// turns) closest to theta_{k-1}, so neither a sign flip between keys nor a turn past 180 degrees appears
// as a spin. flips (if non-null) gets per key the sign s_k with anchor * exp(theta_k/2) = s_k q_k, which
// tangents of q_k need too.
std::vector<Eigen::Vector3d> rotation_vectors(const Eigen::Quaterniond& anchor,
                                              const std::vector<Eigen::Quaterniond>& rotations,
                                              std::vector<double>* signs = nullptr);

// theta' from a quaternion rate dq/dt at q = anchor * exp(theta/2) (dq as x, y, z, w): the least-squares
// solution of J(theta) theta' = anchor^-1 dq (the part of dq off the unit sphere, which playback
// normalises away, is dropped).
Eigen::Vector3d rotation_vector_rate(const Eigen::Quaterniond& anchor, const Eigen::Vector3d& theta,
                                     const Eigen::Vector4d& dq_xyzw);

// The angle in [0, pi] between two rotations (0 for q and -q).
double rotation_angle(const Eigen::Quaterniond& a, const Eigen::Quaterniond& b);

Eigen::Vector4d to_xyzw(const Eigen::Quaterniond& q);
Eigen::Quaterniond from_xyzw(const double* xyzw);

}  // namespace pinnbake::physics
