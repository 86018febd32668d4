// Wall-clock measurement for reports and budgets (never for results: fits are deterministic whatever the
// clock says, except where a budget in seconds was asked for).
#pragma once

#include <chrono>

namespace pinnbake {

using Clock = std::chrono::steady_clock;

// Seconds elapsed since `start`.
inline double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

}  // namespace pinnbake
