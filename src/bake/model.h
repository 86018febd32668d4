// Stage 4 of a bake: fit a model per fit unit (a node's track, or a chain of nodes). Every model - the
// original curve resampled, the spring PINN, the rope - yields TrackModels the sampler evaluates, one per
// output track, so a new physics model is a new case in fit_unit() over the generic trainer
// (fit/train.h), not a new pipeline. A fit that fails (diverged, non-finite) yields no model: its tracks
// keep their original curves and the report says it fell back.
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

enum class NodeStatus { ok, missed_keys, fell_back };
const char* to_string(NodeStatus);  // "ok", "missed-keys", "fell-back"

// What one fit covers: the spring and the resampler take one node's track; the rope takes a chain of nodes.
// Selection (bake/select.h) groups the selected tracks into units.
struct FitUnit {
  Method method = Method::resample;  // as the settings ask; the fit may fall back to resample
  std::vector<int> tracks;           // indices into the asset's tracks: the unit's keyed input
  std::vector<int> nodes;            // the nodes it drives, top first
  NodeSettings settings;             // the (top) node's settings
};

// One curve a fit produces: it replaces the curve of a track of the asset.
struct UnitOutput {
  int track = -1;                           // index into the asset's tracks; -1: a new channel, `added`
  std::shared_ptr<const TrackModel> model;  // null when the fit fell back
  gltf::Track added;                        // track == -1: animation, node, path, components and key times
                                            // of the new channel (channel -1, no values: nothing to meet)

  const gltf::Track& original(const std::vector<gltf::Track>& tracks) const {
    return track >= 0 ? tracks[static_cast<std::size_t>(track)] : added;
  }
};

struct UnitFit {
  FitUnit unit;
  Method method = Method::resample;  // the model actually used (the spring fits translations only)
  NodeSettings settings;             // as used (e.g. an anchor node resolved to a point)
  std::vector<UnitOutput> outputs;
  bool fell_back = false;
  std::string message;               // why it fell back, or a fit note
  fit::FitReport report;             // physics fits: learned parameters, misses, iterations, waterfall
  std::vector<std::string> warnings;

  // A physics model that produced a curve: the report's physics fields apply.
  bool fitted() const { return is_physics(method) && !fell_back; }
};

// The unit of every selected track when each track is its own unit (spring, resample).
FitUnit track_unit(const gltf::Track& track, int track_index, NodeSettings settings);

// Never throws for a failing fit (that is a fall-back); throws Error for bad settings or input.
UnitFit fit_unit(const gltf::Asset& asset, const std::vector<gltf::Track>& tracks, const FitUnit& unit);

}  // namespace pinnbake::bake
