#include "core/parallel.h"

#include <gtest/gtest.h>

#include <atomic>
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

}  // namespace
}  // namespace pinnbake
