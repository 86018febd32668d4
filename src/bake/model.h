// Stage 4 of a bake: fit a model per selected track. Every model - the original curve resampled, the
// spring PINN, later the rope - is a TrackModel the sampler evaluates, so a new physics model is a new
// TrackModel, not a new pipeline. A fit that fails (diverged, non-finite) yields no model: the track
// keeps its original curve and the report says it fell back.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "bake/options.h"
#include "fit/result.h"
#include "gltf/load.h"
#include "gltf/track.h"

namespace pinnbake::bake {

class TrackModel {
 public:
  virtual ~TrackModel() = default;
  virtual int components() const = 0;
  // `values` gets times.size() * components numbers, key-major; `rates` (if non-null) the time
  // derivatives per second in the same layout.
  virtual void evaluate(const std::vector<double>& times, std::vector<double>* values,
                        std::vector<double>* rates) const = 0;
};

// The original glTF curve (spec evaluation, bake/resample).
std::shared_ptr<const TrackModel> original_curve(const gltf::Track& track);

// tolerance_not_met: cubic output whose refinement hit a cap (depth, --max-samples) before --tolerance;
// the report's max_cubic_deviation says how far it got.
enum class NodeStatus { ok, missed_keys, fell_back, tolerance_not_met };
const char* to_string(NodeStatus);  // "ok", "missed-keys", "fell-back", "tolerance-not-met"

struct TrackFit {
  int track = -1;  // index into the asset's tracks
  NodeSettings settings;
  Method method = Method::resample;          // the model actually used (spring fits translations only)
  std::shared_ptr<const TrackModel> model;   // null when the fit fell back
  bool fell_back = false;
  std::string message;                       // why it fell back, or a fit note
  fit::FitReport report;                     // spring fits: learned physics, misses, iterations, waterfall
  std::vector<std::string> warnings;

  // A spring fit that produced a curve: the report's physics fields apply.
  bool fitted_spring() const { return method == Method::spring && !fell_back; }
};

// Never throws for a failing fit (that is a fall-back); throws Error for bad settings or input.
TrackFit fit_track(const gltf::Asset& asset, const gltf::Track& track, int track_index, NodeSettings settings);

}  // namespace pinnbake::bake
