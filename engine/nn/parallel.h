// The agent's threading: every parallel loop and matrix product of the agent runs on core's
// GlobalPool() (condition-variable hand-off after a bounded poll), never on OpenMP, so a busy
// neighbour cannot make it spin away whole time slices as OpenMP barriers did (two threads
// beside a busy one still wait for a parked worker: agent_bench's SmallBusy measures it).
//  - ThreadScope sets how many threads the agent's work started from the calling thread may
//    use (Agent sets it from AgentConfig::threads for each call); without a scope it is
//    GlobalThreads(). With more than one thread it also makes the pool poll briefly before
//    sleeping (ThreadPool::SetSpinMicros, 100 us) for the scope's duration.
//  - ParallelParts(n, fn) runs fn(part, begin, end) over contiguous, static ranges of [0, n),
//    one per part, so results depend only on the thread count, never on timing.
//  - MatMul* are nn::Gemm on row-major float buffers with the scope's thread count.
#pragma once

#include <cstdint>
#include <type_traits>

namespace iwm::nn {

int AgentThreads();

class ThreadScope {
 public:
  explicit ThreadScope(int threads);
  ~ThreadScope();
  ThreadScope(const ThreadScope&) = delete;
  ThreadScope& operator=(const ThreadScope&) = delete;

 private:
  int old_, old_spin_;
};

// Number of parts ParallelParts uses for n items with at least min_items per part.
int PartsFor(int64_t n, int64_t min_items);

// A non-owning reference to a callable fn(part, begin, end) (no heap allocation, unlike a
// std::function holding a lambda with many captures). Valid while the callable lives.
class PartFn {
 public:
  template <class F>
  PartFn(F&& f)  // NOLINT: implicit on purpose, so call sites pass lambdas directly
      : obj_(const_cast<void*>(static_cast<const void*>(&f))),
        call_([](void* o, int p, int64_t b, int64_t e) {
          (*static_cast<std::remove_reference_t<F>*>(o))(p, b, e);
        }) {}
  void operator()(int p, int64_t b, int64_t e) const { call_(obj_, p, b, e); }

 private:
  void* obj_;
  void (*call_)(void*, int, int64_t, int64_t);
};

// fn(part, begin, end) for parts = PartsFor(n, min_items) contiguous ranges; part 0 runs on the
// calling thread. Nested calls (from inside a part) run serially. Does not allocate.
void ParallelParts(int64_t n, int64_t min_items, PartFn fn);

// C (m x n, ldc) = A (m x k, lda) * B^T (B is n x k, ldb) + beta C: a linear layer's forward.
void MatMulABt(int m, int n, int k, const float* a, int lda, const float* b, int ldb, float beta,
               float* c, int ldc);
// C (m x n) = A (m x k) * B (k x n) + beta C.
void MatMulAB(int m, int n, int k, const float* a, int lda, const float* b, int ldb, float beta,
              float* c, int ldc);
// C (m x n) = A^T * B + beta C, with A k x m and B k x n: a weight gradient.
void MatMulAtB(int m, int n, int k, const float* a, int lda, const float* b, int ldb, float beta,
               float* c, int ldc);

}  // namespace iwm::nn
