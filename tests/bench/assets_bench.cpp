// Benchmarks of the assets layer (Google Benchmark). Run: build/tests/bench/assets_bench
//   BM_SdfBuildAutomateSocket/<i>  build one AutoMate socket SDF on one thread (voxel from its
//                                  measured clearance); counters: memory_MB, fine_blocks, voxel_mm;
//                                  i = 0..5: 00015 00083 00186 00319 00783 00004 (the slowest)
//   BM_SdfBuildSlowSocket/<i>      the same for the 8 sockets that took over 10 s (00471 00004
//                                  00320 00074 00681 00301 00192 00030)
//   BM_MeshQueryWalk/<0|1>         MeshQuery::ClosestPoint (0) or FacesWithinDist2 within 1.5 mm (1)
//                                  of 20,000 points near socket 00015
//   BM_SdfQuery/<n>                batched value+gradient query of n plug surface points near the
//                                  socket (the contact pattern: plug points in the assembled pose,
//                                  jittered by +-1 mm); time per point in the counter ns_per_point
//   BM_SdfQueryRandom              the same over uniformly random points of the socket's box
//   BM_SdfQueryRandomParallel/<n>/<t>  the same through Sdf::QueryParallel on t pool threads
//                                  (wall time per point)
//   BM_SdfQueryContact/<id>/<n>    the simulator's pattern: n plug surface points (evenly spread,
//                                  plus sharp-edge points, in the sampler's order) in the plug's
//                                  pose, which moves along an insertion path (lift 0-3 mm, 0.05
//                                  mm and a small tilt per call); one call per "step"; counters
//                                  ns_per_point and exact_share (points answered by exact cells)
//   BM_Generate100                 generate 100 assemblies (no files)
//   BM_LoadMesh                    load one AutoMate socket OBJ and validate it
#include <benchmark/benchmark.h>

#include <filesystem>
#include <map>

#include "assets/assembly.h"
#include "assets/automate.h"
#include "assets/generator.h"
#include "assets/mesh_io.h"
#include "assets/mesh_props.h"
#include "assets/mesh_query.h"
#include "assets/mesh_validate.h"
#include "assets/sampling.h"
#include "assets/sdf.h"
#include "core/rng.h"
#include "core/thread_pool.h"

namespace iwm::assets {
namespace {

const std::string kDir = std::string(IWM_SHARED_DIR) + "/assets/automate";
const char* kIds[] = {"00015", "00083", "00186", "00319", "00783", "00004"};

struct Loaded {
  TriMesh plug, socket;
  double clearance;
};

// An AutoMate assembly by id, loaded, validated and its clearance measured on first use.
const Loaded& GetId(const std::string& id) {
  static std::map<std::string, Loaded> cache;
  auto it = cache.find(id);
  if (it != cache.end()) return it->second;
  Loaded l;
  l.plug = LoadMesh(kDir + "/mesh/" + id + "/asset_plug.obj");
  l.socket = LoadMesh(kDir + "/mesh/" + id + "/asset_socket.obj");
  ValidateMesh(l.plug);
  ValidateMesh(l.socket);
  l.clearance = MeasureClearance(l.plug, l.socket);
  return cache.emplace(id, std::move(l)).first->second;
}
const Loaded& Get(int i) { return GetId(kIds[i]); }

bool HaveData(benchmark::State& state) {
  if (std::filesystem::exists(kDir + "/mesh")) return true;
  state.SkipWithError("AutoMate assets absent");
  return false;
}

SdfOptions OptionsFor(const Loaded& l) {
  SdfOptions o;
  o.gap_m = std::max(l.clearance, 0.0);
  if (o.gap_m == 0) o.gap_m = 4 * o.min_voxel_m;
  o.threads = 1;
  return o;
}

// One socket's field built on one core, with its size counters.
void RunSocketBuild(benchmark::State& state, const char* id) {
  if (!HaveData(state)) return;
  const Loaded& l = GetId(id);
  std::shared_ptr<const Sdf> sdf;
  for (auto _ : state) {
    sdf = Sdf::Build(l.socket, OptionsFor(l));
    benchmark::DoNotOptimize(sdf.get());
  }
  state.counters["memory_MB"] = sdf->MemoryBytes() / 1e6;
  state.counters["fine_blocks"] = sdf->num_fine_blocks();
  state.counters["voxel_mm"] = sdf->voxel() * 1e3;
  state.counters["clearance_mm"] = l.clearance * 1e3;
  state.counters["faces"] = l.socket.num_faces();
  state.SetLabel(id);
}

void BM_SdfBuildAutomateSocket(benchmark::State& state) {
  RunSocketBuild(state, kIds[state.range(0)]);
}
BENCHMARK(BM_SdfBuildAutomateSocket)->DenseRange(0, 5)->Unit(benchmark::kSecond)->Iterations(1);

// The sockets that took over 10 s on one core (session 3's full run), built as above;
// i = 0..7: 00471 (open mesh) 00004 00320 00074 00681 00301 00192 00030 (loaded on first use,
// outside the timed loop).
const char* kSlowIds[] = {"00471", "00004", "00320", "00074", "00681", "00301", "00192", "00030"};

void BM_SdfBuildSlowSocket(benchmark::State& state) {
  RunSocketBuild(state, kSlowIds[state.range(0)]);
}
BENCHMARK(BM_SdfBuildSlowSocket)->DenseRange(0, 7)->Unit(benchmark::kSecond)->Iterations(1);

// The BVH walk the build leans on (MeshQuery::Walk): 20,000 points near socket 00015 (its
// vertices jittered by up to 1 mm); arg 0: unbounded ClosestPoint, 1: FacesWithinDist2 (1.5 mm).
void BM_MeshQueryWalk(benchmark::State& state) {
  if (!HaveData(state)) return;
  const Loaded& l = Get(0);
  static const MeshQuery q(l.socket);
  Rng rng(5);
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 20000; ++i) {
    const int v = i % l.socket.num_vertices();
    pts.emplace_back(l.socket.vertices(v, 0) + rng.Uniform(-0.001, 0.001),
                     l.socket.vertices(v, 1) + rng.Uniform(-0.001, 0.001),
                     l.socket.vertices(v, 2) + rng.Uniform(-0.001, 0.001));
  }
  std::vector<std::pair<double, int>> found;
  double sum = 0;
  for (auto _ : state)
    for (const auto& p : pts) {
      if (state.range(0) == 0) {
        sum += q.ClosestPoint(p).dist2;
      } else {
        found.clear();
        q.FacesWithinDist2(p, 0.0015, &found);
        sum += static_cast<double>(found.size());
      }
    }
  benchmark::DoNotOptimize(sum);
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(pts.size()));
}
BENCHMARK(BM_MeshQueryWalk)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

void RunQuery(benchmark::State& state, bool random, int threads = 0) {
  if (!HaveData(state)) return;
  const Loaded& l = Get(0);
  static std::shared_ptr<const Sdf> sdf =
      Sdf::BuildCached(l.socket, OptionsFor(l), "/tmp/iwm_bench_sdf_cache");
  const int n = static_cast<int>(state.range(0));
  std::vector<double> pts(3 * static_cast<size_t>(n)), val(n), grad(3 * static_cast<size_t>(n));
  Rng rng(3);
  if (random) {
    const Aabb b = BoundingBox(l.socket);
    for (int i = 0; i < n; ++i)
      for (int k = 0; k < 3; ++k) pts[3 * i + k] = rng.Uniform(b.lo[k], b.hi[k]);
  } else {
    Rng srng(1);
    const SurfaceSamples s = SampleSurface(l.plug, std::min(n, 2000), srng);
    for (int i = 0; i < n; ++i)
      for (int k = 0; k < 3; ++k)
        pts[3 * i + k] = s.points(i % s.num(), k) + rng.Uniform(-0.001, 0.001);
  }
  for (auto _ : state) {
    if (threads > 0)
      sdf->QueryParallel(pts.data(), n, val.data(), grad.data(), threads);
    else
      sdf->Query(pts.data(), n, val.data(), grad.data());
    benchmark::DoNotOptimize(val.data());
  }
  state.SetItemsProcessed(state.iterations() * n);
  state.counters["ns_per_point"] =
      benchmark::Counter(static_cast<double>(state.iterations()) * n * 1e-9,
                         benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}
void BM_SdfQuery(benchmark::State& state) { RunQuery(state, false); }
void BM_SdfQueryRandom(benchmark::State& state) { RunQuery(state, true); }
BENCHMARK(BM_SdfQuery)->Arg(1000)->Arg(16384);
BENCHMARK(BM_SdfQueryRandom)->Arg(16384);
// Sdf::QueryParallel over <threads> pool workers; ns_per_point is wall time per point (use
// --benchmark_filter with real time in mind: UseRealTime).
void BM_SdfQueryRandomParallel(benchmark::State& state) {
  RunQuery(state, true, static_cast<int>(state.range(1)));
}
BENCHMARK(BM_SdfQueryRandomParallel)->ArgsProduct({{16384, 65536}, {1, 2}})->UseRealTime();

void BM_SdfQueryContact(benchmark::State& state) {
  if (!HaveData(state)) return;
  const int which = static_cast<int>(state.range(0));
  const Loaded& l = Get(which);
  static std::map<int, std::shared_ptr<const Sdf>> sdfs;
  if (!sdfs.count(which))
    sdfs[which] = Sdf::BuildCached(l.socket, OptionsFor(l), "/tmp/iwm_bench_sdf_cache");
  const Sdf& sdf = *sdfs[which];
  const int n = static_cast<int>(state.range(1));
  Rng srng(1);
  const SurfaceSamples s =
      Concat(SampleSurface(l.plug, std::max(1, n * 3 / 4), srng), SampleSharpEdges(l.plug, 0.002));
  const int m = std::min(n, s.num());
  std::vector<double> body(3 * static_cast<size_t>(m)), val(m), grad(body.size());
  for (int i = 0; i < m; ++i)
    for (int k = 0; k < 3; ++k) body[3 * i + k] = s.points(i, k);
  // 64 poses along the path, transformed up front (the transform is the simulator's cost).
  constexpr int kPoses = 64;
  std::vector<std::vector<double>> posed(kPoses, std::vector<double>(body.size()));
  int64_t exact_points = 0;
  for (int step = 0; step < kPoses; ++step) {
    // The plug in the socket frame: lifted by z (0-3 mm), tilted by a about x (up to 0.1 deg).
    const double z = 0.0015 * (1 + std::cos(step * 2 * 3.14159265358979 / kPoses)),
                 a = 0.002 * std::sin(step * 0.1);
    const double ca = std::cos(a), sa = std::sin(a);
    for (int i = 0; i < m; ++i) {
      const double* b = &body[3 * i];
      double* q = &posed[step][3 * i];
      q[0] = b[0];
      q[1] = ca * b[1] - sa * b[2];
      q[2] = sa * b[1] + ca * b[2] + z;
    }
    exact_points += sdf.CountExact(posed[step].data(), m);
  }
  int step = 0;
  for (auto _ : state) {
    sdf.Query(posed[step].data(), m, val.data(), grad.data());
    benchmark::DoNotOptimize(val.data());
    step = (step + 1) % kPoses;
  }
  state.SetItemsProcessed(state.iterations() * m);
  state.counters["ns_per_point"] =
      benchmark::Counter(static_cast<double>(state.iterations()) * m * 1e-9,
                         benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.counters["exact_share"] =
      static_cast<double>(exact_points) / (static_cast<double>(kPoses) * m);
  state.counters["points"] = m;
  state.SetLabel(kIds[which]);
}
BENCHMARK(BM_SdfQueryContact)->ArgsProduct({{0, 4}, {500, 2000}});

void BM_Generate100(benchmark::State& state) {
  SetGlobalThreads(1);
  for (auto _ : state) {
    GeneratorOptions o;
    o.seed = 5;
    o.count = 100;
    benchmark::DoNotOptimize(Generate(o, "").size());
  }
}
BENCHMARK(BM_Generate100)->Unit(benchmark::kMillisecond)->Iterations(2);

void BM_LoadMesh(benchmark::State& state) {
  if (!HaveData(state)) return;
  for (auto _ : state) {
    TriMesh m = LoadMesh(kDir + "/mesh/00015/asset_socket.obj");
    benchmark::DoNotOptimize(ValidateMesh(m).ok());
  }
}
BENCHMARK(BM_LoadMesh)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace iwm::assets

BENCHMARK_MAIN();
