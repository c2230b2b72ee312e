// nn::Gemm next to Eigen's float GEMM (OpenMP, setNbThreads) in the same run, at the agent's
// shapes, on 1 and 2 threads. Kinds: 0 "h=aW^T" (m x 512 from m x k times (512 x k)^T, the
// forward of a linear layer), 1 "dx=dW" (m x 512 from m x k times k x 512), 2 "dW+=d^Ta"
// (k x 512 accumulated over m rows: d is m x k, a is m x 512). Counter GFLOP/s = 2 m n k / s.
// The pool polls for 100 us before sleeping, as during agent calls (nn/parallel.h).
//   build/tests/bench/gemm_bench --benchmark_filter='Gemm/.*/512/'
#include <benchmark/benchmark.h>

#include <Eigen/Core>
#include <string>

#include "core/log.h"
#include "core/rng.h"
#include "core/thread_pool.h"
#include "nn/gemm.h"

namespace {
using M = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using iwm::nn::Op;
constexpr int kN = 512;
const char* kKind[] = {"h=aW^T", "dx=dW", "dW+=d^Ta"};

M Random(int r, int c) {
  iwm::Rng rng(uint64_t(r) * 7919 + c);
  M x(r, c);
  for (int i = 0; i < x.size(); ++i) x.data()[i] = rng.UniformF() - 0.5f;
  return x;
}

// args: m, k, threads, kind, eigen (0 own Gemm, 1 Eigen)
void BM_Gemm(benchmark::State& st) {
  const int m = int(st.range(0)), k = int(st.range(1)), threads = int(st.range(2));
  const int kind = int(st.range(3));
  const bool eigen = st.range(4) != 0;
  iwm::TuneAllocator();
  iwm::SetGlobalThreads(2);
  // As inside the agent (agent::ThreadScope): the pool polls 100 us before sleeping, like
  // libgomp's spinning on Eigen's side.
  iwm::GlobalPool().SetSpinMicros(100);
  Eigen::setNbThreads(threads);
  M a, b, c;
  int cm = m, cn = kN, ck = k;
  if (kind == 0) {
    a = Random(m, k);
    b = Random(kN, k);
  }
  if (kind == 1) {
    a = Random(m, k);
    b = Random(k, kN);
  }
  if (kind == 2) {
    a = Random(m, k);
    b = Random(m, kN);
    cm = k;
    ck = m;
  }
  c = M::Zero(cm, cn);
  auto run = [&] {
    if (eigen) {
      if (kind == 0) c.noalias() = a * b.transpose();
      if (kind == 1) c.noalias() = a * b;
      if (kind == 2) c.noalias() += a.transpose() * b;
    } else {
      if (kind == 0)
        iwm::nn::Gemm(Op::kN, Op::kT, m, kN, k, 1.0f, a.data(), k, b.data(), k, 0.0f, c.data(), kN,
                      threads);
      if (kind == 1)
        iwm::nn::Gemm(Op::kN, Op::kN, m, kN, k, 1.0f, a.data(), k, b.data(), kN, 0.0f, c.data(), kN,
                      threads);
      if (kind == 2)
        iwm::nn::Gemm(Op::kT, Op::kN, k, kN, m, 1.0f, a.data(), k, b.data(), kN, 1.0f, c.data(), kN,
                      threads);
    }
  };
  run();  // warm: packing buffers and Eigen's blocks
  for (auto _ : st) {
    run();
    benchmark::DoNotOptimize(c.data());
  }
  st.counters["GFLOP/s"] =
      benchmark::Counter(2.0 * cm * cn * ck, benchmark::Counter::kIsIterationInvariantRate);
  st.SetLabel(std::string(eigen ? "Eigen " : "iwm ") + kKind[kind] +
              (iwm::nn::GemmNative() ? "" : " (Eigen fallback)"));
}

void Shapes(benchmark::internal::Benchmark* b) {
  for (int kind : {0, 1, 2})
    for (int m : {256, 512, 768, 1024, 3072, 8192})
      for (int k : {24, 256, 512, 518, 2048}) {
        if (kind == 2 && k == 24) continue;
        for (int t : {1, 2})
          for (int e : {0, 1}) b->Args({m, k, t, kind, e});
      }
}
BENCHMARK(BM_Gemm)
    ->Apply(Shapes)
    ->ArgNames({"m", "k", "thr", "kind", "eigen"})
    ->UseRealTime()
    ->Unit(benchmark::kMicrosecond);
}  // namespace
BENCHMARK_MAIN();
