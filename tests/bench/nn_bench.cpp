// nn benchmarks (Google Benchmark). Each reports GFLOP/s beside a raw Eigen reference of the
// same shapes in the same run, and minor page faults per iteration (getrusage), since first
// touches are expensive on these VMs (native-stack.md section 13).
//   linear fwd+bwd, 512 -> 512, batch 256 and 1024, 1 and 2 threads
//     reference: the same three GEMMs (y = x W^T, dx = dy W, dW = dy^T x), raw Eigen, 1 thread
//   conv stack fwd+bwd (TD-MPC2's 4 convs, 32 channels) on 256 images 1x96x96
//     reference: the same im2col GEMM shapes, chunk by chunk, raw Eigen, 1 thread
//   layer norm and SimNorm fwd+bwd on 256 x 512
//   TD-MPC2's Q head as an iwm.nn Mlp (518 -> 512 -> 512 -> 101, LN Mish, dropout 0.01 on
//     the first layer) fwd+bwd on 768 rows (H x B of the 5M update), 1 and 2 threads
//     reference: one fused element-wise pass y = 2x + 1 over the same data ("one pass")
// Run: build/tests/bench/nn_bench [--benchmark_filter=...]
#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <algorithm>

#include "core/log.h"
#include "core/rng.h"
#include "core/thread_pool.h"
#include "nn/nn.h"

namespace iwm::nn {
namespace {

long MinorFaults() {
  rusage u;
  getrusage(RUSAGE_SELF, &u);
  return u.ru_minflt;
}

// CPU seconds used by the whole process (all threads).
double ProcessCpu() {
  rusage u;
  getrusage(RUSAGE_SELF, &u);
  return u.ru_utime.tv_sec + u.ru_stime.tv_sec + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

// Reports GFLOP/s (wall clock), GFLOP per process CPU-second (efficiency, independent of how
// many other jobs share the cores) and minor faults per iteration. Call StartCpu() first.
double g_cpu0 = 0;
void StartCpu() { g_cpu0 = ProcessCpu(); }
void Rate(benchmark::State& state, double flops_per_iter, long faults) {
  const double cpu = ProcessCpu() - g_cpu0;
  state.counters["GFLOP/cpu-s"] = flops_per_iter * state.iterations() / std::max(cpu, 1e-9) / 1e9;
  state.counters["GFLOP/s"] =
      benchmark::Counter(flops_per_iter * state.iterations(), benchmark::Counter::kIsRate,
                         benchmark::Counter::kIs1000);
  state.counters["faults/iter"] =
      static_cast<double>(faults) / std::max<int64_t>(1, state.iterations());
}

// Sets up a benchmark that runs on state.range(arg) threads; returns the thread count.
int UseThreads(benchmark::State& state, int arg) {
  TuneAllocator();
  const int threads = static_cast<int>(state.range(arg));
  SetGlobalThreads(threads);
  return threads;
}

// Times step() (one warm-up call first), keeping the tape's input gradient alive, and reports
// the rates of flops_per_iter.
template <class Step>
void TapeSteps(benchmark::State& state, Tape& t, Step& step, double flops_per_iter) {
  step();
  const long f0 = MinorFaults();
  StartCpu();
  for (auto _ : state) {
    step();
    benchmark::DoNotOptimize(t.Grad(Var{&t, 0}).data());
  }
  Rate(state, flops_per_iter, MinorFaults() - f0);
}

void Randomise(Tensor& t, Rng& rng) {
  for (int64_t i = 0; i < t.size(); ++i) t.at(i) = rng.NormalF();
}

// ---- linear ----
void BM_RawLinearGemms(benchmark::State& state) {
  const int64_t b = state.range(0);
  TuneAllocator();
  Rng rng(1);
  Tensor x(b, 512), w(512, 512), y(b, 512), dy(b, 512), dx(b, 512), dw(512, 512);
  Randomise(x, rng), Randomise(w, rng), Randomise(dy, rng);
  const long f0 = MinorFaults();
  StartCpu();
  for (auto _ : state) {
    y.map().noalias() = x.map() * w.map().transpose();
    dx.map().noalias() = dy.map() * w.map();
    dw.map().noalias() = dy.map().transpose() * x.map();
    benchmark::DoNotOptimize(dw.data());
  }
  Rate(state, 6.0 * b * 512 * 512, MinorFaults() - f0);
  state.SetLabel("raw Eigen, 1 thread");
}
BENCHMARK(BM_RawLinearGemms)->Arg(256)->Arg(1024)->Unit(benchmark::kMicrosecond)->UseRealTime();

void BM_LinearFwdBwd(benchmark::State& state) {
  const int64_t b = state.range(0);
  const int threads = UseThreads(state, 1);
  Rng rng(1);
  Linear lin(512, 512, rng);
  Tensor x(b, 512), seed(b, 512);
  Randomise(x, rng), Randomise(seed, rng);
  Tape t;
  auto step = [&] {
    t.Reset();
    Var y = lin.Forward(t.Input(x, /*requires_grad=*/true));
    t.Backward(y, seed);
  };
  step();
  const long f0 = MinorFaults();
  StartCpu();
  for (auto _ : state) {
    step();
    benchmark::DoNotOptimize(lin.weight().grad.data());
  }
  Rate(state, 6.0 * b * 512 * 512, MinorFaults() - f0);
  state.SetLabel(std::to_string(threads) + " thread(s), ThreadPool");
  SetGlobalThreads(1);
}
BENCHMARK(BM_LinearFwdBwd)
    ->Args({256, 1})
    ->Args({256, 2})
    ->Args({1024, 1})
    ->Args({1024, 2})
    ->Unit(benchmark::kMicrosecond)
    ->UseRealTime();

// ---- conv stack ----
struct ConvSpec {
  int c, o, k, s, h;  // in channels, out channels, kernel, stride, input size
  int oh() const { return (h - k) / s + 1; }
  double macs(int b) const { return double(b) * oh() * oh() * o * c * k * k; }
};
constexpr ConvSpec kStack[4] = {
    {1, 32, 7, 2, 96}, {32, 32, 5, 2, 45}, {32, 32, 3, 2, 21}, {32, 32, 3, 1, 10}};

// fwd + dW for all layers, dX for all but the first (its input is the image).
double ConvStackFlops(int b) {
  double f = 0;
  for (int l = 0; l < 4; ++l) f += 2 * kStack[l].macs(b) * (l == 0 ? 2 : 3);
  return f;
}

void BM_RawConvGemms(benchmark::State& state) {
  const int b = static_cast<int>(state.range(0));
  TuneAllocator();
  Rng rng(2);
  // A reference: the per-sample [O, P] products the op ran before it moved onto ConvLayer.
  struct L {
    Tensor cols, w, y, dcols, dw;
  };
  std::vector<L> ls(4);
  for (int l = 0; l < 4; ++l) {
    const ConvSpec& s = kStack[l];
    const int64_t p = int64_t{s.oh()} * s.oh(), ckk = int64_t{s.c} * s.k * s.k;
    ls[l].cols = Tensor(ckk, p);
    ls[l].w = Tensor(s.o, ckk);
    ls[l].y = Tensor(s.o, p);
    ls[l].dcols = Tensor(ckk, p);
    ls[l].dw = Tensor(s.o, ckk);
    Randomise(ls[l].cols, rng), Randomise(ls[l].w, rng);
  }
  const long f0 = MinorFaults();
  StartCpu();
  for (auto _ : state) {
    for (int l = 0; l < 4; ++l) {
      L& x = ls[l];
      for (int s0 = 0; s0 < b; ++s0) {
        x.y.map().noalias() = x.w.map() * x.cols.map();
        x.dw.map().noalias() += x.y.map() * x.cols.map().transpose();
        if (l > 0) x.dcols.map().noalias() = x.w.map().transpose() * x.y.map();
      }
    }
    benchmark::DoNotOptimize(ls[3].dw.data());
  }
  Rate(state, ConvStackFlops(b), MinorFaults() - f0);
  state.SetLabel("raw Eigen im2col GEMMs, 1 thread");
}
BENCHMARK(BM_RawConvGemms)->Arg(256)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(3.0);

void BM_ConvStackFwdBwd(benchmark::State& state) {
  const int b = static_cast<int>(state.range(0));
  const int threads = UseThreads(state, 1);
  Rng rng(3);
  std::vector<std::unique_ptr<Conv2d>> convs;
  for (int l = 0; l < 4; ++l) {
    const ConvSpec& s = kStack[l];
    convs.push_back(
        std::make_unique<Conv2d>(s.c, s.o, s.k, s.s, rng, l < 3 ? Act::kRelu : Act::kNone));
  }
  Tensor img = Tensor::Image(b, 1, 96, 96);
  for (int64_t i = 0; i < img.size(); ++i) img.at(i) = rng.UniformF() - 0.5f;
  Tensor seed(b, 32 * 8 * 8);
  Randomise(seed, rng);
  Tape t;
  auto step = [&] {
    t.Reset();
    Var h = t.Input(img);
    for (int l = 0; l < 4; ++l) {
      h = convs[l]->Forward(h);  // ReLU fused into the first three
    }
    t.Backward(h, seed);
  };
  step();
  const long f0 = MinorFaults();
  StartCpu();
  for (auto _ : state) {
    step();
    benchmark::DoNotOptimize(convs[0]->weight().grad.data());
  }
  Rate(state, ConvStackFlops(b), MinorFaults() - f0);
  state.SetLabel(std::to_string(threads) + " thread(s)");
  SetGlobalThreads(1);
}
BENCHMARK(BM_ConvStackFwdBwd)
    ->Args({256, 1})
    ->Args({256, 2})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinTime(3.0);

// ---- row ops ----
// FLOPs counted per element: layer norm fwd 8 (mean, centre, square, sum, scale, affine),
// bwd 12; SimNorm fwd 5 + exp, bwd 4 (exp counted as 1). Bytes: every pass over the
// 256 x 512 floats counted once per tensor read or written.
void BM_OnePassReference(benchmark::State& state) {
  TuneAllocator();
  Rng rng(4);
  Tensor x(256, 512), y(256, 512);
  Randomise(x, rng);
  StartCpu();
  for (auto _ : state) {
    y.flat().array() = x.flat().array() * 2.0f + 1.0f;
    benchmark::DoNotOptimize(y.data());
  }
  Rate(state, 2.0 * x.size(), 0);
  state.counters["GB/s"] =
      benchmark::Counter(8.0 * x.size() * state.iterations(), benchmark::Counter::kIsRate,
                         benchmark::Counter::kIs1000);
  state.SetLabel("y = 2x + 1, one pass (read x, write y)");
}
BENCHMARK(BM_OnePassReference)->Unit(benchmark::kMicrosecond)->UseRealTime();

template <bool kLayerNorm>
void BM_RowOpFwdBwd(benchmark::State& state) {
  const int threads = UseThreads(state, 0);
  Rng rng(5);
  Tensor x(256, 512), seed(256, 512);
  Randomise(x, rng), Randomise(seed, rng);
  LayerNorm ln(512);
  Tape t;
  auto step = [&] {
    t.Reset();
    Var in = t.Input(x, true);
    Var y = kLayerNorm ? ln.Forward(in) : SimNorm(in, 8);
    t.Backward(y, seed);
  };
  TapeSteps(state, t, step, (kLayerNorm ? 20.0 : 10.0) * x.size());
  // Forward reads x, writes y; backward reads x (or y), dy, writes dx: 5 tensor passes,
  // plus the input copy onto the tape (read + write).
  state.counters["GB/s"] =
      benchmark::Counter(7.0 * 4 * x.size() * state.iterations(), benchmark::Counter::kIsRate,
                         benchmark::Counter::kIs1000);
  state.SetLabel(std::string(kLayerNorm ? "layer norm" : "SimNorm(8)") + " 256x512 fwd+bwd, " +
                 std::to_string(threads) + " thread(s)");
  SetGlobalThreads(1);
}
BENCHMARK(BM_RowOpFwdBwd<true>)
    ->Name("BM_LayerNormFwdBwd")
    ->Arg(1)
    ->Arg(2)
    ->Unit(benchmark::kMicrosecond)
    ->UseRealTime();
BENCHMARK(BM_RowOpFwdBwd<false>)
    ->Name("BM_SimNormFwdBwd")
    ->Arg(1)
    ->Arg(2)
    ->Unit(benchmark::kMicrosecond)
    ->UseRealTime();

// ---- an Mlp (the world model's Q head) on the tape ----
void BM_MlpFwdBwd(benchmark::State& state) {
  const int threads = UseThreads(state, 0);
  Rng rng(7);
  Mlp q({518, {512, 512}, 101, Act::kNone, 0.01f}, rng);
  Tensor x(768, 518), seed(768, 101);
  Randomise(x, rng), Randomise(seed, rng);
  Rng drop(8);
  Tape t;
  auto step = [&] {
    t.Reset();
    Var y = q.Forward(t.Input(x, true), Ctx{true, &drop});
    t.Backward(y, seed);
  };
  TapeSteps(state, t, step, 6.0 * 768 * (518 * 512 + 512 * 512 + 512 * 101));
  state.SetLabel("Q head 518-512-512-101, 768 rows, " + std::to_string(threads) + " thread(s)");
  SetGlobalThreads(1);
}
BENCHMARK(BM_MlpFwdBwd)->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond)->UseRealTime();

}  // namespace
}  // namespace iwm::nn

BENCHMARK_MAIN();
