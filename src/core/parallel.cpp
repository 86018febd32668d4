#include "core/parallel.h"

#include <malloc.h>
#include <sys/mman.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <exception>
#include <thread>
#include <vector>

namespace pinnbake {

int hardware_jobs() { return std::max(1, static_cast<int>(std::thread::hardware_concurrency())); }

void parallel_for(int jobs, int count, const std::function<void(int)>& fn) {
  if (count <= 0) return;
  std::vector<std::exception_ptr> errors(static_cast<size_t>(count));
  std::atomic<int> next{0};
  auto worker = [&] {
    for (int i = next++; i < count; i = next++) {
      try {
        fn(i);
      } catch (...) {
        errors[static_cast<size_t>(i)] = std::current_exception();
      }
    }
  };
  const int threads = std::clamp(jobs, 1, count);
  if (threads == 1) {
    // No thread start, and the main arena's pages are already faulted in by the load. (Without
    // keep_heap() the main arena trims its top between fits: measured ~15 % slower fits.)
    worker();
  } else {
    std::vector<std::thread> pool;
    for (int t = 0; t < threads; ++t) pool.emplace_back(worker);
    for (std::thread& t : pool) t.join();
  }
  for (const std::exception_ptr& e : errors)
    if (e) std::rethrow_exception(e);
}

// GCC names AddressSanitizer by a macro, clang by a feature.
#if defined(__SANITIZE_ADDRESS__)
#define PINNBAKE_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define PINNBAKE_ASAN 1
#endif
#endif

bool heap_on_huge_page() {
#if !defined(PINNBAKE_ASAN) && defined(__GLIBC__) && defined(MADV_HUGEPAGE)
  constexpr std::uintptr_t kHuge = std::uintptr_t{2} << 20;  // x86-64's transparent huge page
  // With keep_heap()'s thresholds a block this size comes from the main arena's top, and goes back to it.
  char* block = static_cast<char*>(std::malloc(2 * kHuge));
  if (!block) return false;
  const std::uintptr_t start = reinterpret_cast<std::uintptr_t>(block);
  char* huge = reinterpret_cast<char*>((start + kHuge - 1) & ~(kHuge - 1));
  const std::size_t head = static_cast<std::size_t>(huge - block);
  if (head < 4096 || ::madvise(huge, kHuge, MADV_HUGEPAGE) != 0) {
    std::free(block);
    return false;
  }
  huge[0] = 0;  // one fault maps the whole page (a small page when none is free: no harm)
  // Keep the part below the page allocated (untouched, it costs no memory) and give the rest back: the
  // top of the arena, where the next allocations are carved, then starts at the huge page. glibc shrinks
  // in place; anything else is freed.
  void* kept = std::realloc(block, head - 64);
  if (kept == block) return true;
  std::free(kept);
#endif
  return false;
}

void keep_heap() {
  // Large fixed thresholds (not the dynamic defaults): no trim of an arena's top, and blocks up to
  // 256 MiB come from the arenas instead of a fresh mmap that faults in and is unmapped at free.
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  mallopt(M_MMAP_THRESHOLD, 256 << 20);
}

}  // namespace pinnbake
