#include "fit/rotation_fit.h"

#include <cmath>
#include <string>

#include "core/error.h"
#include "physics/torsion.h"

namespace pinnbake::fit {

Problem rotation_vector_problem(const RotationProblem& p) {
  std::vector<Eigen::Quaterniond> q;
  for (std::size_t i = 0; i < p.keys.size(); ++i) {
    const RotationKey& k = p.keys[i];
    const double n = k.rotation.coeffs().norm();
    if (!(n > 0) || !std::isfinite(n) || (k.rate && !k.rate->allFinite()))
      fail(Exit::bad_input, "fit: rotation key " + std::to_string(i) + ": non-finite or zero quaternion");
    q.push_back(k.rotation);
  }
  if (!p.anchor.coeffs().allFinite() || !(p.anchor.coeffs().norm() > 0))
    fail(Exit::bad_input, "fit: non-finite or zero anchor quaternion");
  const Eigen::Quaterniond anchor = p.anchor.normalized();
  std::vector<double> signs;
  const std::vector<Eigen::Vector3d> theta = physics::rotation_vectors(anchor, q, &signs);
  Problem out;
  out.start = p.start;
  out.end = p.end;
  for (std::size_t i = 0; i < p.keys.size(); ++i) {
    Key k;
    k.time = p.keys[i].time;
    k.position = theta[i];
    if (p.keys[i].rate) {
      // The tangent of the normalised key: playback normalises the interpolated quaternion.
      const double n = q[i].coeffs().norm();
      const Eigen::Vector4d u = physics::to_xyzw(q[i]) / n;
      const Eigen::Vector4d r = *p.keys[i].rate / n;
      k.velocity = physics::rotation_vector_rate(anchor, theta[i], signs[i] * (r - u * u.dot(r)));
    }
    out.keys.push_back(k);
  }
  return out;
}

RotationCurve::RotationCurve(std::shared_ptr<const Curve> theta, const Eigen::Quaterniond& anchor)
    : theta_(std::move(theta)), anchor_(anchor.normalized()) {}

void RotationCurve::rotation_vectors(const std::vector<double>& times, std::vector<Eigen::Vector3d>* theta,
                                     std::vector<Eigen::Vector3d>* rate) const {
  theta_->evaluate(times, theta, rate);
}

void RotationCurve::evaluate(const std::vector<double>& times, std::vector<Eigen::Quaterniond>* rotations,
                             std::vector<Eigen::Vector4d>* rates) const {
  std::vector<Eigen::Vector3d> theta, dtheta;
  theta_->evaluate(times, &theta, rates ? &dtheta : nullptr);
  rotations->resize(times.size());
  if (rates) rates->resize(times.size());
  for (std::size_t i = 0; i < times.size(); ++i) {
    (*rotations)[i] = (anchor_ * physics::rotation_exp(theta[i])).normalized();
    if (!rates) continue;
    const Eigen::Vector4d de = physics::rotation_exp_jacobian(theta[i]) * dtheta[i];
    (*rates)[i] = physics::to_xyzw(anchor_ * Eigen::Quaterniond(de[3], de[0], de[1], de[2]));
  }
}

FitSettings theta_settings(const FitSettings& s) {
  FitSettings t = s;
  t.mass = s.torsion.inertia;
  t.stiffness = s.torsion.stiffness;
  t.damping = s.torsion.damping;
  t.gravity = {0, 0, 0};
  t.anchor_mode = s.torsion.learn_anchor ? AnchorMode::learned : AnchorMode::point;
  t.anchor = {0, 0, 0};
  t.rest_length = 0;
  return t;
}

namespace {

// The spring's parameters renamed into the rotational ones (the spring on theta has them in rad units);
// a learned anchor point theta_a as the orientation anchor exp(theta_a / 2).
std::vector<Parameter> rotational_parameters(const FitReport& spring, const Eigen::Quaterniond& anchor) {
  const Parameter* a = spring.parameter("anchor");
  const bool learned = a && a->learned && a->value.size() == 3;
  const Eigen::Quaterniond q =
      learned ? (anchor * physics::rotation_exp(Eigen::Vector3d(a->value[0], a->value[1], a->value[2]))).normalized() : anchor;
  auto take = [&](const char* name, const char* as, const char* symbol, const char* unit) {
    const Parameter* p = spring.parameter(name);
    return Parameter{as, symbol, unit, p ? p->value : std::vector<double>{NAN}, p && p->learned, p ? p->source : "given", p ? p->why : ""};
  };
  return {
      take("omega", "omega", "omega", "rad/s"),
      take("stiffness", "torsion_stiffness", "kappa", "N m/rad"),
      take("mass", "inertia", "I", "kg m^2"),
      take("damping", "damping", "c", "N m s/rad"),
      {"anchor", "q_anchor", "xyzw", {q.x(), q.y(), q.z(), q.w()}, learned, a ? a->source : "given", a ? a->why : ""},
  };
}

}  // namespace

RotationFit fit_rotation(const RotationProblem& problem, const FitSettings& settings) {
  const TorsionSettings& ts = settings.torsion;
  if (!(ts.inertia > 0) || !std::isfinite(ts.inertia)) fail(Exit::usage, "fit settings: inertia must be > 0");
  if (ts.stiffness && !(*ts.stiffness > 0 && std::isfinite(*ts.stiffness)))
    fail(Exit::usage, "fit settings: torsion stiffness must be > 0");
  if (!(ts.damping >= 0) || !std::isfinite(ts.damping)) fail(Exit::usage, "fit settings: torsion damping must be >= 0");
  const Problem theta = rotation_vector_problem(problem);
  Fit f = fit_spring(theta, theta_settings(settings));
  RotationFit out;
  out.report = std::move(f.report);
  out.report.model = "torsion";
  const Eigen::Quaterniond anchor = problem.anchor.normalized();
  out.report.parameters = rotational_parameters(out.report, anchor);
  if (!f.curve) return out;
  out.curve = std::make_shared<RotationCurve>(std::move(f.curve), anchor);

  // Key misses as rotation angles (the spring measured them on theta).
  std::vector<double> times;
  for (const RotationKey& k : problem.keys) times.push_back(k.time);
  std::vector<Eigen::Quaterniond> q;
  out.curve->evaluate(times, &q);
  double sum = 0;
  out.report.max_key_miss = 0;
  for (std::size_t k = 0; k < times.size(); ++k) {
    const double m = physics::rotation_angle(q[k], problem.keys[k].rotation);
    out.report.max_key_miss = std::max(out.report.max_key_miss, m);
    sum += m * m;
  }
  out.report.rms_key_miss = std::sqrt(sum / static_cast<double>(times.size()));
  return out;
}

}  // namespace pinnbake::fit
