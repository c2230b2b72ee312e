#include "core/thread_pool.h"

#include <gtest/gtest.h>

#include <atomic>
#include <numeric>
#include <set>

#include "core/error.h"
#include "core/rng.h"

namespace iwm {
namespace {

TEST(ThreadPool, VisitsEveryIndexOnce) {
  for (int threads : {1, 2, 3, 8}) {
    ThreadPool pool(threads);
    for (size_t n : {0u, 1u, 2u, 7u, 1000u}) {
      std::vector<std::atomic<int>> hits(n);
      pool.ParallelFor(n, [&](size_t i, int w) {
        ASSERT_GE(w, 0);
        ASSERT_LT(w, threads);
        hits[i]++;
      });
      for (size_t i = 0; i < n; ++i) EXPECT_EQ(hits[i].load(), 1) << threads << " " << n;
    }
  }
}

TEST(ThreadPool, UsesSeveralWorkers) {
  ThreadPool pool(2);
  std::mutex mu;
  std::set<int> workers;
  pool.ParallelFor(64, [&](size_t, int w) {
    std::lock_guard<std::mutex> lock(mu);
    workers.insert(w);
  });
  EXPECT_EQ(workers.size(), 2u);
}

// Per-index RNG streams make results independent of the thread count.
TEST(ThreadPool, ResultsIndependentOfThreadCount) {
  auto run = [](int threads) {
    ThreadPool pool(threads);
    std::vector<double> out(257);
    Rng root(123);
    pool.ParallelFor(out.size(), [&](size_t i, int) {
      Rng r = root.Split(i);
      double s = 0;
      for (int k = 0; k < 100; ++k) s += r.Normal();
      out[i] = s;
    });
    return out;
  };
  const auto a = run(1);
  EXPECT_EQ(a, run(2));
  EXPECT_EQ(a, run(5));
}

TEST(ThreadPool, PropagatesExceptionsAndStaysUsable) {
  ThreadPool pool(2);
  EXPECT_THROW(pool.ParallelFor(100,
                                [](size_t i, int) {
                                  if (i == 73) Fail("boom at ", i);
                                }),
               Error);
  std::atomic<int> count{0};
  pool.ParallelFor(10, [&](size_t, int) { count++; });
  EXPECT_EQ(count.load(), 10);
}

TEST(ThreadPool, NestedCallsRunSerially) {
  ThreadPool pool(2);
  std::atomic<int> count{0};
  pool.ParallelFor(4, [&](size_t, int) {
    pool.ParallelFor(5, [&](size_t, int w) {
      EXPECT_EQ(w, 0);
      count++;
    });
  });
  EXPECT_EQ(count.load(), 20);
}

TEST(ThreadPool, RunOnEachWorker) {
  ThreadPool pool(3);
  std::vector<int> seen(3, 0);
  pool.RunOnEachWorker([&](int w) { seen[w]++; });
  EXPECT_EQ(seen, std::vector<int>({1, 1, 1}));
}

TEST(ThreadPool, GlobalPoolResizes) {
  SetGlobalThreads(3);
  EXPECT_EQ(GlobalThreads(), 3);
  SetGlobalThreads(1);
  EXPECT_EQ(GlobalThreads(), 1);
  EXPECT_THROW(SetGlobalThreads(0), Error);
  EXPECT_THROW(ThreadPool(0), Error);
}

}  // namespace
}  // namespace iwm
