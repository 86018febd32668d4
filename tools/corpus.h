// A seeded corpus of keyed tracks that lie on no single spring, for judging trained fits against the
// oracle (fit/oracle.h): the tests take a few, bench/train_bench.cpp bakes them all. Generated in memory
// from the seed (the same tracks on every machine: a hand-rolled generator, no std distributions).
//
// Kinds (translation): two springs superposed, hand-placed paths, a damped spring pushed off its path,
// a path under gravity, CUBICSPLINE keys (position and tangent at every key), and a spring about an
// unknown anchor (learned). 3 to 40 keys at irregular times over 0.5 to 10 s. Rotation tracks give keys of
// the rotation vector (the torsional spring's unknown) the same way, in radians.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "fit/problem.h"
#include "fit/settings.h"

namespace pinnbake::corpus {

// splitmix64: portable, seeded, uniform doubles in [0, 1).
class Rng {
 public:
  explicit Rng(std::uint64_t seed) : s_(seed) {}
  std::uint64_t next() {
    std::uint64_t z = (s_ += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  double uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }
  double uniform(double a, double b) { return a + (b - a) * uniform(); }
  int integer(int lo, int hi) { return lo + static_cast<int>(uniform() * (hi - lo + 1)); }  // [lo, hi]
  Eigen::Vector3d vec(double r) { return Eigen::Vector3d(uniform(-r, r), uniform(-r, r), uniform(-r, r)); }

 private:
  std::uint64_t s_;
};

enum class Kind { two_springs, hand_placed, damped, gravity, cubicspline, anchor };
inline const char* to_string(Kind k) {
  switch (k) {
    case Kind::two_springs: return "two-springs";
    case Kind::hand_placed: return "hand-placed";
    case Kind::damped: return "damped";
    case Kind::gravity: return "gravity";
    case Kind::cubicspline: return "cubicspline";
    case Kind::anchor: return "anchor";
  }
  return "?";
}

struct Track {
  std::string name;
  Kind kind = Kind::two_springs;
  bool rotation = false;
  fit::Problem problem;
  std::array<double, 3> gravity{0, 0, 0};
  bool learn_anchor = false;
};

// One damped oscillation per axis about `center`: c + e^{-z w t} (A cos(wd t) + B sin(wd t)).
struct Wave {
  double w = 1, z = 0;
  Eigen::Vector3d A = Eigen::Vector3d::Zero(), B = Eigen::Vector3d::Zero();
  Eigen::Vector3d at(double t) const {
    const double wd = w * std::sqrt(1 - z * z), e = std::exp(-z * w * t);
    return e * (A * std::cos(wd * t) + B * std::sin(wd * t));
  }
  Eigen::Vector3d rate(double t) const { return (at(t + 1e-6) - at(t - 1e-6)) / 2e-6; }
};

inline Wave random_wave(Rng& r, double duration, double amplitude, double max_zeta) {
  Wave w;
  // 0.3 to 3 periods over the clip.
  w.w = 2 * 3.14159265358979 * r.uniform(0.3, 3.0) / duration;
  w.z = r.uniform(0, max_zeta);
  w.A = r.vec(amplitude);
  w.B = r.vec(amplitude);
  return w;
}

// Irregular key times: 0, duration and keys - 2 times between them at least a fortieth of the mean gap apart.
inline std::vector<double> key_times(Rng& r, int keys, double duration) {
  std::vector<double> gaps;
  double total = 0;
  for (int i = 0; i + 1 < keys; ++i) gaps.push_back(r.uniform(0.4, 1.6)), total += gaps.back();
  std::vector<double> t{0};
  for (double g : gaps) t.push_back(t.back() + g / total * duration);
  t.back() = duration;
  return t;
}

// The ranges a track's key count and duration are drawn from.
struct Shape {
  int min_keys = 3, max_keys = 40;
  double min_duration = 0.5, max_duration = 10;
};

inline Track make_track(Kind kind, std::uint64_t seed, bool rotation, const Shape& shape = {}) {
  Rng r(seed * 0x100000001B3ull + static_cast<std::uint64_t>(kind) + (rotation ? 977 : 0));
  Track tr;
  tr.kind = kind;
  tr.rotation = rotation;
  tr.name = std::string(rotation ? "rot-" : "") + to_string(kind) + "-" + std::to_string(seed);
  const double duration = r.uniform(shape.min_duration, shape.max_duration);
  const int keys = r.integer(shape.min_keys, shape.max_keys);
  // Rotation vectors stay below pi / 2 rad from the rest pose; positions are in metres, around an offset.
  const double amplitude = rotation ? r.uniform(0.1, 0.7) : r.uniform(0.05, 3);
  const Eigen::Vector3d offset = rotation ? Eigen::Vector3d::Zero() : r.vec(2);
  const std::vector<double> times = key_times(r, keys, duration);
  const Wave a = random_wave(r, duration, amplitude, 0.3), b = random_wave(r, duration, 0.4 * amplitude, 0.3);
  const Eigen::Vector3d g(0, rotation ? 0 : -9.81, 0);
  tr.problem.start = 0;
  tr.problem.end = duration;
  for (double t : times) {
    fit::Key k;
    k.time = t;
    switch (kind) {
      case Kind::two_springs: k.position = offset + a.at(t) + b.at(t); break;
      case Kind::hand_placed: k.position = offset + r.vec(amplitude); break;
      case Kind::damped: k.position = offset + a.at(t) + r.vec(0.05 * amplitude); break;
      case Kind::gravity:
        tr.gravity = {g[0], g[1], g[2]};
        k.position = offset + a.at(t) + 0.5 * g * t * t * r.uniform(0.2, 0.6);
        break;
      case Kind::cubicspline:
        k.position = offset + a.at(t) + b.at(t);
        k.velocity = a.rate(t) + b.rate(t) + r.vec(0.2 * amplitude / duration);
        break;
      case Kind::anchor:
        tr.learn_anchor = true;
        k.position = offset + a.at(t) + 0.3 * b.at(t);
        break;
    }
    tr.problem.keys.push_back(k);
  }
  return tr;
}

// count tracks per kind (translation) and rotation_count per kind of the rotation kinds (no gravity or
// anchor: the torsional spring has neither), seeds 1 ...
inline std::vector<Track> tracks(int count, int rotation_count) {
  std::vector<Track> out;
  for (Kind k : {Kind::two_springs, Kind::hand_placed, Kind::damped, Kind::gravity, Kind::cubicspline, Kind::anchor})
    for (int s = 1; s <= count; ++s) out.push_back(make_track(k, static_cast<std::uint64_t>(s), false));
  for (Kind k : {Kind::two_springs, Kind::hand_placed, Kind::damped, Kind::cubicspline})
    for (int s = 1; s <= rotation_count; ++s) out.push_back(make_track(k, static_cast<std::uint64_t>(s), true));
  return out;
}

// What animators key: two springs superposed, 6 to 8 keys at irregular times over 2 to 3.5 s (the
// corpus's two-springs kind spans 3 to 40 keys over 0.5 to 10 s). Named sparse-two-springs-<seed>.
constexpr Shape kSparseShape{6, 8, 2.0, 3.5};
inline std::vector<Track> sparse_tracks(int count) {
  std::vector<Track> out;
  for (int s = 1; s <= count; ++s) {
    out.push_back(make_track(Kind::two_springs, static_cast<std::uint64_t>(s), false, kSparseShape));
    out.back().name = "sparse-" + out.back().name;
  }
  return out;
}

}  // namespace pinnbake::corpus
