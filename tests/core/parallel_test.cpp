#include "core/parallel.h"

#include <gtest/gtest.h>

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace pinnbake {
namespace {

TEST(ParallelFor, EveryIndexRunsOnceWhateverTheJobCount) {
  for (int jobs : {1, 2, 7, 64}) {
    std::vector<std::atomic<int>> hits(100);
    parallel_for(jobs, 100, [&](int i) { hits[static_cast<size_t>(i)]++; });
    for (int i = 0; i < 100; ++i) EXPECT_EQ(hits[static_cast<size_t>(i)].load(), 1) << jobs << " " << i;
  }
  parallel_for(2, 0, [](int) { FAIL(); });
}

TEST(ParallelFor, RethrowsTheLowestFailingIndexAfterAllFinished) {
  std::atomic<int> ran{0};
  try {
    parallel_for(2, 50, [&](int i) {
      ++ran;
      if (i == 30 || i == 10) throw std::runtime_error("index " + std::to_string(i));
    });
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()), "index 10");
  }
  EXPECT_EQ(ran.load(), 50);
}

struct HeapRun {
  long faults = -1;      // of 1 MiB of fresh heap, written
  long huge_kb = -1;     // the process's anonymous huge pages then (AnonHugePages, smaps_rollup)
  bool arranged = false;  // heap_on_huge_page() said it put the heap's top on the page
};

long anon_huge_kb() {
  std::ifstream in("/proc/self/smaps_rollup");
  std::string key;
  long kb = 0;
  while (in >> key)
    if (key == "AnonHugePages:" && in >> kb) return kb;
  return 0;
}

// 1 MiB of fresh heap, written and freed, in a forked child (its own copy of the heap): with keep_heap()'s
// policy, after heap_on_huge_page() too when asked.
HeapRun heap_run(bool huge_page) {
  int fds[2];
  if (::pipe(fds) != 0) return {};
  const pid_t pid = ::fork();
  if (pid == 0) {
    keep_heap();
    const bool arranged = huge_page && heap_on_huge_page();
    rusage before{}, after{};
    ::getrusage(RUSAGE_SELF, &before);
    std::vector<char*> blocks;
    for (int i = 0; i < 16; ++i) {
      blocks.push_back(static_cast<char*>(std::malloc(64 << 10)));
      std::memset(blocks.back(), 1, 64 << 10);
    }
    ::getrusage(RUSAGE_SELF, &after);
    const HeapRun r{after.ru_minflt - before.ru_minflt, anon_huge_kb(), arranged};
    for (char* b : blocks) std::free(b);
    const ssize_t n = ::write(fds[1], &r, sizeof r);
    ::_exit(n == sizeof r ? 0 : 1);
  }
  ::close(fds[1]);
  HeapRun r;
  if (::read(fds[0], &r, sizeof r) != sizeof r) r = {};
  ::close(fds[0]);
  int status = 0;
  ::waitpid(pid, &status, 0);
  return r;
}

// The bake's heap starts on one transparent huge page: the process's allocations fault it in once instead
// of a page (~10 us on these VMs) at a time; appendix A's bake went from 424 to 208 faults.
TEST(HeapOnHugePage, TheNextMebibyteOfHeapFaultsInOnce) {
  std::ifstream thp("/sys/kernel/mm/transparent_hugepage/enabled");
  std::string modes((std::istreambuf_iterator<char>(thp)), std::istreambuf_iterator<char>());
  if (modes.find("[never]") != std::string::npos || modes.empty())
    GTEST_SKIP() << "transparent huge pages are off on this machine";
  const HeapRun small = heap_run(false), huge = heap_run(true);
  if (!huge.arranged) GTEST_SKIP() << "heap_on_huge_page() does nothing here (not glibc's malloc, or no THP)";
  ASSERT_GE(small.faults, 200) << "the control should fault in each of the 256 pages";
  // The kernel may have no free huge page to give (then the heap faults in small pages, as without).
  if (huge.huge_kb < 2048) GTEST_SKIP() << "the kernel gave no huge page (AnonHugePages " << huge.huge_kb << " kB)";
  EXPECT_LE(huge.faults, 16) << "against " << small.faults << " without the huge page";
}

}  // namespace
}  // namespace pinnbake
