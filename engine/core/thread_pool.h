// ThreadPool: a fixed set of worker threads for data-parallel loops.
// ParallelFor(n, fn) calls fn(i, worker) for i in [0, n); worker is in [0, size()) and
// stable per thread, so callers keep per-worker scratch (an OSMesa context, buffers).
// Work is split into contiguous static blocks, so results never depend on timing.
// The calling thread takes part as worker 0. Exceptions from fn are rethrown in the
// caller (the first one). Calls from inside a running ParallelFor run serially.
// The process-wide pool has IWM_THREADS threads (default: hardware concurrency).
#pragma once

#include <condition_variable>
#include <cstddef>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace iwm {

class ThreadPool {
 public:
  explicit ThreadPool(int num_threads);
  ~ThreadPool();
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  int size() const { return num_threads_; }

  // Runs fn(i, worker) for every i in [0, n). Blocks until all are done.
  void ParallelFor(size_t n, const std::function<void(size_t i, int worker)>& fn);

  // Runs fn(worker) once on every worker (for per-thread setup such as GL contexts).
  void RunOnEachWorker(const std::function<void(int worker)>& fn);

 private:
  void WorkerLoop(int worker);
  void RunBlock(int worker);

  int num_threads_;
  std::vector<std::thread> threads_;
  std::mutex mu_;
  std::condition_variable start_cv_, done_cv_;
  const std::function<void(size_t, int)>* job_ = nullptr;
  size_t job_n_ = 0;
  uint64_t generation_ = 0;
  int pending_ = 0;
  bool stop_ = false;
  bool running_ = false;
  std::exception_ptr error_;
  std::mutex error_mu_;
};

// The process-wide pool. Size from IWM_THREADS, or the hardware concurrency.
ThreadPool& GlobalPool();
// Replaces the process-wide pool with one of n threads (1 <= n <= 256).
void SetGlobalThreads(int n);
int GlobalThreads();

}  // namespace iwm
