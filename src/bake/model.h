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
#include "gltf/vrm.h"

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

// ok: written as fitted; capped: written, but training stopped at its iteration cap or time budget;
// kept: the input channel passes through bit-identical (STEP kept, a constant track); missed-keys: a
// written key is further than key-tolerance from its input key; fell-back: the fit failed, the original
// curve is written; tolerance-not-met: cubic output whose refinement hit a cap (depth, --max-samples) before
// --tolerance (the report's max_cubic_deviation says how far it got); implausible: the fitted curve strays
// further from the original between the keys than --max-deviation of the track's extent, and the input
// channel passes through bit-identical instead. --strict fails on missed-keys, fell-back,
// tolerance-not-met and implausible.
enum class NodeStatus { ok, capped, kept, missed_keys, fell_back, tolerance_not_met, implausible };
// "ok", "capped", "kept", "missed-keys", "fell-back", "tolerance-not-met", "implausible"
const char* to_string(NodeStatus);
bool strict_failure(NodeStatus);

// What one fit covers: the spring and the resampler take one node's track; the rope takes a chain of nodes.
// Selection (bake/select.h) groups the selected tracks into units.
struct FitUnit {
  Method method = Method::resample;  // as the settings ask; the fit may fall back to resample
  std::vector<int> tracks;           // indices into the asset's tracks: the unit's keyed input; empty for a
                                     // rope top without keys of its own (moved by its ancestors)
  std::vector<int> nodes;            // the nodes it drives, top first
  NodeSettings settings;             // the (top) node's settings
  int vrm_spring = -1;               // a rope that is VRM spring vrm_spring of gltf::read_springs (bake/vrm.h)
  std::shared_ptr<const gltf::VrmSpring> spring;  // that spring
  std::vector<gltf::VrmCollider> colliders;       // a rope's that is no VRM spring: the config's (bake/config.h)
  int animation = -1;                // the animation the unit plays in and writes to
  double start = 0, end = 0;         // its clip, s: the (first) track's key range, or for a top without keys
                                     // its animation's whole range
};

// A hold: keys first..last (last > first) all within the key tolerance of key `first`, which every
// animation tool plays as the curve standing still. The written curve equals key `first`'s value over
// [times[first], times[last]]; the spring fits the moving stretches between holds, each on its own, arriving
// at and leaving each hold with zero velocity (rotations: each piece on the previous one's quaternion sign).
struct Hold {
  int first = 0, last = 0;
};
// The maximal holds of a track, in time order (distance: bake/sample.h's value_distance, so rotation keys
// q and -q are one hold).
std::vector<Hold> find_holds(const gltf::Track& track, double tolerance);
// True when the track never moves: one hold over every key (and, CUBICSPLINE, tangents that cannot move
// the curve by more than the tolerance).
bool is_constant(const gltf::Track& track, double tolerance);

// An exporter's sampling rather than an animator's keys: at least kSampledMinKeys keys, evenly spaced
// and at least kSampledMinRate per second, as Blender writes by default ("Always Sample Animations": a key
// at every frame). A spring fitted through such keys can add nothing between them. Returns the keys per
// second, or 0 when the keys do not look sampled. Even: every key time within kSampledEvenness of the
// interval (plus two float32 roundings of the time) of its place on the even grid from the first key to
// the last.
constexpr int kSampledMinKeys = 8;
constexpr double kSampledMinRate = 23.9;   // keys per second: film's 24 and 23.976 fps, and every faster rate
constexpr double kSampledEvenness = 1e-3;  // of the interval
double sampled_rate(const gltf::Track& track);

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
  bool kept = false;                 // the input channel is written unchanged (no outputs have a model)
  std::string message;               // why it fell back or was kept, or a fit note
  int holds = 0;                     // holds in the unit's (first) track
  fit::FitReport report;             // physics fits: learned parameters, misses, iterations, waterfall
  std::vector<std::string> warnings;

  // A physics model that produced a curve: the report's physics fields apply.
  bool fitted() const { return is_physics(method) && !fell_back && !kept; }
  // The model as reported: the physics fit's own ("spring", "torsion", "rope") when one ran, else the method.
  std::string model() const;
};

// The unit of every selected track when each track is its own unit (spring, resample).
FitUnit track_unit(const gltf::Track& track, int track_index, NodeSettings settings);

// A unit is kept (the input channel passes through) when its track is STEP and the settings say
// --step keep, or when it is constant. Never throws for a failing fit (that is a fall-back); throws Error
// for bad settings or input.
UnitFit fit_unit(const gltf::Asset& asset, const std::vector<gltf::Track>& tracks, const FitUnit& unit);

}  // namespace pinnbake::bake
