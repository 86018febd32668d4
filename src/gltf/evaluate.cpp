#include "gltf/evaluate.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace pinnbake::gltf {

namespace {

// Below this angle (radians) between two unit quaternions sin(theta) is too small to divide by; the
// lerp used instead differs from slerp by O(theta^2), far below float resolution.
constexpr double min_slerp_angle = 1e-9;

void normalize4(double* q) {
  const double len = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  // A zero quaternion (e.g. an accessor without data) has no direction to keep.
  if (len > 0.0)
    for (int i = 0; i < 4; ++i) q[i] /= len;
}

// glTF 2.0 Appendix C slerp, on the shortest path (the second key is negated when dot < 0).
void slerp(const double* q0, const double* q1_in, double s, double* out) {
  double q1[4];
  double dot = 0.0;
  for (int i = 0; i < 4; ++i) dot += q0[i] * q1_in[i];
  const double sign = dot < 0.0 ? -1.0 : 1.0;
  for (int i = 0; i < 4; ++i) q1[i] = sign * q1_in[i];
  // The angle from |q0 - q1| and |q0 + q1| stays accurate for nearly identical keys, where acos(dot)
  // loses half the digits.
  double diff = 0.0, sum = 0.0;
  for (int i = 0; i < 4; ++i) {
    diff += (q0[i] - q1[i]) * (q0[i] - q1[i]);
    sum += (q0[i] + q1[i]) * (q0[i] + q1[i]);
  }
  const double theta = 2.0 * std::atan2(std::sqrt(diff), std::sqrt(sum));
  if (theta < min_slerp_angle) {
    // Not normalised: slerp keeps the keys' own length (stored keys are unit only to within the
    // validator's tolerance), and a key time must give back the stored key exactly.
    for (int i = 0; i < 4; ++i) out[i] = (1.0 - s) * q0[i] + s * q1[i];
    return;
  }
  const double sin_theta = std::sin(theta);
  const double a = std::sin((1.0 - s) * theta) / sin_theta;
  const double b = std::sin(s * theta) / sin_theta;
  for (int i = 0; i < 4; ++i) out[i] = a * q0[i] + b * q1[i];
}

}  // namespace

void evaluate(const Track& track, double t, double* out) {
  const std::size_t n = track.times.size();
  const std::size_t c = static_cast<std::size_t>(track.components);
  if (n == 0 || track.components <= 0 || track.values.size() != n * c)
    fail(Exit::bad_input, track.where() + ": cannot evaluate a track without consistent keys");
  const bool cubic = track.interpolation == Interpolation::cubic;
  if (cubic && (track.in_tangents.size() != n * c || track.out_tangents.size() != n * c))
    fail(Exit::bad_input, track.where() + ": CUBICSPLINE track without tangents for every key");

  const double* v = track.values.data();
  // Clamp outside the key range; !(t > first) also sends NaN to the first key instead of nowhere.
  if (n == 1 || !(t > track.times.front())) {
    std::copy_n(v, c, out);
    return;
  }
  if (t >= track.times.back()) {
    std::copy_n(v + (n - 1) * c, c, out);
    return;
  }
  // k: the last key with time <= t; t < times[k + 1] strictly, so the interval is never empty.
  const std::size_t k =
      static_cast<std::size_t>(std::upper_bound(track.times.begin(), track.times.end(), t) - track.times.begin()) - 1;
  const double t0 = track.times[k], t1 = track.times[k + 1];
  const double td = t1 - t0;
  const double s = (t - t0) / td;
  const double* v0 = v + k * c;
  const double* v1 = v + (k + 1) * c;

  switch (track.interpolation) {
    case Interpolation::step: std::copy_n(v0, c, out); return;
    case Interpolation::linear:
      if (track.path == Path::rotation && c == 4) {
        slerp(v0, v1, s, out);
      } else {
        for (std::size_t i = 0; i < c; ++i) out[i] = (1.0 - s) * v0[i] + s * v1[i];
      }
      return;
    case Interpolation::cubic: {
      const double s2 = s * s, s3 = s2 * s;
      const double h00 = 2 * s3 - 3 * s2 + 1, h10 = s3 - 2 * s2 + s, h01 = -2 * s3 + 3 * s2, h11 = s3 - s2;
      const double* b0 = track.out_tangents.data() + k * c;      // out-tangent of key k
      const double* a1 = track.in_tangents.data() + (k + 1) * c;  // in-tangent of key k + 1
      for (std::size_t i = 0; i < c; ++i) out[i] = h00 * v0[i] + h10 * td * b0[i] + h01 * v1[i] + h11 * td * a1[i];
      if (track.path == Path::rotation && c == 4) normalize4(out);
      return;
    }
  }
}

std::vector<double> evaluate(const Track& track, double t) {
  std::vector<double> out(static_cast<std::size_t>(std::max(track.components, 0)));
  evaluate(track, t, out.data());
  return out;
}

}  // namespace pinnbake::gltf
