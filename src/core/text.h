// Small shared formatting and sampling helpers: one printf'd number for tables and labels, and the
// platform-independent uniform deviate the seeded parts of pinnbake draw from (std distributions differ
// between standard libraries, so their bytes would too).
#pragma once

#include <cstdint>
#include <cstdio>
#include <random>
#include <string>

namespace pinnbake {

// One double through a printf format: format_number("%.3g", 0.000761) == "0.000761".
inline std::string format_number(const char* printf_format, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, printf_format, v);
  return buf;
}

// Uniform in [0, 1) with 53 random bits, the same on every platform.
inline double uniform01(std::mt19937_64& g) { return static_cast<double>(g() >> 11) * 0x1.0p-53; }

}  // namespace pinnbake
