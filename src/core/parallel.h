// Runs fn(0) ... fn(count - 1) on up to `jobs` threads. Work is handed out by an atomic counter and
// each call writes only its own result slot, so results never depend on the thread count or timing.
// The first exception (lowest index) is rethrown after every thread has stopped. One job runs on the
// calling thread.
//
// keep_heap() sets the process's malloc policy for baking (the CLI calls it first): freed memory is
// never trimmed or unmapped, because a fit allocates and frees the same buffers at every evaluation and
// every page given back faults in again (~30 us each on small VMs). heap_on_huge_page() then puts the top
// of the main arena, where the next allocations are carved, on a 2 MiB transparent huge page: one fault
// for the first 2 MiB of a bake's heap instead of one per 4 KiB page (appendix A: 424 -> 208 faults).
// Best effort: with no huge page to have, the heap is as before; glibc's malloc only (not under ASan), and
// false when it did nothing.
#pragma once

#include <functional>

namespace pinnbake {

int hardware_jobs();  // std::thread::hardware_concurrency(), at least 1
void parallel_for(int jobs, int count, const std::function<void(int)>& fn);
void keep_heap();
bool heap_on_huge_page();  // false: nothing done

}  // namespace pinnbake
