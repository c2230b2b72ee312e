// Control steps per second of the insertion env (60 Hz control, CPodes, SDF contact):
//   BM_EnvPhysics   one env, physics only (World::Advance with a fixed target)
//   BM_EnvStep      one env, physics + observation + reward terms (InsertionEnv::Step)
//   BM_Pool/N/T/A   a pool of N envs on T threads, whole episodes (items = env control steps)
//   BM_PoolBalance  load-independent bounds of the 2-thread speedup (per-step thread CPU times)
//   BM_ContactForce one evaluation of the SDF contact force (all plug points)
// On the analytic round peg (exact SDF) and, when built with assets, on generated and AutoMate
// assemblies. The oracle action keeps the plug in contact for most of the episode, which is the
// expensive case. Counters: integrator steps and contact evaluations per control step.
#include <benchmark/benchmark.h>
#include <sys/resource.h>
#include <time.h>

#include <algorithm>
#include <cmath>
#include <map>

#include "assets/automate.h"
#include "assets/generator.h"
#include "core/thread_pool.h"
#include "sim/analytic_shapes.h"
#include "sim/asset_adapter.h"
#include "sim/env_pool.h"
#include "sim/insertion_env.h"
#include "sim/world.h"

namespace iwm::sim {
namespace {

const std::string kPanda = std::string(IWM_SOURCE_DIR) + "/models/franka_panda/panda.urdf";

std::shared_ptr<const RobotSpec> Panda() {
  static auto spec = std::make_shared<const RobotSpec>(LoadUrdf(kPanda));
  return spec;
}

std::shared_ptr<const ContactAssembly> Peg() {
  static std::shared_ptr<const ContactAssembly> a = MakeAnalyticRoundPeg(RoundPegSpec{});
  return a;
}

// The oracle's action (true poses): align, then descend.
void OracleAction(const InsertionEnv& env, double* a) {
  const TruePoses p = env.Poses();
  const double dd = env.assembly().disassembly_dist;
  const Eigen::Vector3d e = p.goal_fingertip.p - p.fingertip.p;
  const double h = (p.plug.p - p.goal_plug.p).z();
  Eigen::Vector3d d = e;
  if (e.head<2>().norm() > 0.0007 && h > dd - 0.002)
    d.z() = std::max(0.0, dd + 0.004 - h);
  else
    d.z() = std::max(e.z(), -0.006);
  const Eigen::Vector3d r = RotationError(p.goal_fingertip.q, p.fingertip.q);
  for (int k = 0; k < 3; ++k) {
    a[k] = std::clamp(d(k) / 0.01, -1.0, 1.0);
    a[3 + k] = std::clamp(r(k) / 0.01, -1.0, 1.0);
  }
}

const char* kIntegrators[] = {"cpodes", "semi_explicit_euler2", "rk_merson"};

void BM_EnvStep(benchmark::State& state) {
  auto cfg = std::make_shared<SceneConfig>();
  cfg->integrator = kIntegrators[state.range(0)];
  state.SetLabel(cfg->integrator);
  InsertionEnv env(cfg, Panda(), Peg(), Rng(1));
  env.Reset();
  double a[6];
  long steps = 0, integ0 = env.world().integrator_steps();
  long evals0 = env.world().contact_evaluations();
  for (auto _ : state) {
    OracleAction(env, a);
    const StepTerms& t = env.Step(a);
    if (t.done != Done::kNone) {
      state.PauseTiming();
      env.Reset();
      integ0 = env.world().integrator_steps();
      evals0 = env.world().contact_evaluations();
      steps = 0;
      state.ResumeTiming();
    }
    ++steps;
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["integ_steps/ctrl"] =
      double(env.world().integrator_steps() - integ0) / std::max<long>(1, steps);
  state.counters["contact_evals/ctrl"] =
      double(env.world().contact_evaluations() - evals0) / std::max<long>(1, steps);
}
BENCHMARK(BM_EnvStep)->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->MinTime(3.0);

// Assemblies from the assets layer: 0 = generated round peg (0.5 mm), 1 = AutoMate 00015,
// 2 = AutoMate 00296 (skipped when ../shared is absent).
std::shared_ptr<const ContactAssembly> AssetAssembly(int which) {
  static std::map<int, std::shared_ptr<const ContactAssembly>> cache;
  auto it = cache.find(which);
  if (it != cache.end()) return it->second;
  std::shared_ptr<const ContactAssembly> out;
  if (which == 0) {
    assets::ShapeParams p;
    p.family = "round";
    p.clearance_m = 0.0005;
    assets::Assembly a = assets::BuildAssembly(p, "00001");
    out = FromAssetsAssembly(a, AdapterOptions{});
  } else {
    const std::string dir = std::string(IWM_SHARED_DIR) + "/assets/automate";
    assets::AutomateOptions o;
    o.ids = {which == 1 ? "00015" : "00296"};
    try {
      std::vector<assets::Assembly> list = assets::LoadAutomate(dir, o);
      out = FromAssetsAssembly(list.at(0), AdapterOptions{});
    } catch (const std::exception&) {
      out = nullptr;
    }
  }
  return cache[which] = out;
}

void BM_EnvStepAssembly(benchmark::State& state) {
  auto a = AssetAssembly(static_cast<int>(state.range(0)));
  if (!a) {
    state.SkipWithError("AutoMate assemblies not found under ../shared");
    return;
  }
  state.SetLabel(a->id + " (" + std::to_string(a->plug_points.rows()) + " points)");
  const bool terms = state.range(1) != 0;
  InsertionEnv env(std::make_shared<SceneConfig>(), Panda(), a, Rng(1));
  env.Reset();
  double act[6];
  int k = 0;
  for (auto _ : state) {
    OracleAction(env, act);
    if (terms) {
      if (env.Step(act).done != Done::kNone) {
        state.PauseTiming();
        env.Reset();
        state.ResumeTiming();
      }
    } else {
      Pose target = env.Poses().fingertip;
      target.p += 0.01 * Eigen::Vector3d(act[0], act[1], act[2]);
      env.world().SetTarget(target);
      env.world().Advance(1.0 / 60);
      if (++k == 128) {
        state.PauseTiming();
        env.Reset();
        k = 0;
        state.ResumeTiming();
      }
    }
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_EnvStepAssembly)
    ->Args({0, 0})
    ->Args({0, 1})
    ->Args({1, 0})
    ->Args({1, 1})
    ->Args({2, 0})
    ->Args({2, 1})
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0);

void BM_EnvPhysics(benchmark::State& state) {
  InsertionEnv env(std::make_shared<SceneConfig>(), Panda(), Peg(), Rng(1));
  env.Reset();
  double a[6];
  int k = 0;
  for (auto _ : state) {
    state.PauseTiming();
    OracleAction(env, a);
    const Pose X = env.Poses().fingertip;
    Pose target = X;
    target.p += 0.01 * Eigen::Vector3d(a[0], a[1], a[2]);
    if (++k == 128) {
      env.Reset();
      k = 0;
    }
    state.ResumeTiming();
    env.world().SetTarget(target);
    env.world().Advance(1.0 / 60);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_EnvPhysics)->Unit(benchmark::kMillisecond)->MinTime(3.0);

void BM_ContactForceQuery(benchmark::State& state) {
  auto a = Peg();
  Points3 p = a->plug_points;
  p.col(2).array() += 0.0001;
  Eigen::VectorXd d(p.rows());
  Points3 g(p.rows(), 3);
  for (auto _ : state) {
    a->socket_sdf->Query(p, &d, &g);
    benchmark::DoNotOptimize(d.data());
  }
  state.SetItemsProcessed(state.iterations() * p.rows());
}
BENCHMARK(BM_ContactForceQuery);

// One iteration = one whole episode of the pool (reset + 128 oracle steps), so every
// configuration simulates the same phases (free space, contact, resting). Wall time (items =
// env control steps / s) and process CPU time: CPU per item equal on 1 and 2 threads means the
// threads add no work (no contention); the wall-time ratio is then what the free cores give.
void BM_Pool(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const int threads = static_cast<int>(state.range(1));
  SetGlobalThreads(threads);
  std::vector<std::shared_ptr<const ContactAssembly>> list(
      n, state.range(2) == 0 ? Peg() : AssetAssembly(0));
  state.SetLabel(list[0]->id);
  EnvPool pool(std::make_shared<SceneConfig>(), Panda(), list, 7);
  std::vector<double> actions(static_cast<size_t>(n) * 6);
  rusage r0;
  getrusage(RUSAGE_SELF, &r0);
  for (auto _ : state) {
    pool.Reset();
    for (int step = 0; step < 128; ++step) {
      for (int i = 0; i < n; ++i) OracleAction(pool.env(i), &actions[i * 6]);
      pool.Step(actions.data(), actions.size());
    }
  }
  rusage r1;
  getrusage(RUSAGE_SELF, &r1);
  // Voluntary context switches per pool step: the thread pool's own hand-over costs about one
  // per worker; a contended global lock (Simbody, OSMesa, malloc) would add many more.
  state.counters["vcsw/step"] =
      double(r1.ru_nvcsw - r0.ru_nvcsw) / double(state.iterations() * 128);
  state.SetItemsProcessed(state.iterations() * n * 128);
}
BENCHMARK(BM_Pool)
    ->Args({2, 1, 0})
    ->Args({2, 2, 0})
    ->Args({8, 1, 0})
    ->Args({8, 2, 0})
    ->Args({32, 1, 0})
    ->Args({32, 2, 0})
    ->Args({2, 1, 1})
    ->Args({2, 2, 1})
    ->Args({8, 1, 1})
    ->Args({8, 2, 1})
    ->Args({32, 1, 1})
    ->Args({32, 2, 1})
    ->Unit(benchmark::kMillisecond)
    ->MinTime(1.0)
    ->UseRealTime()
    ->MeasureProcessCPUTime();

// How well N envs split over 2 threads, independent of the machine's load: every env step of
// a pool (oracle actions, auto-reset included) is timed on its own with the thread's CPU clock
// (one thread), then the per-step makespans of the schedules are computed: the thread pool's
// static contiguous halves, and greedy dynamic assignment (each env to the first free thread).
// Counters: speedup bounds serial / makespan (2.0 = perfect), over whole episodes.
double ThreadSeconds() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

void BM_PoolBalance(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  SetGlobalThreads(1);
  std::vector<std::shared_ptr<const ContactAssembly>> list(
      n, state.range(1) == 0 ? Peg() : AssetAssembly(0));
  state.SetLabel(list[0]->id);
  EnvPool pool(std::make_shared<SceneConfig>(), Panda(), list, 7);
  double serial = 0, static2 = 0, dynamic2 = 0, lpt2 = 0, reset_share = 0;
  std::vector<double> c(n), prev(n, 0.0);
  std::vector<int> order(n);
  for (auto _ : state) {
    pool.Reset();
    for (int step = 0; step < 128; ++step) {
      for (int i = 0; i < n; ++i) {
        InsertionEnv& e = pool.env(i);
        double a[6];
        OracleAction(e, a);
        const double t0 = ThreadSeconds();
        if (e.Step(a).done != Done::kNone) {
          const double t1 = ThreadSeconds();
          e.Reset();
          reset_share += ThreadSeconds() - t1;
        }
        c[i] = ThreadSeconds() - t0;
      }
      double total = 0, lo = 0, busy[2] = {0, 0};
      for (int i = 0; i < n; ++i) {
        total += c[i];
        if (i < n / 2) lo += c[i];
        busy[busy[1] < busy[0] ? 1 : 0] += c[i];
      }
      serial += total;
      static2 += std::max(lo, total - lo);
      dynamic2 += std::max(busy[0], busy[1]);
      // Longest first by the previous step's cost (a predictor: the real costs are unknown).
      for (int i = 0; i < n; ++i) order[i] = i;
      std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return prev[a] > prev[b]; });
      double lb[2] = {0, 0};
      for (int i : order) lb[lb[1] < lb[0] ? 1 : 0] += c[i];
      lpt2 += std::max(lb[0], lb[1]);
      prev = c;
    }
  }
  state.SetItemsProcessed(state.iterations() * n * 128);
  state.counters["speedup_static"] = serial / static2;
  state.counters["speedup_dynamic"] = serial / dynamic2;
  state.counters["speedup_lpt"] = serial / lpt2;
  state.counters["reset_share"] = reset_share / serial;
}
BENCHMARK(BM_PoolBalance)
    ->Args({2, 0})
    ->Args({8, 0})
    ->Args({32, 0})
    ->Args({2, 1})
    ->Args({8, 1})
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace iwm::sim

BENCHMARK_MAIN();
