#include "bake/model.h"

#include <cmath>

#include "bake/problem.h"
#include "core/error.h"
#include "fit/rotation_fit.h"
#include "fit/spring_fit.h"
#include "gltf/evaluate.h"
#include "gltf/scene.h"
#include "physics/torsion.h"

namespace pinnbake::bake {

const char* to_string(NodeStatus s) {
  switch (s) {
    case NodeStatus::ok: return "ok";
    case NodeStatus::missed_keys: return "missed-keys";
    case NodeStatus::fell_back: return "fell-back";
  }
  return "?";
}

namespace {

// Step of the central difference that gives an original curve's rate (its glTF evaluation has no
// derivative), relative to the clip length: well above double round-off, far below any key spacing.
constexpr double kRateStep = 1e-7;

class OriginalCurve final : public TrackModel {
 public:
  explicit OriginalCurve(gltf::Track t) : track_(std::move(t)) {}
  int components() const override { return track_.components; }
  void evaluate(const std::vector<double>& times, std::vector<double>* values, std::vector<double>* rates) const override {
    const size_t c = static_cast<size_t>(track_.components);
    values->assign(times.size() * c, 0.0);
    for (size_t i = 0; i < times.size(); ++i) gltf::evaluate(track_, times[i], values->data() + i * c);
    if (!rates) return;
    rates->assign(times.size() * c, 0.0);
    const double h = kRateStep * std::max(1.0, track_.times.back() - track_.times.front());
    std::vector<double> a(c), b(c);
    for (size_t i = 0; i < times.size(); ++i) {
      gltf::evaluate(track_, times[i] + h, a.data());
      gltf::evaluate(track_, times[i] - h, b.data());
      for (size_t j = 0; j < c; ++j) (*rates)[i * c + j] = (a[j] - b[j]) / (2 * h);
    }
  }

 private:
  gltf::Track track_;
};

class SpringCurve final : public TrackModel {
 public:
  explicit SpringCurve(std::shared_ptr<const fit::Curve> c) : curve_(std::move(c)) {}
  int components() const override { return 3; }
  void evaluate(const std::vector<double>& times, std::vector<double>* values, std::vector<double>* rates) const override {
    std::vector<Eigen::Vector3d> pos, vel;
    curve_->evaluate(times, &pos, rates ? &vel : nullptr);
    values->resize(3 * times.size());
    for (size_t i = 0; i < times.size(); ++i)
      for (int j = 0; j < 3; ++j) (*values)[3 * i + static_cast<size_t>(j)] = pos[i][j];
    if (!rates) return;
    rates->resize(3 * times.size());
    for (size_t i = 0; i < times.size(); ++i)
      for (int j = 0; j < 3; ++j) (*rates)[3 * i + static_cast<size_t>(j)] = vel[i][j];
  }

 private:
  std::shared_ptr<const fit::Curve> curve_;
};

// Unit quaternions x, y, z, w and their exact rates from the rotational spring.
class RotationTrack final : public TrackModel {
 public:
  explicit RotationTrack(std::shared_ptr<const fit::RotationCurve> c) : curve_(std::move(c)) {}
  int components() const override { return 4; }
  void evaluate(const std::vector<double>& times, std::vector<double>* values, std::vector<double>* rates) const override {
    std::vector<Eigen::Quaterniond> q;
    std::vector<Eigen::Vector4d> dq;
    curve_->evaluate(times, &q, rates ? &dq : nullptr);
    values->resize(4 * times.size());
    if (rates) rates->resize(4 * times.size());
    for (size_t i = 0; i < times.size(); ++i) {
      Eigen::Map<Eigen::Vector4d>(values->data() + 4 * i) = physics::to_xyzw(q[i]);
      if (rates) Eigen::Map<Eigen::Vector4d>(rates->data() + 4 * i) = dq[i];
    }
  }

 private:
  std::shared_ptr<const fit::RotationCurve> curve_;
};

}  // namespace

std::shared_ptr<const TrackModel> original_curve(const gltf::Track& track) {
  return std::make_shared<OriginalCurve>(track);
}

FitUnit track_unit(const gltf::Track& track, int track_index, NodeSettings settings) {
  FitUnit u;
  u.method = settings.method;
  u.tracks = {track_index};
  u.nodes = {track.node};
  u.settings = std::move(settings);
  return u;
}

namespace {

// A physics fit's report and curve (null: it failed) into the unit's result.
UnitFit finish_fit(UnitFit out, fit::FitReport report, std::shared_ptr<const TrackModel> model) {
  out.report = std::move(report);
  if (out.report.status == fit::FitStatus::diverged || !model) {
    out.fell_back = true;
    out.message = "fit failed (" + out.report.message + "): original curve kept";
    return out;
  }
  if (out.report.status == fit::FitStatus::dense_keys) out.message = out.report.message;
  out.outputs[0].model = std::move(model);
  return out;
}

UnitFit fit_spring_unit(const gltf::Asset& asset, const gltf::Track& track, UnitFit out) {
  Diagnostics d;
  const fit::Problem problem = make_problem(asset, track, out.settings, d);
  out.warnings = std::move(d.warnings);
  fit::Fit f = fit::fit_spring(problem, out.settings.fit);
  std::shared_ptr<const TrackModel> model;
  if (f.curve) model = std::make_shared<SpringCurve>(std::move(f.curve));
  return finish_fit(std::move(out), std::move(f.report), std::move(model));
}

// The node's rest rotation: its TRS rotation, or the rotation part of its matrix.
Eigen::Quaterniond rest_rotation(const gltf::Asset& asset, int node) {
  const Eigen::Matrix4d m = gltf::local_matrix(asset.model.nodes.at(static_cast<size_t>(node)));
  return Eigen::Quaterniond(Eigen::Affine3d(m).rotation()).normalized();
}

// The track's keys (and CUBICSPLINE tangents as key rates, averaged as make_problem averages them) with the
// anchor the settings give.
fit::RotationProblem rotation_problem(const gltf::Asset& asset, const gltf::Track& track, const NodeSettings& s) {
  fit::RotationProblem p;
  p.start = track.times.front();
  p.end = track.times.back();
  const auto& a = s.fit.torsion.anchor;
  p.anchor = a ? physics::from_xyzw(a->data()) : rest_rotation(asset, track.node);
  const bool rates = uses_velocity_keys(track, s);
  const int n = track.key_count();
  for (int k = 0; k < n; ++k) {
    fit::RotationKey key;
    key.time = track.times[static_cast<size_t>(k)];
    key.rotation = physics::from_xyzw(&track.values[static_cast<size_t>(4 * k)]);
    if (rates) {
      const Eigen::Vector4d in = Eigen::Map<const Eigen::Vector4d>(&track.in_tangents[static_cast<size_t>(4 * k)]);
      const Eigen::Vector4d out = Eigen::Map<const Eigen::Vector4d>(&track.out_tangents[static_cast<size_t>(4 * k)]);
      key.rate = k == 0 ? out : k == n - 1 ? in : Eigen::Vector4d(0.5 * (in + out));
    }
    p.keys.push_back(key);
  }
  return p;
}

UnitFit fit_rotation_unit(const gltf::Asset& asset, const gltf::Track& track, UnitFit out) {
  fit::RotationFit f = fit::fit_rotation(rotation_problem(asset, track, out.settings), out.settings.fit);
  std::shared_ptr<const TrackModel> model;
  if (f.curve) model = std::make_shared<RotationTrack>(std::move(f.curve));
  return finish_fit(std::move(out), std::move(f.report), std::move(model));
}

}  // namespace

UnitFit fit_unit(const gltf::Asset& asset, const std::vector<gltf::Track>& tracks, const FitUnit& unit) {
  UnitFit out;
  out.unit = unit;
  out.settings = unit.settings;
  for (int t : unit.tracks) out.outputs.push_back({t, nullptr});
  const gltf::Track& track = tracks[static_cast<size_t>(unit.tracks.front())];
  // The spring models a translation, the rotational spring a rotation (STEP rotations stay STEP); other
  // paths are resampled whatever the method says.
  const bool spring = unit.method == Method::spring && track.path == gltf::Path::translation;
  const bool torsion = unit.method == Method::spring && track.path == gltf::Path::rotation &&
                       track.interpolation != gltf::Interpolation::step;
  if (unit.method == Method::spring && !spring && !torsion)
    out.warnings.push_back(asset.path + ": " + track.where() + ": the spring models translation and non-STEP rotation only; " +
                           gltf::to_string(track.path) + " " + gltf::to_string(track.interpolation) + " is resampled");
  if (spring) {
    out.method = Method::spring;
    return fit_spring_unit(asset, track, std::move(out));
  }
  if (torsion) {
    out.method = Method::spring;
    return fit_rotation_unit(asset, track, std::move(out));
  }
  out.method = Method::resample;
  for (UnitOutput& o : out.outputs) o.model = original_curve(tracks[static_cast<size_t>(o.track)]);
  return out;
}

}  // namespace pinnbake::bake
