#include "bake/sample.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "gltf/evaluate.h"
#include "physics/torsion.h"

namespace pinnbake::bake {

namespace {


// Keeps times whose float32 value increases strictly; a key time wins over a frame it collides with.
std::vector<double> float_distinct(const std::vector<std::pair<double, bool>>& sorted) {
  std::vector<double> out;
  std::vector<bool> is_key;
  for (const auto& [t, key] : sorted) {
    const double ft = gltf::as_float32(t);
    if (!out.empty() && ft <= out.back()) {
      if (key && !is_key.back()) {
        out.back() = ft;
        is_key.back() = true;
      }
      continue;
    }
    out.push_back(ft);
    is_key.push_back(key);
  }
  return out;
}

// Finite in float32 as the file stores it: a double past FLT_MAX is finite but becomes inf when written.
bool all_finite(const std::vector<double>& v) {
  return std::all_of(v.begin(), v.end(), [](double x) { return std::abs(x) <= std::numeric_limits<float>::max(); });
}

std::vector<double> rounded(std::vector<double> v) {
  for (double& x : v) x = gltf::as_float32(x);
  return v;
}

double distance(const double* a, const double* b, int n) {
  double s = 0;
  for (int i = 0; i < n; ++i) s += (a[i] - b[i]) * (a[i] - b[i]);
  return std::sqrt(s);
}

}  // namespace

double value_distance(gltf::Path path, const double* a, const double* b, int n) {
  if (path == gltf::Path::rotation && n == 4) return physics::rotation_angle(physics::from_xyzw(a), physics::from_xyzw(b));
  return distance(a, b, n);
}

Deviation measure_deviation(const gltf::Track& original, const gltf::Track& written) {
  const size_t c = static_cast<size_t>(original.components);
  const std::vector<double> times = sample_times(original.times, deviation_fps(original.times));
  std::vector<double> a(times.size() * c), b(c);
  Deviation d;
  for (size_t i = 0; i < times.size(); ++i) {
    gltf::evaluate(original, times[i], &a[i * c]);
    gltf::evaluate(written, times[i], b.data());
    d.max = std::max(d.max, value_distance(original.path, &a[i * c], b.data(), original.components));
  }
  const size_t n = times.size(), stride = std::max<size_t>(1, (n + kExtentSamples - 1) / kExtentSamples);
  for (size_t i = 0; i < n; i += stride)
    for (size_t j = i + stride; j < n; j += stride)
      d.extent = std::max(d.extent, value_distance(original.path, &a[i * c], &a[j * c], original.components));
  // The last sample (a key) is always one of them.
  for (size_t i = 0; i + 1 < n; i += stride)
    d.extent = std::max(d.extent, value_distance(original.path, &a[i * c], &a[(n - 1) * c], original.components));
  return d;
}

std::vector<double> sample_times(const std::vector<double>& key_times, double fps) {
  const double t0 = key_times.front(), t1 = key_times.back();
  std::vector<std::pair<double, bool>> all;
  for (double t : key_times) all.emplace_back(t, true);
  const double gap = kMinFrameGap / fps;
  // Frame numbers stay doubles: a key time far from 0 (glTF allows up to FLT_MAX seconds) puts them past
  // what a long long holds, even when the range itself has few frames.
  const double f0 = std::ceil(t0 * fps - kMinFrameGap), f1 = std::floor(t1 * fps + kMinFrameGap);
  const double frames = f1 >= f0 ? f1 - f0 + 1 : 0;
  if (!(frames <= kMaxSampleFrames))
    throw std::length_error("sample_times: " + std::to_string(frames) + " frames exceed kMaxSampleFrames");
  size_t next_key = 0;
  for (long long k = 0; k < static_cast<long long>(frames); ++k) {
    const double t = (f0 + static_cast<double>(k)) / fps;
    if (t < t0 || t > t1) continue;
    while (next_key < key_times.size() && key_times[next_key] < t - gap) ++next_key;
    if (next_key < key_times.size() && std::abs(key_times[next_key] - t) <= gap) continue;
    all.emplace_back(t, false);
  }
  std::sort(all.begin(), all.end());
  return float_distinct(all);
}

double deviation_fps(const std::vector<double>& key_times) {
  const double range = key_times.back() - key_times.front();
  return range * kDeviationFps <= kMaxDeviationFrames ? kDeviationFps : kMaxDeviationFrames / range;
}

Sampled sample_track(const gltf::Track& original, const TrackModel& model, const NodeSettings& settings,
                     bool keep_step, long long max_samples) {
  Sampled out;
  gltf::Track& t = out.track;
  t.animation = original.animation;
  t.channel = original.channel;
  t.sampler = original.sampler;
  t.node = original.node;
  t.path = original.path;
  t.components = original.components;
  const int c = original.components;
  const bool step = keep_step && original.interpolation == gltf::Interpolation::step;

  if (step || settings.output == OutputMode::linear) {
    t.interpolation = step ? gltf::Interpolation::step : gltf::Interpolation::linear;
    t.times = sample_times(original.times, settings.fps);
    model.evaluate(t.times, &t.values, nullptr);
    out.finite = all_finite(t.values);
    t.values = rounded(std::move(t.values));
    return out;
  }

  // cubic: refine knots until the played curve is within tolerance of the model.
  t.interpolation = gltf::Interpolation::cubic;
  std::vector<std::pair<double, bool>> keys;
  for (double k : original.times) keys.emplace_back(k, true);
  std::vector<double> knots = float_distinct(keys);
  // A Hermite piece depends on its two knots alone, so a piece within tolerance (or that may not be split)
  // stays settled and is never tested again: each pass tests and evaluates only the new pieces and knots.
  std::vector<double> values, rates, mid_values, mid_rates;
  model.evaluate(knots, &values, &rates);
  std::vector<char> settled(knots.size() - 1, 0);
  std::vector<double> test_times, want, got(static_cast<size_t>(c));
  const auto cz = static_cast<size_t>(c);
  for (int pass = 0;; ++pass) {
    if (!all_finite(values) || !all_finite(rates)) {
      out.finite = false;
      return out;
    }
    t.times = knots;
    t.values = rounded(values);
    t.out_tangents = rounded(rates);
    t.in_tangents = t.out_tangents;
    test_times.clear();
    for (size_t i = 0; i + 1 < knots.size(); ++i)
      if (!settled[i])
        for (int j = 1; j <= kCubicTestPoints; ++j)
          test_times.push_back(knots[i] + (knots[i + 1] - knots[i]) * j / (kCubicTestPoints + 1));
    if (test_times.empty()) break;
    model.evaluate(test_times, &want, nullptr);
    if (!all_finite(want)) {
      out.finite = false;
      return out;
    }
    // Each pass halves a piece at most once, so the pass count is every piece's depth bound.
    const bool deeper = pass < kMaxCubicDepth;
    long long budget = max_samples - static_cast<long long>(knots.size());  // new knots this pass may add
    std::vector<double> mids;
    std::vector<size_t> split;  // pieces halved this pass, ascending
    size_t s = 0;               // test point index
    for (size_t i = 0; i + 1 < knots.size(); ++i) {
      if (settled[i]) continue;
      double worst = 0;
      for (int j = 0; j < kCubicTestPoints; ++j, ++s) {
        gltf::evaluate(t, test_times[s], got.data());
        worst = std::max(worst, value_distance(t.path, got.data(), &want[s * cz], c));
      }
      const double mid = gltf::as_float32(0.5 * (knots[i] + knots[i + 1]));
      const bool can_split = knots[i + 1] - knots[i] > kMinCubicInterval && mid > knots[i] && mid < knots[i + 1];
      if (worst > settings.tolerance && can_split && deeper && budget > 0) {
        mids.push_back(mid);
        split.push_back(i);
        --budget;
      } else {
        settled[i] = 1;
        out.max_deviation = std::max(out.max_deviation, worst);
      }
    }
    if (mids.empty()) break;
    model.evaluate(mids, &mid_values, &mid_rates);
    // Merge the halves in: knot i of a split piece is followed by its mid, both halves unsettled.
    std::vector<double> k2, v2, r2;
    std::vector<char> s2;
    k2.reserve(knots.size() + mids.size());
    size_t m = 0;
    for (size_t i = 0; i < knots.size(); ++i) {
      k2.push_back(knots[i]);
      v2.insert(v2.end(), values.begin() + i * cz, values.begin() + (i + 1) * cz);
      r2.insert(r2.end(), rates.begin() + i * cz, rates.begin() + (i + 1) * cz);
      if (i + 1 == knots.size()) break;
      if (m < split.size() && split[m] == i) {
        k2.push_back(mids[m]);
        v2.insert(v2.end(), mid_values.begin() + m * cz, mid_values.begin() + (m + 1) * cz);
        r2.insert(r2.end(), mid_rates.begin() + m * cz, mid_rates.begin() + (m + 1) * cz);
        s2.insert(s2.end(), {0, 0});
        ++m;
      } else {
        s2.push_back(settled[i]);
      }
    }
    knots = std::move(k2);
    values = std::move(v2);
    rates = std::move(r2);
    settled = std::move(s2);
  }
  return out;
}

}  // namespace pinnbake::bake
