// Raw Eigen float GEMM with Eigen's own OpenMP parallelism, on 1 and 2 threads: the
// reference rate for the nn layer's threaded products (docs/performance.md, nn section).
// The three products of a linear layer's forward+backward at batch B, 512 -> 512.
#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <Eigen/Core>

#include "core/log.h"

namespace {
double ProcessCpu() {
  rusage u;
  getrusage(RUSAGE_SELF, &u);
  return u.ru_utime.tv_sec + u.ru_stime.tv_sec + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}
using M = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

void BM_RawLinearGemmsOmp(benchmark::State& state) {
  const int b = static_cast<int>(state.range(0)), threads = static_cast<int>(state.range(1));
  iwm::TuneAllocator();
  Eigen::setNbThreads(threads);
  M x = M::Random(b, 512), w = M::Random(512, 512), y(b, 512), dy = M::Random(b, 512), dx(b, 512),
    dw(512, 512);
  const double cpu0 = ProcessCpu();
  for (auto _ : state) {
    y.noalias() = x * w.transpose();
    dx.noalias() = dy * w;
    dw.noalias() = dy.transpose() * x;
    benchmark::DoNotOptimize(dw.data());
  }
  state.counters["GFLOP/s"] =
      benchmark::Counter(6.0 * b * 512 * 512 * state.iterations(), benchmark::Counter::kIsRate,
                         benchmark::Counter::kIs1000);
  state.counters["GFLOP/cpu-s"] =
      6.0 * b * 512 * 512 * state.iterations() / (ProcessCpu() - cpu0) / 1e9;
  state.SetLabel(std::to_string(threads) + " thread(s), Eigen OpenMP");
}
BENCHMARK(BM_RawLinearGemmsOmp)
    ->Args({256, 1})
    ->Args({256, 2})
    ->Args({1024, 1})
    ->Args({1024, 2})
    ->Unit(benchmark::kMicrosecond)
    ->UseRealTime();
}  // namespace

BENCHMARK_MAIN();
