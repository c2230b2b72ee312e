#include "core/thread_pool.h"

#include <chrono>
#include <cstdlib>
#include <memory>

#include "core/error.h"

namespace iwm {

namespace {
thread_local bool tl_inside_pool = false;

// Polls done() for up to us microseconds; true if it became true.
template <class Done>
bool SpinUntil(int us, Done done) {
  if (us <= 0) return false;
  const auto end = std::chrono::steady_clock::now() + std::chrono::microseconds(us);
  for (;;) {
    for (int i = 0; i < 64; ++i) {
      if (done()) return true;
#if defined(__x86_64__) || defined(__i386__)
      __builtin_ia32_pause();
#endif
    }
    if (std::chrono::steady_clock::now() >= end) return done();
  }
}
}  // namespace

ThreadPool::ThreadPool(int num_threads) : num_threads_(num_threads) {
  IWM_CHECK(num_threads >= 1 && num_threads <= 256, "ThreadPool: thread count out of range (got ",
            num_threads, ", expected 1..256)");
  for (int w = 1; w < num_threads_; ++w) threads_.emplace_back([this, w] { WorkerLoop(w); });
}

ThreadPool::~ThreadPool() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  start_cv_.notify_all();
  for (auto& t : threads_) t.join();
}

void ThreadPool::RunBlock(int worker) {
  const size_t n = job_n_;
  const size_t begin = n * worker / num_threads_;
  const size_t end = n * (worker + 1) / num_threads_;
  const bool was_inside = tl_inside_pool;
  tl_inside_pool = true;
  try {
    for (size_t i = begin; i < end; ++i) (*job_)(i, worker);
  } catch (...) {
    std::lock_guard<std::mutex> lock(error_mu_);
    if (!error_) error_ = std::current_exception();
  }
  tl_inside_pool = was_inside;
}

void ThreadPool::WorkerLoop(int worker) {
  uint64_t seen = 0;
  for (;;) {
    SpinUntil(spin_us_.load(std::memory_order_relaxed),
              [&] { return generation_.load(std::memory_order_acquire) != seen; });
    {
      std::unique_lock<std::mutex> lock(mu_);
      start_cv_.wait(lock, [&] { return stop_ || generation_ != seen; });
      if (stop_) return;
      seen = generation_;
    }
    RunBlock(worker);
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (--pending_ == 0) done_cv_.notify_one();
    }
  }
}

void ThreadPool::ParallelFor(size_t n, const std::function<void(size_t, int)>& fn) {
  if (n == 0) return;
  if (num_threads_ == 1 || n == 1 || tl_inside_pool || running_) {
    // Serial: nested call, single thread, or a single item. Same blocks, same order.
    const bool was_inside = tl_inside_pool;
    tl_inside_pool = true;
    try {
      for (size_t i = 0; i < n; ++i) fn(i, 0);
    } catch (...) {
      tl_inside_pool = was_inside;
      throw;
    }
    tl_inside_pool = was_inside;
    return;
  }
  {
    std::lock_guard<std::mutex> lock(mu_);
    running_ = true;
    job_ = &fn;
    job_n_ = n;
    pending_ = num_threads_ - 1;
    error_ = nullptr;
    ++generation_;
  }
  start_cv_.notify_all();
  RunBlock(0);
  SpinUntil(spin_us_.load(std::memory_order_relaxed),
            [&] { return pending_.load(std::memory_order_acquire) == 0; });
  {
    std::unique_lock<std::mutex> lock(mu_);
    done_cv_.wait(lock, [&] { return pending_ == 0; });
    running_ = false;
    job_ = nullptr;
  }
  if (error_) {
    auto e = error_;
    error_ = nullptr;
    std::rethrow_exception(e);
  }
}

void ThreadPool::RunOnEachWorker(const std::function<void(int)>& fn) {
  ParallelFor(static_cast<size_t>(num_threads_), [&](size_t, int worker) { fn(worker); });
}

namespace {
// Set once the process-wide pool is destroyed at exit. A plain bool (trivially destructible)
// stays readable to the end, unlike the holder: GCC drops the store that would null a
// unique_ptr in its own destructor, so a dead slot could still look like a live pool.
bool g_pool_destroyed = false;
struct PoolHolder {
  std::unique_ptr<ThreadPool> pool;
  ~PoolHolder() {
    pool.reset();
    g_pool_destroyed = true;
  }
};
std::unique_ptr<ThreadPool>& PoolSlot() {
  static PoolHolder holder;
  return holder.pool;
}
int DefaultThreads() {
  if (const char* env = std::getenv("IWM_THREADS")) {
    char* end = nullptr;
    long v = std::strtol(env, &end, 10);
    IWM_CHECK(end != env && *end == '\0' && v >= 1 && v <= 256,
              "IWM_THREADS: not a thread count (got '", env, "', expected 1..256)");
    return static_cast<int>(v);
  }
  unsigned hc = std::thread::hardware_concurrency();
  return hc == 0 ? 1 : static_cast<int>(hc);
}
}  // namespace

ThreadPool& GlobalPool() {
  IWM_CHECK(!g_pool_destroyed, "thread pool: used after it was destroyed at process exit");
  auto& slot = PoolSlot();
  if (!slot) slot = std::make_unique<ThreadPool>(DefaultThreads());
  return *slot;
}

void SetGlobalThreads(int n) {
  IWM_CHECK(n >= 1 && n <= 256, "iwm.set_threads: thread count out of range (got ", n,
            ", expected 1..256)");
  auto& slot = PoolSlot();
  if (slot && slot->size() == n) return;
  slot.reset();
  slot = std::make_unique<ThreadPool>(n);
}

ThreadPool* ExistingGlobalPool() {
  if (g_pool_destroyed) return nullptr;
  return PoolSlot().get();
}

int GlobalThreads() { return GlobalPool().size(); }

}  // namespace iwm
