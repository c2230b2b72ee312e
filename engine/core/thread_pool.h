// ThreadPool: a fixed set of worker threads for data-parallel loops.
// ParallelFor(n, fn) calls fn(i, worker) for i in [0, n); worker is in [0, size()) and
// stable per thread, so callers keep per-worker scratch (an OSMesa context, buffers).
// Work is split into contiguous static blocks, so results never depend on timing.
// The calling thread takes part as worker 0. Exceptions from fn are rethrown in the
// caller (the first one). Calls from inside a running ParallelFor run serially.
// The process-wide pool has IWM_THREADS threads (default: hardware concurrency).
// SetSpinMicros(us) (default 0) lets idle workers and the waiting caller poll for up to us
// microseconds before sleeping on the condition variable: a hand-off then costs well under
// a microsecond instead of a futex wake-up (tens of microseconds on a busy VM), and the
// bounded spin cannot starve a neighbour the way an unbounded OpenMP spin does.
#pragma once

#include <atomic>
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

  // Poll for up to us microseconds before sleeping (0: sleep at once, the default).
  void SetSpinMicros(int us) { spin_us_.store(us < 0 ? 0 : us, std::memory_order_relaxed); }
  int spin_micros() const { return spin_us_.load(std::memory_order_relaxed); }

 private:
  void WorkerLoop(int worker);
  void RunBlock(int worker);

  int num_threads_;
  std::vector<std::thread> threads_;
  std::mutex mu_;
  std::condition_variable start_cv_, done_cv_;
  const std::function<void(size_t, int)>* job_ = nullptr;
  size_t job_n_ = 0;
  std::atomic<uint64_t> generation_{0};  // written under mu_, polled while spinning
  std::atomic<int> pending_{0};
  std::atomic<int> spin_us_{0};
  bool stop_ = false;
  bool running_ = false;
  std::exception_ptr error_;
  std::mutex error_mu_;
};

// The process-wide pool. Size from IWM_THREADS, or the hardware concurrency. Created on
// first use; destroyed (its workers joined) by a static destructor at exit.
ThreadPool& GlobalPool();
// The process-wide pool if it exists and has not been destroyed yet, else nullptr; never
// creates one (for exit handlers, which may run before or after the pool's destructor).
ThreadPool* ExistingGlobalPool();
// Replaces the process-wide pool with one of n threads (1 <= n <= 256).
void SetGlobalThreads(int n);
int GlobalThreads();

}  // namespace iwm
