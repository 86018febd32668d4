// Runs fn(0) ... fn(count - 1) on up to `jobs` threads. Work is handed out by an atomic counter and
// each call writes only its own result slot, so results never depend on the thread count or timing.
// The first exception (lowest index) is rethrown after every thread has stopped.
#pragma once

#include <functional>

namespace pinnbake {

int hardware_jobs();  // std::thread::hardware_concurrency(), at least 1
void parallel_for(int jobs, int count, const std::function<void(int)>& fn);

}  // namespace pinnbake
