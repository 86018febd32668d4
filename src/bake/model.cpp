#include "bake/model.h"

#include <cmath>

#include "bake/problem.h"
#include "bake/rope.h"
#include "core/error.h"
#include "fit/spring_fit.h"
#include "gltf/evaluate.h"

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

UnitFit fit_spring_unit(const gltf::Asset& asset, const gltf::Track& track, UnitFit out) {
  Diagnostics d;
  const fit::Problem problem = make_problem(asset, track, out.settings, d);
  out.warnings = std::move(d.warnings);
  fit::Fit f = fit::fit_spring(problem, out.settings.fit);
  out.report = std::move(f.report);
  if (out.report.status == fit::FitStatus::diverged || !f.curve) {
    out.fell_back = true;
    out.message = "fit failed (" + out.report.message + "): original curve kept";
    return out;
  }
  if (out.report.status == fit::FitStatus::dense_keys) out.message = out.report.message;
  out.outputs[0].model = std::make_shared<SpringCurve>(std::move(f.curve));
  return out;
}

}  // namespace

UnitFit fit_unit(const gltf::Asset& asset, const std::vector<gltf::Track>& tracks, const FitUnit& unit) {
  UnitFit out;
  out.unit = unit;
  out.settings = unit.settings;
  for (int t : unit.tracks) out.outputs.push_back({t, nullptr});
  const gltf::Track& track = tracks[static_cast<size_t>(unit.tracks.front())];
  if (unit.method == Method::rope) return fit_rope_unit(asset, tracks, std::move(out));
  // The spring models a translation; other paths are resampled whatever the method says.
  const bool spring = unit.method == Method::spring && track.path == gltf::Path::translation;
  if (unit.method == Method::spring && !spring)
    out.warnings.push_back(asset.path + ": " + track.where() + ": the spring models translation only; " +
                           gltf::to_string(track.path) + " is resampled");
  if (spring) {
    out.method = Method::spring;
    return fit_spring_unit(asset, track, std::move(out));
  }
  out.method = Method::resample;
  for (UnitOutput& o : out.outputs) o.model = original_curve(tracks[static_cast<size_t>(o.track)]);
  return out;
}

}  // namespace pinnbake::bake
