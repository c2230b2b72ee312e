// Agent benchmarks (Google Benchmark). Counters: GFLOP/s from counted linear/conv FLOPs
// (Updater::Flops, Planner::FlopsPerCall, WorldModel::EncoderMacs), minor page faults per
// iteration; BM_Gemm is the raw rate of nn::Gemm (the kernel the agent uses). Shapes: batch
// 256, horizon 3, MPPI 512 samples x 6 iterations, 24 policy trajectories, 96x96 depth +
// 24-D proprio, 6-D action. BM_SmallBusy: a small agent beside spinning threads.
//   build/tests/bench/agent_bench --benchmark_filter=Update
#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <atomic>
#include <memory>
#include <thread>

#include "../agent/small_config.h"
#include "agent/agent.h"
#include "core/log.h"
#include "nn/gemm.h"
#include "nn/parallel.h"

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
  ThreadScope ts(threads);
  up.DrawNoise(rng, &nz);
  up.Step(b, nz);  // warm: buffers sized
  const long f0 = MinorFaults();
  for (auto _ : st) {
    up.DrawNoise(rng, &nz);
    benchmark::DoNotOptimize(up.Step(b, nz));
  }
  st.counters["GFLOP/s"] =
      benchmark::Counter(up.Flops() * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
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
  st.counters["GFLOP/s"] =
      benchmark::Counter(flops * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
  st.counters["GFLOP"] = flops * 1e-9;
  st.counters["faults/it"] = double(MinorFaults() - f0) / double(st.iterations());
}

void BM_Encode256(benchmark::State& st) {
  TuneAllocator();
  const int threads = int(st.range(0));
  const AgentConfig c = Config("5M", true, threads);
  WorldModel wm(c);
  wm.Init(1);
  ThreadScope ts(threads);
  // The inference path (a grad-disabled tape, as acting and the TD targets record it). The
  // inputs are written once: a rewound tape's input nodes keep their values.
  nn::Tape tape;
  tape.SetGradEnabled(false);
  auto encode = [&](bool fill) {
    tape.Reset();
    const nn::Var d = tape.Input(256, 96 * 96), p = tape.Input(256, 24);
    if (fill) {
      tape.MutableValue(d).Fill(0.1f);
      tape.MutableValue(p).Fill(0.2f);
    }
    benchmark::DoNotOptimize(wm.Encode(d, p).value().data());
  };
  encode(true);
  for (auto _ : st) encode(false);
  st.counters["GFLOP/s"] = benchmark::Counter(2.0 * 256 * wm.EncoderMacs() * 1e-9,
                                              benchmark::Counter::kIsIterationInvariantRate);
}

void BM_Gemm(benchmark::State& st) {
  TuneAllocator();
  const int threads = int(st.range(0)), m = int(st.range(1)), k = 512, n = 512;
  ThreadScope ts(threads);  // the pool polls before sleeping, as in agent calls
  Mat a = Mat::Random(m, k), b = Mat::Random(n, k), c(m, n);
  auto run = [&] {
    nn::Gemm(nn::Op::kN, nn::Op::kT, m, n, k, 1.0f, a.data(), k, b.data(), k, 0.0f, c.data(), n,
             threads);
  };
  run();
  for (auto _ : st) {
    run();
    benchmark::DoNotOptimize(c.data());
  }
  st.counters["GFLOP/s"] =
      benchmark::Counter(2.0 * m * k * n * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}

// A small agent (the learning test's size: latent 64, mlp 128, 16 channels, 48x48 depth,
// 96 samples x 3 iterations, batch 64, 8 envs) acting and updating while `busy` threads of
// this process spin at the same priority on the same 2 cores: the threading must degrade
// gracefully (an OpenMP barrier whose partner is descheduled spins for the whole slice).
// docs/performance.md (agent) has the figures.
AgentConfig SmallConfig(int threads) {
  AgentConfig c = SmallLearningConfig(true);
  c.seed_steps = 0;
  c.buffer_capacity = 2000;
  c.threads = threads;
  return c;
}

struct Spinners {
  explicit Spinners(int n) {
    for (int i = 0; i < n; ++i)
      th.emplace_back([this] {
        volatile uint64_t x = 0;
        while (!stop.load(std::memory_order_relaxed)) x = x + 1;
      });
  }
  ~Spinners() {
    stop = true;
    for (auto& t : th) t.join();
  }
  std::atomic<bool> stop{false};
  std::vector<std::thread> th;
};

// args: threads, busy spinner threads, 0 act / 1 update(8)
void BM_SmallBusy(benchmark::State& st) {
  TuneAllocator();
  const int threads = int(st.range(0)), busy = int(st.range(1));
  const bool update = st.range(2) != 0;
  const AgentConfig c = SmallConfig(threads);
  Agent agent(c);
  Rng rng(5);
  const int n = 8, S2 = c.image_size * c.image_size;  // the learning test's 8 envs
  std::vector<float> d(size_t(n) * S2), p(size_t(n) * c.prop_dim), act(size_t(n) * c.action_dim);
  std::vector<float> rew(n, 0.0f);
  std::vector<uint8_t> first(n, 1), later(n, 0);
  for (auto& v : d) v = rng.UniformF();
  for (auto& v : p) v = rng.NormalF();
  agent.Observe(d.data(), p.data(), n, act.data(), rew.data(), nullptr, first.data());
  for (int s = 0; s < 40; ++s) {  // enough transitions for batch 64 x horizon 3 windows
    agent.Act(d.data(), p.data(), n, false, act.data());
    agent.Observe(d.data(), p.data(), n, act.data(), rew.data(), nullptr, later.data());
  }
  agent.Update(1);
  Spinners spin(busy);
  for (auto _ : st) {
    if (update)
      agent.Update(8);
    else
      agent.Act(d.data(), p.data(), n, false, act.data());
  }
  st.SetLabel(std::string(update ? "update(8)" : "act(8 envs)") + ", " + std::to_string(busy) +
              " busy thread(s)");
}

}  // namespace

BENCHMARK(BM_SmallBusy)
    ->ArgsProduct({{1, 2}, {0, 1, 2}, {0, 1}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_Gemm)
    ->ArgsProduct({{1, 2}, {256, 1024}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_Encode256)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_Update, 1M_blind, "1M", false)
    ->Arg(1)
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_Update, 1M_depth, "1M", true)
    ->Arg(1)
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_Update, 5M_blind, "5M", false)
    ->Arg(1)
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_Update, 5M_depth, "5M", true)
    ->Arg(1)
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_Plan, 1M_blind, "1M", false)
    ->ArgsProduct({{1, 2}, {1, 16}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_Plan, 1M_depth, "1M", true)
    ->ArgsProduct({{1, 2}, {1, 16}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_Plan, 5M_blind, "5M", false)
    ->ArgsProduct({{1, 2}, {1, 16}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_Plan, 5M_depth, "5M", true)
    ->ArgsProduct({{1, 2}, {1, 16}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

BENCHMARK_MAIN();
