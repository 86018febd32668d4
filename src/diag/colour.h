// The one colour map of the diagnostics (SVG plots, PNG waterfalls): viridis, perceptually uniform and
// colour-blind safe. matplotlib's table at u = 0, 0.1, ..., 1, linear in between (the map is nearly linear
// at this step).
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <iterator>

namespace pinnbake::diag {

inline constexpr std::array<unsigned char, 3> kViridisStops[] = {
    {68, 1, 84},   {72, 36, 117},  {65, 68, 135},  {53, 95, 141},  {42, 120, 142}, {33, 145, 140},
    {34, 168, 132}, {68, 191, 112}, {122, 209, 81}, {189, 223, 38}, {253, 231, 37}};

// u in [0, 1], clamped; NaN gives the bottom colour.
inline std::array<unsigned char, 3> viridis(double u) {
  constexpr int n = static_cast<int>(std::size(kViridisStops)) - 1;
  const double x = std::clamp(std::isnan(u) ? 0.0 : u, 0.0, 1.0) * n;
  const int i = std::min(static_cast<int>(x), n - 1);
  const double f = x - i;
  std::array<unsigned char, 3> out{};
  for (std::size_t k = 0; k < 3; ++k)
    out[k] = static_cast<unsigned char>(std::lround(kViridisStops[i][k] * (1 - f) + kViridisStops[i + 1][k] * f));
  return out;
}

}  // namespace pinnbake::diag
