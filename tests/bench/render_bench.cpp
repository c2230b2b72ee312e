// Depth camera throughput: frames per second at 96x96 for the insertion-like demo scene
// (table, socket block with a hole, plug, fingers, hand) on one thread and on a pool of
// two, plus the pieces around a frame (noise, decimation, context start-up).
//   build/tests/bench/render_bench --benchmark_min_time=1
// items_per_second is frames per second (summed over the pool's threads).
#include <benchmark/benchmark.h>

#include <vector>

#include "core/log.h"
#include "core/thread_pool.h"
#include "render/camera.h"
#include "render/decimate.h"
#include "render/demo_scene.h"
#include "render/gl_context.h"
#include "render/noise.h"
#include "render/primitives.h"

namespace iwm::render {
namespace {

CameraConfig Config(int size, bool noise) {
  CameraConfig c;
  c.intrinsics = Intrinsics::FromFov(size, size, kD435DepthHfovDeg, kD435DepthVfovDeg);
  c.mount = LookAt({0.08, 0.0, 0.04}, {0.0, 0.0, 0.17}, {0, 0, -1});  // scenes/cameras.lua default
  c.noise.enabled = noise;
  return c;
}

// Arg 0: scene detail (1 ~ 1.8k triangles, 2 ~ 5.8k, 3 ~ 12k); arg 1: image size.
void BM_RenderOneThread(benchmark::State& state) {
  const DemoScene d = MakeInsertionDemoScene({.detail = static_cast<int>(state.range(0))});
  const DepthCamera cam(Config(static_cast<int>(state.range(1)), false));
  std::vector<float> out(cam.num_pixels());
  cam.Render(d.scene, d.X_WH, out);  // context and upload outside the timing
  int f = 0;
  for (auto _ : state) {
    Pose X = d.X_WH;
    X.p.x() += 1e-4 * (f++ & 63);  // a moving hand, as in an episode
    cam.Render(d.scene, X, out);
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["triangles"] = d.scene.num_triangles();
}
BENCHMARK(BM_RenderOneThread)
    ->Args({1, 96})
    ->Args({2, 96})
    ->Args({3, 96})
    ->Args({2, 160})
    ->Args({2, 320})
    ->Unit(benchmark::kMicrosecond);

// Two envs (scenes) rendered in parallel by a pool of n threads, 8 frames per env per call,
// as the env pool does in a step. items = frames rendered by all threads.
void BM_RenderPool(benchmark::State& state) {
  const int threads = static_cast<int>(state.range(1));
  const int envs = 2 * threads;
  ThreadPool pool(threads);
  std::vector<DemoScene> scenes;
  for (int i = 0; i < envs; ++i) {
    scenes.push_back(MakeInsertionDemoScene(
        {.detail = static_cast<int>(state.range(0)), .plug_gap_m = 0.005 + 0.002 * i}));
  }
  const DepthCamera cam(Config(96, false));
  WarmUpContexts(pool, 96, 96);
  std::vector<std::vector<float>> out(envs, std::vector<float>(cam.num_pixels()));
  pool.ParallelFor(envs,
                   [&](size_t i, int) { cam.Render(scenes[i].scene, scenes[i].X_WH, out[i]); });
  constexpr int kFrames = 8;
  for (auto _ : state) {
    pool.ParallelFor(envs, [&](size_t i, int) {
      for (int f = 0; f < kFrames; ++f) cam.Render(scenes[i].scene, scenes[i].X_WH, out[i]);
    });
  }
  state.SetItemsProcessed(state.iterations() * envs * kFrames);
  state.counters["threads"] = threads;
}
// Wall-clock rate (what a training loop sees) and rate per process CPU-second (per core,
// the figure that does not depend on what else runs on the machine).
BENCHMARK(BM_RenderPool)
    ->Args({2, 1})
    ->Args({2, 2})
    ->Args({1, 2})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_RenderPool)
    ->Args({2, 1})
    ->Args({2, 2})
    ->Args({1, 2})
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime();

void BM_RenderWithNoise(benchmark::State& state) {
  const DemoScene d = MakeInsertionDemoScene({.detail = 2});
  const DepthCamera cam(Config(96, true));
  std::vector<float> out(cam.num_pixels());
  Rng rng(1);
  cam.Render(d.scene, d.X_WH, out, &rng);
  for (auto _ : state) {
    cam.Render(d.scene, d.X_WH, out, &rng);
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_RenderWithNoise)->Unit(benchmark::kMicrosecond);

void BM_NoiseOnly(benchmark::State& state) {
  const DemoScene d = MakeInsertionDemoScene({.detail = 2});
  CameraConfig c = Config(96, false);
  const DepthCamera cam(c);
  std::vector<float> clean(cam.num_pixels()), out;
  cam.Render(d.scene, d.X_WH, clean);
  NoiseParams p;
  p.enabled = true;
  Rng rng(2);
  for (auto _ : state) {
    out = clean;
    ApplyNoise(p, c.intrinsics, c.near_m, c.far_m, 0.0f, out, rng);
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_NoiseOnly)->Unit(benchmark::kMicrosecond);

// Decimating a 100k-triangle visual mesh to the 3000-triangle budget (done once per mesh).
void BM_Decimate(benchmark::State& state) {
  const assets::TriMesh heavy =
      Concat(MakeCylinder(0.01, 0.04, 4000), MakeBox({0.03, 0.03, 0.01}, 80));
  for (auto _ : state) {
    assets::TriMesh d = Decimate(heavy, 3000);
    benchmark::DoNotOptimize(d.faces.data());
  }
  state.counters["source_triangles"] = heavy.num_faces();
}
BENCHMARK(BM_Decimate)->Unit(benchmark::kMillisecond);

// A new thread's first frame: context creation + llvmpipe shader compilation + upload.
void BM_FirstFrameOnNewThread(benchmark::State& state) {
  const DemoScene d = MakeInsertionDemoScene({.detail = 2});
  const DepthCamera cam(Config(96, false));
  std::vector<float> out(cam.num_pixels());
  for (auto _ : state) {
    std::thread t([&] {
      cam.Render(d.scene, d.X_WH, out);
      GlContext::CloseThisThread();
    });
    t.join();
  }
}
BENCHMARK(BM_FirstFrameOnNewThread)->Unit(benchmark::kMillisecond)->Iterations(10)->UseRealTime();

}  // namespace
}  // namespace iwm::render

BENCHMARK_MAIN();
