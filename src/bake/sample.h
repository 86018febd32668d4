// Stage 5 of a bake: turn a fitted model into a new dense sampler for its track.
//   linear: samples on the absolute frame grid k / fps inside the key range, plus every key time;
//   cubic:  CUBICSPLINE knots starting at the key times, each interval halved until the curve a viewer
//           plays (spec Hermite of the float32-rounded knots and exact tangents) stays within
//           `tolerance` of the model at 7 interior test points.
// STEP tracks stay STEP (only their dense samples are written) when the model is the original curve.
// Times are float32-distinct and strictly increasing, as the file will store them.
#pragma once

#include <cmath>
#include <vector>

#include "bake/model.h"
#include "bake/options.h"
#include "gltf/track.h"

namespace pinnbake::bake {

// Frame grid k / fps within [front, back] of the key times, merged with them (frames closer than
// kMinFrameGap / fps to a key are dropped), float32-distinct. The caller bounds the frames: more than
// kMaxSampleFrames throws std::length_error (the bake checks --max-samples before it samples).
std::vector<double> sample_times(const std::vector<double>& key_times, double fps);
constexpr double kMaxSampleFrames = 1e12;

struct Sampled {
  gltf::Track track;          // the replacement (animation/channel/sampler/node/path copied from the original)
  double max_deviation = 0;   // cubic: max distance of the written curve from the model at the test points
  // false: the model produced a number float32 cannot hold (non-finite, or finite beyond FLT_MAX); the
  // caller falls back to the original curve
  bool finite = true;
};

// How far apart two values of a track are: Euclidean, but the rotation angle in radians for rotations
// (q and -q are the same rotation).
double value_distance(gltf::Path path, const double* a, const double* b, int components);

// How far a written track strays from the original curve it replaces, both as glTF plays them (spec
// evaluation) at kDeviationFps frames over the original's key range (deviation_fps: fewer on a range
// longer than kMaxDeviationFrames frames, so a track keyed over days costs what one of hours does) and at
// every key time: `max` is the largest value_distance (scene units; radians on rotations), `extent` the
// original curve's own size, the largest distance between two of those samples (of at most
// kExtentSamples, evenly taken). A fit that meets the keys and swings wildly between them has a large max
// against its extent.
struct Deviation {
  double max = 0, extent = 0;
  // max / extent; 0 for a curve that does not move (extent 0) and is not moved.
  double fraction() const { return extent > 0 ? max / extent : max > 0 ? HUGE_VAL : 0; }
};
Deviation measure_deviation(const gltf::Track& original, const gltf::Track& written);
constexpr double kDeviationFps = 60;   // playback rate of the viewers the check stands for
constexpr int kExtentSamples = 256;    // samples of the original whose pairwise distances give its extent
constexpr double kMaxDeviationFrames = 1e6;  // frames: the check's cost per track, 4.6 hours at kDeviationFps
// The frame rate measure_deviation samples a track at: kDeviationFps, or kMaxDeviationFrames over its range.
double deviation_fps(const std::vector<double>& key_times);

// `max_samples` bounds the cubic knots: refinement stops there (and at kMaxCubicDepth halvings of a key
// interval, and at kMinCubicInterval), leaving max_deviation above the tolerance; the caller reports that.
// Linear output is not bounded here (its size is known up front: the caller checks it).
Sampled sample_track(const gltf::Track& original, const TrackModel& model, const NodeSettings& settings,
                     bool keep_step, long long max_samples = CostLimits{}.max_samples);

constexpr double kMinFrameGap = 1e-3;        // frames: fraction of a frame below which a frame duplicates a key
constexpr double kMinCubicInterval = 1e-4;   // s: cubic intervals are not split below this
constexpr int kCubicTestPoints = 7;          // interior points per interval where the cubic error is measured
constexpr int kMaxCubicDepth = 16;           // halvings of one key interval: 65,536 pieces at most

}  // namespace pinnbake::bake
