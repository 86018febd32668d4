#include "bake/sample.h"

#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

#include "gltf/evaluate.h"

namespace pinnbake::bake {
namespace {

// x(t) = (sin 3t, cos 2t, t^2 / 4) with its exact rate: an independent smooth truth.
class Analytic final : public TrackModel {
 public:
  int components() const override { return 3; }
  void evaluate(const std::vector<double>& times, std::vector<double>* v, std::vector<double>* r) const override {
    v->clear();
    if (r) r->clear();
    for (double t : times) {
      v->insert(v->end(), {std::sin(3 * t), std::cos(2 * t), t * t / 4});
      if (r) r->insert(r->end(), {3 * std::cos(3 * t), -2 * std::sin(2 * t), t / 2});
    }
  }
  std::array<double, 3> at(double t) const { return {std::sin(3 * t), std::cos(2 * t), t * t / 4}; }
};

gltf::Track keys_at(std::vector<double> times, gltf::Interpolation interp = gltf::Interpolation::linear) {
  gltf::Track t;
  t.animation = 0;
  t.channel = 0;
  t.node = 0;
  t.interpolation = interp;
  t.times = std::move(times);
  Analytic().evaluate(t.times, &t.values, nullptr);
  return t;
}

TEST(SampleTimes, FramesOnTheAbsoluteGridPlusEveryKey) {
  const std::vector<double> t = sample_times({0.01, 0.5, 1.0}, 10);
  // frames 0.1 ... 1.0 (1.0 is a key), keys 0.01 and 0.5 (0.5 is also a frame)
  const std::vector<double> want = {0.01, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0};
  ASSERT_EQ(t.size(), want.size());
  for (size_t i = 0; i < t.size(); ++i) EXPECT_EQ(t[i], static_cast<double>(static_cast<float>(want[i]))) << i;
}

TEST(SampleTimes, AFrameCloserThanTheGapToAKeyIsDropped) {
  const std::vector<double> t = sample_times({0.0, 0.10000001, 0.2}, 10);
  EXPECT_EQ(t.size(), 3u);
  EXPECT_EQ(t[1], static_cast<double>(static_cast<float>(0.10000001)));
}

TEST(SampleTimes, StrictlyIncreasingInFloat32) {
  // Keys closer than float32 resolution at t = 1000 s collapse to one time.
  const std::vector<double> t = sample_times({1000.0, 1000.00001, 1001.0}, 60);
  for (size_t i = 1; i < t.size(); ++i) EXPECT_LT(static_cast<float>(t[i - 1]), static_cast<float>(t[i]));
}

// Regression (fuzz): frame numbers were cast to long long, which a key time past 1.5e17 s at 60 fps
// overflows (undefined) though its range has one frame. They stay doubles now.
TEST(SampleTimes, AKeyBeyondALongLongsFramesIsItsOwnSample) {
  const std::vector<double> t = sample_times({1e30}, 60);
  ASSERT_EQ(t.size(), 1u);
  EXPECT_EQ(t[0], static_cast<double>(static_cast<float>(1e30)));
}

TEST(SampleTimes, MoreFramesThanTheBoundAreRefused) {
  EXPECT_THROW(sample_times({0, kMaxSampleFrames / 60 * 2}, 60), std::length_error);
  EXPECT_NO_THROW(sample_times({0, 1}, 60));
}

TEST(DeviationFps, SixtyUpToTheFrameBudgetThenTheBudgetOverTheRange) {
  EXPECT_EQ(deviation_fps({0, 3600}), kDeviationFps);
  EXPECT_EQ(deviation_fps({5, 16005}), kDeviationFps);  // 960,000 frames
  EXPECT_EQ(deviation_fps({0, 20000}), kMaxDeviationFrames / 20000);
  EXPECT_EQ(deviation_fps({10, 10 + 1e9}), kMaxDeviationFrames / 1e9);
}

gltf::Track polyline(std::vector<double> times, std::vector<double> values) {
  gltf::Track t;
  t.animation = t.channel = t.sampler = t.node = 0;
  t.times = std::move(times);
  t.values = std::move(values);
  return t;
}

// Keys at 0 and 2 s, and the written curve through them with a bump of (-1, 0.5, 0) at the 1 s frame:
// the bump's length is the max (linear interpolation at a key is exact), the keys' distance the extent.
TEST(MeasureDeviation, ABumpBetweenTheKeysIsTheMaxAndTheKeysTheExtent) {
  const gltf::Track original = polyline({0, 2}, {0, 0, 0, 2, 0, 0});
  const gltf::Track written = polyline({0, 1, 2}, {0, 0, 0, 0, 0.5, 0, 2, 0, 0});
  const Deviation d = measure_deviation(original, written);
  EXPECT_EQ(d.max, std::sqrt(1.25));
  EXPECT_EQ(d.extent, 2);
  EXPECT_EQ(measure_deviation(original, original).max, 0);
}

// Regression (fuzz): keys 1e21 s apart asked for 6e22 frames at 60 fps and cast that to long long; on x86
// the frame loop then ran no frame, so the check saw the keys alone and the bump not at all. A range that
// long is sampled at kMaxDeviationFrames frames.
TEST(MeasureDeviation, KeysFarApartAreMeasuredBetweenThem) {
  const double s = 5e20;
  const gltf::Track original = polyline({0, 2 * s}, {0, 0, 0, 2, 0, 0});
  const gltf::Track written = polyline({0, s, 2 * s}, {0, 0, 0, 0, 0.5, 0, 2, 0, 0});
  const Deviation d = measure_deviation(original, written);
  // The frame nearest the bump is within float32 rounding of it (the frames are written as float32).
  EXPECT_NEAR(d.max, std::sqrt(1.25), 1e-6);
  EXPECT_EQ(d.extent, 2);
}

TEST(SampleTrack, LinearWritesTheModelAtTheFrames) {
  const gltf::Track orig = keys_at({0, 0.5, 2});
  NodeSettings s;
  s.fps = 30;
  const Sampled out = sample_track(orig, Analytic(), s, false);
  EXPECT_TRUE(out.finite);
  EXPECT_EQ(out.track.interpolation, gltf::Interpolation::linear);
  EXPECT_EQ(out.track.key_count(), 61);
  for (int k = 0; k < out.track.key_count(); ++k) {
    const auto want = Analytic().at(out.track.times[k]);
    for (int j = 0; j < 3; ++j) EXPECT_NEAR(out.track.values[3 * k + j], want[j], 1e-7);
  }
}

TEST(SampleTrack, CubicStaysWithinToleranceWithFarFewerKnots) {
  const gltf::Track orig = keys_at({0, 1, 2, 3});
  NodeSettings s;
  s.output = OutputMode::cubic;
  s.tolerance = 1e-4;
  const Sampled out = sample_track(orig, Analytic(), s, false);
  ASSERT_TRUE(out.finite);
  EXPECT_EQ(out.track.interpolation, gltf::Interpolation::cubic);
  // Dense and independent of the refinement's own test points: every 1/600 s, within the tolerance itself.
  double worst = 0;
  for (int i = 0; i <= 1800; ++i) {
    const double t = i / 600.0;
    const auto got = gltf::evaluate(out.track, t);
    const auto want = Analytic().at(t);
    worst = std::max(worst, std::hypot(got[0] - want[0], got[1] - want[1], got[2] - want[2]));
  }
  EXPECT_LE(worst, s.tolerance);
  EXPECT_LE(out.max_deviation, s.tolerance);
  // A linear curve needs ~ sqrt(max|x''| / 8 / tol) * T ~ 300 samples at this tolerance; cubic far fewer.
  EXPECT_LT(out.track.key_count(), 40);
  for (double k : orig.times) EXPECT_NE(std::find(out.track.times.begin(), out.track.times.end(), k), out.track.times.end());
}

// Counts the times it is evaluated at.
class Counted final : public TrackModel {
 public:
  mutable long long points = 0;
  int components() const override { return 3; }
  void evaluate(const std::vector<double>& times, std::vector<double>* v, std::vector<double>* r) const override {
    points += static_cast<long long>(times.size());
    Analytic().evaluate(times, v, r);
  }
};

// A Hermite piece depends on its two knots alone, so refinement tests each piece once: the first knots,
// each split's mid, and kCubicTestPoints per piece ever made (the first ones and two per split). Retesting
// every piece every pass costs a factor of the pass count more.
TEST(SampleTrack, CubicRefinementTestsEachPieceOnce) {
  const gltf::Track orig = keys_at({0, 1, 2, 3});
  NodeSettings s;
  s.output = OutputMode::cubic;
  s.tolerance = 1e-7;
  const Counted model;
  const Sampled out = sample_track(orig, model, s, false);
  ASSERT_TRUE(out.finite);
  const long long first = 4, splits = out.track.key_count() - first;
  ASSERT_GT(splits, 100);
  EXPECT_EQ(model.points, first + splits + kCubicTestPoints * (first - 1 + 2 * splits));
  EXPECT_LE(out.max_deviation, s.tolerance);
}

TEST(SampleTrack, StepStaysStepWhenResampled) {
  const gltf::Track orig = keys_at({0, 0.5, 1}, gltf::Interpolation::step);
  class Original final : public TrackModel {
   public:
    explicit Original(const gltf::Track& t) : t_(t) {}
    int components() const override { return 3; }
    void evaluate(const std::vector<double>& times, std::vector<double>* v, std::vector<double>*) const override {
      v->clear();
      for (double t : times) {
        const auto x = gltf::evaluate(t_, t);
        v->insert(v->end(), x.begin(), x.end());
      }
    }
    const gltf::Track& t_;
  };
  NodeSettings s;
  s.fps = 10;
  const Sampled out = sample_track(orig, Original(orig), s, true);
  EXPECT_EQ(out.track.interpolation, gltf::Interpolation::step);
  EXPECT_EQ(out.track.key_count(), 11);
  // t = 0.3 holds the key at 0 exactly (float32).
  EXPECT_EQ(out.track.values[3 * 3 + 1], static_cast<double>(static_cast<float>(orig.values[1])));
}

TEST(SampleTrack, NonFiniteModelIsReported) {
  class Bad final : public TrackModel {
   public:
    int components() const override { return 3; }
    void evaluate(const std::vector<double>& times, std::vector<double>* v, std::vector<double>* r) const override {
      v->assign(3 * times.size(), std::nan(""));
      if (r) r->assign(3 * times.size(), 0.0);
    }
  };
  NodeSettings s;
  EXPECT_FALSE(sample_track(keys_at({0, 1}), Bad(), s, false).finite);
  s.output = OutputMode::cubic;
  EXPECT_FALSE(sample_track(keys_at({0, 1}), Bad(), s, false).finite);
}

// Regression: keys near FLT_MAX are valid, but a fitted curve beyond them overflowed
// float32 and the writer blamed the file (exit 2). A curve float32 cannot hold is reported like a
// non-finite one, so the track falls back.
TEST(SampleTrack, CurveBeyondFloat32IsReportedNotWritten) {
  class Huge final : public TrackModel {
   public:
    int components() const override { return 3; }
    void evaluate(const std::vector<double>& times, std::vector<double>* v, std::vector<double>* r) const override {
      v->assign(3 * times.size(), 3.5e38);  // finite in double, inf in float32
      if (r) r->assign(3 * times.size(), 0.0);
    }
  };
  NodeSettings s;
  EXPECT_FALSE(sample_track(keys_at({0, 1}), Huge(), s, false).finite);
  s.output = OutputMode::cubic;
  EXPECT_FALSE(sample_track(keys_at({0, 1}), Huge(), s, false).finite);
}

// Regression: an unreachable tolerance (1e-12 from node extras) wrote 49,153 keys for a 4-key
// track (1.09 GB), reported ok with a deviation above the tolerance. Refinement stops at --max-samples and
// at kMaxCubicDepth halvings, and says how far it got.
TEST(SampleTrack, UnreachableCubicToleranceStopsAtTheCaps) {
  const gltf::Track orig = keys_at({0, 1, 2, 3});
  NodeSettings s;
  s.output = OutputMode::cubic;
  s.tolerance = 1e-12;  // below float32 resolution of the values: unreachable
  const Sampled capped = sample_track(orig, Analytic(), s, false, 100);
  ASSERT_TRUE(capped.finite);
  EXPECT_LE(capped.track.key_count(), 100);
  EXPECT_GT(capped.track.key_count(), 50);
  EXPECT_GT(capped.max_deviation, s.tolerance);
  // The reported deviation is the written curve's, measured independently at the test points' density.
  double worst = 0;
  const auto& t = capped.track.times;
  for (size_t i = 0; i + 1 < t.size(); ++i)
    for (int j = 1; j <= kCubicTestPoints; ++j) {
      const double x = t[i] + (t[i + 1] - t[i]) * j / (kCubicTestPoints + 1);
      const auto got = gltf::evaluate(capped.track, x);
      const auto want = Analytic().at(x);
      worst = std::max(worst, std::hypot(got[0] - want[0], got[1] - want[1], got[2] - want[2]));
    }
  EXPECT_NEAR(capped.max_deviation, worst, 1e-9);
  // Without a sample cap the depth cap bounds it: at most 2^kMaxCubicDepth pieces per key interval.
  const Sampled deep = sample_track(orig, Analytic(), s, false, 1LL << 40);
  EXPECT_LE(deep.track.key_count(), 3 * (1 << kMaxCubicDepth) + 1);
  EXPECT_GT(deep.max_deviation, s.tolerance);
}

}  // namespace
}  // namespace pinnbake::bake
