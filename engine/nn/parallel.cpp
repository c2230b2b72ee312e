#include "nn/parallel.h"

#include <algorithm>
#include <cstdlib>

#include "core/error.h"
#include "core/thread_pool.h"
#include "nn/gemm.h"

namespace iwm::nn {

namespace {
thread_local int tl_threads = 0;  // 0: no scope
thread_local bool tl_in_part = false;
// Inside an agent call the pool's hand-offs poll this long before sleeping: the agent makes
// thousands of short parallel calls per update, and a futex wake-up costs ~70 us on a busy
// 2-vCPU VM (measured), against a few microseconds of work per row block.
// IWM_SPIN_US (environment, 0..10000) overrides the 100 us, e.g. 0 to never poll.
int SpinMicros() {
  static const int us = [] {
    const char* e = std::getenv("IWM_SPIN_US");
    if (e == nullptr) return 100;
    char* end = nullptr;
    const long v = std::strtol(e, &end, 10);
    IWM_CHECK(end != e && *end == '\0' && v >= 0 && v <= 10000,
              "IWM_SPIN_US: not a poll time in microseconds (got '", e, "', expected 0..10000)");
    return int(v);
  }();
  return us;
}
}  // namespace

int AgentThreads() { return tl_threads > 0 ? tl_threads : GlobalThreads(); }

ThreadScope::ThreadScope(int threads) : old_(tl_threads), old_spin_(GlobalPool().spin_micros()) {
  tl_threads = std::max(1, threads);
  if (tl_threads > 1) GlobalPool().SetSpinMicros(SpinMicros());
}
ThreadScope::~ThreadScope() {
  tl_threads = old_;
  GlobalPool().SetSpinMicros(old_spin_);
}

int PartsFor(int64_t n, int64_t min_items) {
  if (n <= 0 || tl_in_part) return 1;
  const int64_t by_size = std::max<int64_t>(1, n / std::max<int64_t>(1, min_items));
  return int(std::min<int64_t>(AgentThreads(), by_size));
}

void ParallelParts(int64_t n, int64_t min_items, PartFn fn) {
  if (n <= 0) return;
  const int parts = PartsFor(n, min_items);
  if (parts == 1) {
    fn(0, 0, n);
    return;
  }
  struct Ctx {
    PartFn fn;
    int64_t n;
    int parts, threads;
  } ctx{fn, n, parts, AgentThreads()};
  // One captured pointer: std::function keeps it inline (no allocation per call).
  GlobalPool().ParallelFor(size_t(parts), [c = &ctx](size_t p, int) {
    // Work started inside a part stays on that part's thread (and keeps the scope's count).
    // Restored by a guard, so a part that throws (the pool rethrows in the caller) does not
    // leave the calling thread marked as inside a part (its later calls would run serially).
    struct Restore {
      bool was = tl_in_part;
      int old_threads = tl_threads;
      ~Restore() {
        tl_in_part = was;
        tl_threads = old_threads;
      }
    } restore;
    tl_in_part = true;
    tl_threads = c->threads;
    c->fn(int(p), c->n * int64_t(p) / c->parts, c->n * int64_t(p + 1) / c->parts);
  });
}

void MatMulABt(int m, int n, int k, const float* a, int lda, const float* b, int ldb, float beta,
               float* c, int ldc) {
  nn::Gemm(nn::Op::kN, nn::Op::kT, m, n, k, 1.0f, a, lda, b, ldb, beta, c, ldc,
           tl_in_part ? 1 : AgentThreads());
}

void MatMulAB(int m, int n, int k, const float* a, int lda, const float* b, int ldb, float beta,
              float* c, int ldc) {
  nn::Gemm(nn::Op::kN, nn::Op::kN, m, n, k, 1.0f, a, lda, b, ldb, beta, c, ldc,
           tl_in_part ? 1 : AgentThreads());
}

void MatMulAtB(int m, int n, int k, const float* a, int lda, const float* b, int ldb, float beta,
               float* c, int ldc) {
  nn::Gemm(nn::Op::kT, nn::Op::kN, m, n, k, 1.0f, a, lda, b, ldb, beta, c, ldc,
           tl_in_part ? 1 : AgentThreads());
}

}  // namespace iwm::nn
