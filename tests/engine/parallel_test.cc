// RunOnAllCores: every task exactly once, from many callers at once.
#include "server/engine/parallel.h"

#include <gtest/gtest.h>

#include <atomic>
#include <thread>
#include <vector>

namespace relight::engine {
namespace {

TEST(RunOnAllCoresTest, RunsEveryTaskOnceForConcurrentCallers) {
  constexpr int kCallers = 6, kRounds = 200;
  std::vector<std::thread> callers;
  std::atomic<int> wrong{0};
  for (int c = 0; c < kCallers; ++c) {
    callers.emplace_back([&, c] {
      for (int round = 0; round < kRounds; ++round) {
        const int count = 1 + (round + c) % 7;
        std::vector<std::atomic<int>> hits(static_cast<std::size_t>(count));
        RunOnAllCores(count, [&](int i) { hits[static_cast<std::size_t>(i)].fetch_add(1); });
        for (auto& h : hits) wrong += h.load() != 1;  // all done by the time it returns
      }
    });
  }
  for (auto& t : callers) t.join();
  EXPECT_EQ(wrong.load(), 0);
  RunOnAllCores(0, [&](int) { wrong = 1; });
  EXPECT_EQ(wrong.load(), 0);
}

}  // namespace
}  // namespace relight::engine
