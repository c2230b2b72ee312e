// nn/parallel.h: ParallelParts covers [0, n) once in contiguous static parts, nests
// serially, keeps the scope's thread count, and ThreadScope turns the pool's polling on for
// its duration only; the pool still propagates exceptions with polling on.
#include "nn/parallel.h"

#include <gtest/gtest.h>

#include <atomic>
#include <stdexcept>
#include <vector>

#include "core/thread_pool.h"

using namespace iwm::nn;

TEST(NnParallel, PartsCoverRangeOnceAndNestSerially) {
  iwm::SetGlobalThreads(2);
  ThreadScope ts(2);
  EXPECT_EQ(AgentThreads(), 2);
  EXPECT_GT(iwm::GlobalPool().spin_micros(), 0);
  std::vector<int> hits(1000, 0);
  std::vector<int64_t> begins(2, -1), ends(2, -1);
  std::atomic<int> nested_parts{0};
  ParallelParts(1000, 32, [&](int part, int64_t b, int64_t e) {
    begins[part] = b;
    ends[part] = e;
    for (int64_t i = b; i < e; ++i) ++hits[i];
    EXPECT_EQ(PartsFor(1000, 1), 1);  // inside a part everything is serial
    ParallelParts(10, 1, [&](int p, int64_t, int64_t) { nested_parts += p == 0 ? 1 : 100; });
  });
  for (int h : hits) EXPECT_EQ(h, 1);
  EXPECT_EQ(begins[0], 0);
  EXPECT_EQ(ends[0], 500);
  EXPECT_EQ(begins[1], 500);
  EXPECT_EQ(ends[1], 1000);
  EXPECT_EQ(nested_parts.load(), 2);  // one serial part per outer part
  // Below min_items per part: one part on the calling thread.
  int parts = 0;
  ParallelParts(40, 32, [&](int, int64_t, int64_t) { ++parts; });
  EXPECT_EQ(parts, 1);
}

TEST(NnParallel, ScopeRestoresThreadsAndPolling) {
  iwm::SetGlobalThreads(2);
  const int spin0 = iwm::GlobalPool().spin_micros();
  {
    ThreadScope one(1);
    EXPECT_EQ(AgentThreads(), 1);
    EXPECT_EQ(PartsFor(1000, 1), 1);
    {
      ThreadScope two(2);
      EXPECT_EQ(AgentThreads(), 2);
    }
    EXPECT_EQ(AgentThreads(), 1);
  }
  EXPECT_EQ(iwm::GlobalPool().spin_micros(), spin0);
  EXPECT_EQ(AgentThreads(), iwm::GlobalThreads());
}

TEST(NnParallel, ExceptionsPropagateWithPolling) {
  iwm::SetGlobalThreads(2);
  ThreadScope ts(2);
  EXPECT_THROW(ParallelParts(100, 1,
                             [&](int part, int64_t, int64_t) {
                               if (part == 1) throw std::runtime_error("part 1");
                             }),
               std::runtime_error);
  int sum = 0;  // the pool is usable afterwards
  std::vector<int> v(2, 0);
  ParallelParts(100, 1, [&](int part, int64_t b, int64_t e) { v[part] = int(e - b); });
  for (int x : v) sum += x;
  EXPECT_EQ(sum, 100);
  // A throw from part 0 (the calling thread) must not leave the caller marked as inside a
  // part: its later calls would silently run on one thread.
  EXPECT_THROW(ParallelParts(100, 1,
                             [&](int part, int64_t, int64_t) {
                               if (part == 0) throw std::runtime_error("part 0");
                             }),
               std::runtime_error);
  EXPECT_EQ(PartsFor(100, 1), 2);
}
