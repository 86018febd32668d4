#include "bake/model.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "bake/problem.h"
#include "bake/rope.h"
#include "bake/sample.h"
#include "core/error.h"
#include "core/text.h"
#include "fit/rotation_fit.h"
#include "fit/spring_fit.h"
#include "gltf/evaluate.h"
#include "gltf/scene.h"
#include "physics/torsion.h"

namespace pinnbake::bake {

const char* to_string(NodeStatus s) {
  switch (s) {
    case NodeStatus::ok: return "ok";
    case NodeStatus::capped: return "capped";
    case NodeStatus::kept: return "kept";
    case NodeStatus::missed_keys: return "missed-keys";
    case NodeStatus::fell_back: return "fell-back";
    case NodeStatus::tolerance_not_met: return "tolerance-not-met";
    case NodeStatus::implausible: return "implausible";
  }
  return "?";
}

bool strict_failure(NodeStatus s) {
  return s == NodeStatus::missed_keys || s == NodeStatus::fell_back || s == NodeStatus::tolerance_not_met ||
         s == NodeStatus::implausible;
}

std::string UnitFit::model() const {
  return is_physics(method) && !report.model.empty() ? report.model : to_string(method);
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
    if (rates) rates->resize(3 * times.size());
    for (size_t i = 0; i < times.size(); ++i) {
      Eigen::Map<Eigen::Vector3d>(values->data() + 3 * i) = pos[i];
      if (rates) Eigen::Map<Eigen::Vector3d>(rates->data() + 3 * i) = vel[i];
    }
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
  u.animation = track.animation;
  u.start = track.times.front();
  u.end = track.times.back();
  return u;
}

namespace {

// Seconds by which a hold reaches past its key times: a sample time stored as float32 may round just
// outside the hold, and must still play the held value.

// Holds and moving stretches of one track stitched into one curve: a hold plays its value, a stretch its
// own spring fit. Times before the first or after the last piece take the nearest piece's end.
class StitchedCurve final : public TrackModel {
 public:
  struct Piece {
    double start = 0, end = 0;
    std::shared_ptr<const TrackModel> model;  // null: a hold at `value`
    std::vector<double> value;
  };
  StitchedCurve(int components, std::vector<Piece> pieces) : components_(components), pieces_(std::move(pieces)) {}
  int components() const override { return components_; }
  void evaluate(const std::vector<double>& times, std::vector<double>* values, std::vector<double>* rates) const override {
    const size_t c = static_cast<size_t>(components_);
    values->assign(times.size() * c, 0.0);
    if (rates) rates->assign(times.size() * c, 0.0);
    std::vector<std::vector<double>> at(pieces_.size());  // per stretch: the times it evaluates
    std::vector<std::vector<size_t>> index(pieces_.size());
    for (size_t i = 0; i < times.size(); ++i) {
      const size_t p = piece(times[i]);
      if (!pieces_[p].model) {
        std::copy(pieces_[p].value.begin(), pieces_[p].value.end(), values->begin() + static_cast<long>(i * c));
        continue;
      }
      at[p].push_back(std::clamp(times[i], pieces_[p].start, pieces_[p].end));
      index[p].push_back(i);
    }
    std::vector<double> v, r;
    for (size_t p = 0; p < pieces_.size(); ++p) {
      if (at[p].empty()) continue;
      pieces_[p].model->evaluate(at[p], &v, rates ? &r : nullptr);
      for (size_t k = 0; k < index[p].size(); ++k)
        for (size_t j = 0; j < c; ++j) {
          (*values)[index[p][k] * c + j] = v[k * c + j];
          if (rates) (*rates)[index[p][k] * c + j] = r[k * c + j];
        }
    }
  }

 private:
  // Holds win at their edges (and over the float32 rounding of them); otherwise the stretch containing t.
  size_t piece(double t) const {
    for (size_t p = 0; p < pieces_.size(); ++p)
      if (!pieces_[p].model && t >= std::min(pieces_[p].start, gltf::as_float32(pieces_[p].start)) &&
          t <= std::max(pieces_[p].end, gltf::as_float32(pieces_[p].end)))
        return p;
    for (size_t p = 0; p < pieces_.size(); ++p)
      if (t <= pieces_[p].end) return p;
    return pieces_.size() - 1;
  }

  int components_;
  std::vector<Piece> pieces_;
};

// The report of a stitched fit: the longest stretch's parameters, losses and waterfall; misses, iterations
// and time over every stretch; capped or dense when any stretch was; the least converged stretch's stop.
void merge_report(fit::FitReport* into, const fit::FitReport& r, bool longest) {
  // Every stretch's own note (a held parameter, say) once, the longest's first.
  if (!r.message.empty() && into->message.find(r.message) == std::string::npos)
    into->message = longest ? r.message + (into->message.empty() ? "" : "; " + into->message)
                            : into->message + (into->message.empty() ? "" : "; ") + r.message;
  if (r.solver == "trained" || (longest && into->solver != "trained")) into->solver = r.solver;
  if (longest) {
    into->status = r.status;
    into->model = r.model;
    into->parameters = r.parameters;
    into->final_loss = r.final_loss;
    into->rms_residual = r.rms_residual;
    into->waterfall = r.waterfall;
  }
  if (r.status == fit::FitStatus::dense_keys) into->status = r.status;
  into->max_key_miss = std::max(into->max_key_miss, r.max_key_miss);
  into->rms_key_miss = std::max(into->rms_key_miss, r.rms_key_miss);
  into->max_velocity_miss = std::max(into->max_velocity_miss, r.max_velocity_miss);
  into->adam_iterations += r.adam_iterations;
  into->lbfgs_iterations += r.lbfgs_iterations;
  into->lm_iterations += r.lm_iterations;
  into->varpro_iterations += r.varpro_iterations;
  if (into->optimizer.empty()) into->optimizer = r.optimizer;
  into->stop = fit::least_converged(into->stop, r.stop);
  into->windows.insert(into->windows.end(), r.windows.begin(), r.windows.end());
  into->evaluations += r.evaluations;
  into->seconds += r.seconds;
  into->capped = into->capped || r.capped;
  into->converged = into->converged && r.converged;
}

// One moving stretch's fit (a null model is a failed fit).
struct StretchFit {
  fit::FitReport report;
  std::shared_ptr<const TrackModel> model;
};
// A fit's result (fit::Fit, fit::RotationFit) as a stretch: its curve wrapped as the TrackModel `Wrap`.
template <class Wrap, class Result>
StretchFit stretch_fit(Result f) {
  StretchFit s{std::move(f.report), nullptr};
  if (f.curve) s.model = std::make_shared<Wrap>(std::move(f.curve));
  return s;
}
// A key at a hold's edge: the motion arrives and leaves at rest.
void at_rest(fit::Key* k) { k->velocity = Eigen::Vector3d::Zero(); }
void at_rest(fit::RotationKey* k) { k->rate = Eigen::Vector4d::Zero(); }

// A model's rotation curve with the opposite sign: the same rotations, so a stitched rotation track can
// keep one sign from piece to piece (three.js slerps the short way only between like-signed samples).
class NegatedCurve final : public TrackModel {
 public:
  explicit NegatedCurve(std::shared_ptr<const TrackModel> m) : model_(std::move(m)) {}
  int components() const override { return model_->components(); }
  void evaluate(const std::vector<double>& times, std::vector<double>* values, std::vector<double>* rates) const override {
    model_->evaluate(times, values, rates);
    for (double& v : *values) v = -v;
    if (rates)
      for (double& r : *rates) r = -r;
  }

 private:
  std::shared_ptr<const TrackModel> model_;
};

// Rotation pieces in time order made sign-continuous: each piece starts on the side of the previous one's
// end (q . q_prev >= 0).
void align_rotation_signs(std::vector<StitchedCurve::Piece>* pieces) {
  std::vector<double> prev;
  for (StitchedCurve::Piece& p : *pieces) {
    std::vector<double> first, last;
    if (p.model) {
      p.model->evaluate({p.start}, &first, nullptr);
      p.model->evaluate({p.end}, &last, nullptr);
    } else {
      first = last = p.value;
    }
    double dot = 0;
    for (size_t j = 0; j < prev.size() && j < first.size(); ++j) dot += prev[j] * first[j];
    if (dot < 0) {
      for (double& v : last) v = -v;
      if (p.model) p.model = std::make_shared<NegatedCurve>(std::move(p.model));
      for (double& v : p.value) v = -v;
    }
    prev = std::move(last);
  }
}

// The moving stretches between holds, each fitted on its own (fit_stretch on the stretch's keys of
// `problem`, a fit::Problem or fit::RotationProblem over the track's keys), stitched with the holds into one
// curve: the translation and the rotational spring alike.
template <class Problem, class FitStretch>
UnitFit fit_stitched(const gltf::Track& track, const std::vector<Hold>& holds, const Problem& problem, UnitFit out,
                     const FitStretch& fit_stretch) {
  // The moving stretches: from the start (or a hold's last key) to the next hold's first key (or the end).
  const int K = track.key_count();
  auto time = [&](int k) { return track.times[static_cast<size_t>(k)]; };
  std::vector<std::pair<int, int>> stretches;
  int from = 0;
  for (const Hold& h : holds) {
    if (h.first > from) stretches.emplace_back(from, h.first);
    from = h.last;
  }
  if (from < K - 1) stretches.emplace_back(from, K - 1);
  size_t longest = 0;
  for (size_t i = 1; i < stretches.size(); ++i)
    if (time(stretches[i].second) - time(stretches[i].first) > time(stretches[longest].second) - time(stretches[longest].first))
      longest = i;

  std::vector<StitchedCurve::Piece> pieces;
  auto is_hold_edge = [&](int k) {
    return std::any_of(holds.begin(), holds.end(), [&](const Hold& h) { return k == h.first || k == h.last; });
  };
  out.report.converged = true;
  for (size_t i = 0; i < stretches.size(); ++i) {
    const auto [a, b] = stretches[i];
    Problem sub = problem;
    sub.start = a == 0 ? problem.start : time(a);
    sub.end = b == K - 1 ? problem.end : time(b);
    sub.keys.assign(problem.keys.begin() + a, problem.keys.begin() + b + 1);
    for (int k = a; k <= b; ++k)
      if (is_hold_edge(k)) at_rest(&sub.keys[static_cast<size_t>(k - a)]);
    StretchFit f = fit_stretch(sub);
    if (f.report.status == fit::FitStatus::diverged || !f.model) {
      out.report = std::move(f.report);
      out.fell_back = true;
      out.message = "fit failed (" + out.report.message + "): original curve kept";
      return out;
    }
    merge_report(&out.report, f.report, i == longest);
    pieces.push_back({sub.start, sub.end, std::move(f.model), {}});
  }
  out.message = out.report.message;
  if (stretches.empty()) {  // every key in one hold (CUBICSPLINE tangents aside): nothing moves
    out.method = Method::resample;
    out.message = "every key is in one hold: written as held";
  } else if (stretches.size() > 1) {
    out.message = std::to_string(stretches.size()) + " stretches between holds fitted separately; the longest's parameters are reported" +
                  (out.message.empty() ? "" : "; " + out.message);
  }
  if (holds.empty()) {
    out.outputs[0].model = std::move(pieces.front().model);
    return out;
  }
  for (const Hold& h : holds) {
    const size_t c = static_cast<size_t>(track.components);
    std::vector<double> v(track.values.begin() + static_cast<long>(static_cast<size_t>(h.first) * c),
                          track.values.begin() + static_cast<long>(static_cast<size_t>(h.first + 1) * c));
    pieces.push_back({time(h.first), time(h.last), nullptr, v});
  }
  std::sort(pieces.begin(), pieces.end(), [](const auto& x, const auto& y) { return x.start < y.start; });
  if (track.path == gltf::Path::rotation) align_rotation_signs(&pieces);
  out.outputs[0].model = std::make_shared<StitchedCurve>(track.components, std::move(pieces));
  return out;
}

// The fit's settings with the stop's floor at --key-tolerance: a curve estimated within it of where
// training is heading is as close as the bake judges the keys (both in the track's units).
fit::FitSettings stop_settings(const NodeSettings& s) {
  fit::FitSettings f = s.fit;
  f.stop_floor = s.key_tolerance;
  return f;
}

UnitFit fit_spring_unit(const gltf::Asset& asset, const gltf::Track& track, const std::vector<Hold>& holds, UnitFit out) {
  Diagnostics d;
  const fit::Problem problem = make_problem(asset, track, out.settings, d);
  out.warnings.insert(out.warnings.end(), d.warnings.begin(), d.warnings.end());
  const fit::FitSettings settings = stop_settings(out.settings);
  return fit_stitched(track, holds, problem, std::move(out),
                      [&](const fit::Problem& sub) { return stretch_fit<SpringCurve>(fit::fit_spring(sub, settings)); });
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

UnitFit fit_rotation_unit(const gltf::Asset& asset, const gltf::Track& track, const std::vector<Hold>& holds, UnitFit out) {
  const fit::RotationProblem problem = rotation_problem(asset, track, out.settings);
  const fit::FitSettings settings = stop_settings(out.settings);
  return fit_stitched(track, holds, problem, std::move(out), [&](const fit::RotationProblem& sub) {
    return stretch_fit<RotationTrack>(fit::fit_rotation(sub, settings));
  });
}

}  // namespace

std::vector<Hold> find_holds(const gltf::Track& track, double tolerance) {
  const size_t c = static_cast<size_t>(track.components);
  // Rotations by their angle: q and -q are the same rotation, a held one whatever the sign of its keys.
  auto distance = [&](int a, int b) {
    return value_distance(track.path, &track.values[static_cast<size_t>(a) * c], &track.values[static_cast<size_t>(b) * c],
                          track.components);
  };
  std::vector<Hold> out;
  const int K = track.key_count();
  for (int first = 0; first + 1 < K;) {
    int last = first;
    while (last + 1 < K && distance(first, last + 1) <= tolerance) ++last;
    if (last > first) out.push_back({first, last});
    first = last + 1;  // the interval after a hold always moves (or its next key would be in the hold)
  }
  return out;
}

bool is_constant(const gltf::Track& track, double tolerance) {
  const std::vector<Hold> h = find_holds(track, tolerance);
  if (h.size() != 1 || h[0].first != 0 || h[0].last != track.key_count() - 1) return false;
  if (track.interpolation != gltf::Interpolation::cubic) return true;
  // A Hermite segment moves at most about |tangent| * its length away from its equal end values.
  double longest = 0, steepest = 0;
  for (size_t k = 0; k + 1 < track.times.size(); ++k) longest = std::max(longest, track.times[k + 1] - track.times[k]);
  for (const std::vector<double>* t : {&track.in_tangents, &track.out_tangents})
    for (double m : *t) steepest = std::max(steepest, std::abs(m));
  return steepest * longest <= tolerance;
}

double sampled_rate(const gltf::Track& track) {
  const int n = track.key_count();
  if (n < kSampledMinKeys) return 0;
  const double t0 = track.times.front(), dt = (track.times.back() - t0) / (n - 1);
  if (!(dt > 0) || dt * kSampledMinRate > 1) return 0;
  for (int k = 0; k < n; ++k) {
    const double t = track.times[static_cast<size_t>(k)];
    const double slack = kSampledEvenness * dt + 2 * std::abs(t) * std::numeric_limits<float>::epsilon();
    if (std::abs(t - (t0 + k * dt)) > slack) return 0;
  }
  return 1 / dt;
}

UnitFit fit_unit(const gltf::Asset& asset, const std::vector<gltf::Track>& tracks, const FitUnit& unit) {
  UnitFit out;
  out.unit = unit;
  out.settings = unit.settings;
  for (int t : unit.tracks) out.outputs.push_back({t, nullptr, {}});
  if (unit.method == Method::rope) return fit_rope_unit(asset, tracks, std::move(out));
  const gltf::Track& track = tracks[static_cast<size_t>(unit.tracks.front())];
  const std::vector<Hold> holds = find_holds(track, unit.settings.key_tolerance);
  out.holds = static_cast<int>(holds.size());
  const auto all = [&](auto pred) {
    return std::all_of(unit.tracks.begin(), unit.tracks.end(), [&](int t) { return pred(tracks[static_cast<size_t>(t)]); });
  };
  if (all([&](const gltf::Track& t) { return t.interpolation == gltf::Interpolation::step; }) &&
      unit.settings.step == StepMode::keep) {
    out.kept = true;
    out.message = "STEP track kept as it is (--step bake bakes it)";
  } else if (all([&](const gltf::Track& t) { return is_constant(t, unit.settings.key_tolerance); })) {
    out.kept = true;
    out.message = "constant track kept as it is";
  }
  if (out.kept) {
    out.method = Method::resample;
    return out;
  }
  // The spring models a translation, the rotational spring a rotation (STEP rotations stay STEP); other
  // paths are resampled whatever the method says.
  const bool spring = unit.method == Method::spring && track.path == gltf::Path::translation;
  const bool torsion = unit.method == Method::spring && track.path == gltf::Path::rotation &&
                       track.interpolation != gltf::Interpolation::step;
  if (unit.method == Method::spring && !spring && !torsion)
    out.warnings.push_back(asset.path + ": " + track.where() + ": the spring models translation and non-STEP rotation only; " +
                           gltf::to_string(track.path) + " " + gltf::to_string(track.interpolation) + " is resampled");
  if (spring || torsion) {
    out.method = Method::spring;
    // A STEP track baked as a spring is not held between its keys: its holds are steps, not rests.
    UnitFit f = spring ? fit_spring_unit(asset, track, track.interpolation == gltf::Interpolation::step ? std::vector<Hold>{} : holds,
                                         std::move(out))
                       : fit_rotation_unit(asset, track, holds, std::move(out));
    // Keys too dense for physics to add anything between them already are the curve: the input's sampler
    // passes through bit-identical rather than resampled into more samples of the same curve.
    if (!f.fell_back && f.report.status == fit::FitStatus::dense_keys) {
      f.kept = true;
      f.method = Method::resample;
      f.message = f.report.message + "; the input sampler is kept as it is";
      for (UnitOutput& o : f.outputs) o.model.reset();
    }
    // What Blender's exporter writes by default. The fit through such keys is the sampled curve, reported
    // "ok" with a tiny `moved`: say why, and what to export instead.
    if (const double rate = sampled_rate(track); rate > 0 && !f.kept)
      f.warnings.push_back(asset.path + ": " + track.where() + ": " + std::to_string(track.key_count()) + " keys at " +
                           format_number("%.4g", rate) + " per second, evenly spaced: sampled, not keyed (an "
                           "exporter's default, or motion capture), they leave the physics nothing to add between "
                           "them; export the animator's keys (Blender: Always Sample Animations off) or leave the "
                           "node out (--nodes)");
    return f;
  }
  out.method = Method::resample;
  for (UnitOutput& o : out.outputs) o.model = original_curve(tracks[static_cast<size_t>(o.track)]);
  return out;
}

}  // namespace pinnbake::bake
