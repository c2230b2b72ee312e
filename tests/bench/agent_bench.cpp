// Agent benchmarks (Google Benchmark). Counters: GFLOP/s from counted linear/conv FLOPs
// (Updater::Flops, Planner::FlopsPerCall, WorldModel::EncoderMacs), minor page faults per
// iteration. Shapes: batch 256, horizon 3, MPPI 512 samples x 6 iterations, 24 policy
// trajectories, 96x96 depth + 24-D proprio, 6-D action.
//   build/tests/bench/agent_bench --benchmark_filter=Update
#include <benchmark/benchmark.h>
#include <omp.h>
#include <sys/resource.h>

#include <memory>

#include "agent/agent.h"
#include "core/log.h"

using namespace iwm;
using namespace iwm::agent;

namespace {

long MinorFaults() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_minflt;
}

AgentConfig Config(const char* preset, bool depth, int threads) {
  AgentConfig c;
  c.ApplyPreset(preset);
  c.use_depth = depth;
  c.threads = threads;
  c.buffer_capacity = 1000;
  return c;
}

void FillBatch(const AgentConfig& c, UpdateBatch* b) {
  Rng rng(1);
  const int H = c.horizon, B = c.batch_size;
  if (c.use_depth) {
    b->depth.resize(size_t(H + 1) * B * c.image_size * c.image_size);
    for (auto& v : b->depth) v = rng.UniformF() - 0.5f;
  }
  b->prop.resize(size_t(H + 1) * B * c.prop_dim);
  for (auto& v : b->prop) v = rng.NormalF();
  b->action.resize(size_t(H) * B * c.action_dim);
  for (auto& v : b->action) v = 2 * rng.UniformF() - 1;
  b->reward.resize(size_t(H) * B);
  for (auto& v : b->reward) v = rng.NormalF();
  b->term.assign(size_t(H) * B, 0.0f);
}

void BM_Update(benchmark::State& st, const char* preset, bool depth) {
  TuneAllocator();
  const int threads = int(st.range(0));
  const AgentConfig c = Config(preset, depth, threads);
  WorldModel wm(c);
  wm.Init(1);
  Updater up(wm);
  UpdateBatch b;
  FillBatch(c, &b);
  UpdateNoise nz;
  Rng rng(2);
  omp_set_num_threads(threads);
  up.DrawNoise(rng, &nz);
  up.Step(b, nz);  // warm: buffers sized
  const long f0 = MinorFaults();
  for (auto _ : st) {
    up.DrawNoise(rng, &nz);
    benchmark::DoNotOptimize(up.Step(b, nz));
  }
  st.counters["GFLOP/s"] = benchmark::Counter(up.Flops() * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
  st.counters["GFLOP"] = up.Flops() * 1e-9;
  st.counters["faults/it"] = double(MinorFaults() - f0) / double(st.iterations());
}

void BM_Plan(benchmark::State& st, const char* preset, bool depth) {
  TuneAllocator();
  const int threads = int(st.range(0)), n = int(st.range(1));
  AgentConfig c = Config(preset, depth, threads);
  c.seed_steps = 0;
  Agent agent(c);
  Rng rng(3);
  const int S2 = c.image_size * c.image_size;
  std::vector<float> d(size_t(n) * S2), p(size_t(n) * c.prop_dim), out(size_t(n) * c.action_dim);
  for (auto& v : d) v = rng.UniformF();
  for (auto& v : p) v = rng.NormalF();
  agent.Act(depth ? d.data() : nullptr, p.data(), n, false, out.data());  // warm
  const long f0 = MinorFaults();
  for (auto _ : st) agent.Act(depth ? d.data() : nullptr, p.data(), n, false, out.data());
  const double flops = agent.planner().FlopsPerCall(n) + 2.0 * n * agent.model().EncoderMacs();
  st.counters["GFLOP/s"] = benchmark::Counter(flops * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
  st.counters["GFLOP"] = flops * 1e-9;
  st.counters["faults/it"] = double(MinorFaults() - f0) / double(st.iterations());
}

void BM_Encode256(benchmark::State& st) {
  TuneAllocator();
  const int threads = int(st.range(0));
  const AgentConfig c = Config("5M", true, threads);
  WorldModel wm(c);
  wm.Init(1);
  omp_set_num_threads(threads);
  std::vector<float> d(256 * 96 * 96, 0.1f), p(256 * 24, 0.2f);
  Mat z;
  EncCache cache;
  wm.Encode(d.data(), p.data(), 256, &z, &cache, false);
  for (auto _ : st) wm.Encode(d.data(), p.data(), 256, &z, &cache, false);
  st.counters["GFLOP/s"] = benchmark::Counter(2.0 * 256 * wm.EncoderMacs() * 1e-9,
                                              benchmark::Counter::kIsIterationInvariantRate);
}

void BM_Gemm(benchmark::State& st) {
  TuneAllocator();
  const int threads = int(st.range(0)), m = int(st.range(1)), k = 512, n = 512;
  omp_set_num_threads(threads);
  Mat a = Mat::Random(m, k), b = Mat::Random(n, k), c(m, n);
  c.noalias() = a * b.transpose();
  for (auto _ : st) {
    c.noalias() = a * b.transpose();
    benchmark::DoNotOptimize(c.data());
  }
  st.counters["GFLOP/s"] = benchmark::Counter(2.0 * m * k * n * 1e-9,
                                              benchmark::Counter::kIsIterationInvariantRate);
}

}  // namespace

BENCHMARK(BM_Gemm)->ArgsProduct({{1, 2}, {256, 1024}})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Encode256)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_Update, 1M_blind, "1M", false)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_Update, 1M_depth, "1M", true)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_Update, 5M_blind, "5M", false)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_Update, 5M_depth, "5M", true)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_Plan, 1M_blind, "1M", false)->ArgsProduct({{1, 2}, {1, 16}})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_Plan, 1M_depth, "1M", true)->ArgsProduct({{1, 2}, {1, 16}})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_Plan, 5M_blind, "5M", false)->ArgsProduct({{1, 2}, {1, 16}})->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_Plan, 5M_depth, "5M", true)->ArgsProduct({{1, 2}, {1, 16}})->Unit(benchmark::kMillisecond)->UseRealTime();

BENCHMARK_MAIN();
