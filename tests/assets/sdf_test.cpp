// Signed distance fields: accuracy against analytic shapes and exact point-to-mesh distances
// (including shared AutoMate sockets), sign on imperfect meshes, cache, batched and parallel
// queries.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "assets/generator.h"
#include "assets/mesh_io.h"
#include "assets/mesh_props.h"
#include "assets/mesh_query.h"
#include "assets/mesh_validate.h"
#include "assets/sdf.h"
#include "core/atomic_file.h"
#include "core/error.h"
#include "core/rng.h"
#include "core/thread_pool.h"
#include "test_meshes.h"

namespace iwm::assets {
namespace {

using Eigen::Vector3d;

double BoxSdf(const Vector3d& p, const Vector3d& lo, const Vector3d& hi) {
  const Vector3d c = 0.5 * (lo + hi), h = 0.5 * (hi - lo);
  const Vector3d q = (p - c).cwiseAbs() - h;
  return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0);
}

struct ErrorStats {
  double max = 0, p99 = 0;
  int n = 0, wrong_sign_far = 0;
};

// Points uniformly in the box grown by 3 mm whose exact |d| <= 2 mm.
template <class Exact>
ErrorStats Compare(const Sdf& sdf, const Aabb& box, Exact exact, int n, uint64_t seed) {
  Rng rng(seed);
  std::vector<double> err;
  ErrorStats s;
  while (static_cast<int>(err.size()) < n) {
    Vector3d p;
    for (int k = 0; k < 3; ++k) p[k] = rng.Uniform(box.lo[k] - 0.003, box.hi[k] + 0.003);
    const double d = exact(p);
    if (std::abs(d) > 0.002) continue;
    const double v = sdf.Value(p);
    err.push_back(std::abs(v - d));
    if ((v < 0) != (d < 0) && std::abs(d) > sdf.voxel()) ++s.wrong_sign_far;
  }
  std::sort(err.begin(), err.end());
  s.n = n;
  s.max = err.back();
  s.p99 = err[static_cast<size_t>(0.99 * n)];
  return s;
}

TEST(Sdf, BoxMatchesAnalyticDistance) {
  const TriMesh box = testing::Box(0.03, 0.02, 0.025, -0.01, 0.0, 0.002);
  SdfOptions o;
  o.gap_m = 0.0004;  // the voxel follows the gap: 0.2 mm
  auto sdf = Sdf::Build(box, o);
  EXPECT_NEAR(sdf->voxel(), 0.0002, 1e-12);
  const Aabb b = BoundingBox(box);
  const ErrorStats s = Compare(*sdf, b, [&](const Vector3d& p) { return BoxSdf(p, b.lo, b.hi); }, 20000, 1);
  EXPECT_LE(s.max, 2e-5) << "max |error| within 2 mm of the surface (m)";
  EXPECT_EQ(s.wrong_sign_far, 0);
  // Gradient: unit and along the face normal in a face region.
  Vector3d g;
  const double v = sdf->ValueAndGradient({0.005, 0.01, 0.0285}, &g);
  EXPECT_NEAR(v, 0.0015, 1e-6);
  // Values are stored as int16 steps of ~0.15 um, so the gradient is good to ~1e-3.
  EXPECT_NEAR(g.z(), 1.0, 2e-3);
  EXPECT_NEAR(g.norm(), 1.0, 2e-3);
  // Far outside the lattice the value keeps growing.
  EXPECT_NEAR(sdf->Value({0.005, 0.01, 0.1}), 0.1 - 0.027, 2e-4);
}

TEST(Sdf, CylinderMatchesExactDistance) {
  // A generated round peg (48-sided prism, 20 mm across): exact point-to-mesh distance.
  ShapeParams p;
  p.family = "round";
  p.size_m = 0.02;
  p.clearance_m = 0.0004;
  const Assembly a = BuildAssembly(p, "00001");
  const MeshQuery q(*a.plug);
  SdfOptions o;
  o.gap_m = p.clearance_m;
  auto sdf = Sdf::Build(*a.plug, o);
  const ErrorStats s = Compare(*sdf, BoundingBox(*a.plug), [&](const Vector3d& x) { return q.SignedDistance(x); },
                               20000, 2);
  EXPECT_LE(s.max, 2e-5);
  EXPECT_EQ(s.wrong_sign_far, 0);
  // Against the analytic cylinder: the 48-gon's apothem is the radius, so on a face normal the
  // field is the cylinder's (between faces the polygon lies up to r (1/cos(pi/48) - 1) = 21 um
  // outside the circle).
  EXPECT_NEAR(sdf->Value({0.0085, 0.0, p.floor_m + 0.01}), -0.0015, 2e-5);
  EXPECT_NEAR(sdf->Value({0.0110, 0.0, p.floor_m + 0.01}), 0.0010, 2e-5);
}

TEST(Sdf, SignRightOnAnOpenMesh) {
  TriMesh m = testing::Box(0.02, 0.02, 0.02);
  m.faces.conservativeResize(10, 3);  // no top
  SdfOptions o;
  o.voxel_m = 0.0005;
  auto sdf = Sdf::Build(m, o);
  const MeshQuery q(m);
  Rng rng(3);
  int wrong = 0;
  for (int i = 0; i < 5000; ++i) {
    Vector3d p(rng.Uniform(-0.004, 0.024), rng.Uniform(-0.004, 0.024), rng.Uniform(-0.004, 0.024));
    const bool inside_box = (p.array() > 0).all() && (p.array() < 0.02).all();
    const double d = sdf->Value(p);
    // Distance to the closed box decides what the sign should be (the winding number treats
    // the missing face as a virtual lid).
    const Vector3d lo(0, 0, 0), hi(0.02, 0.02, 0.02);
    if (std::abs(BoxSdf(p, lo, hi)) > o.voxel_m && (d < 0) != inside_box) ++wrong;
  }
  EXPECT_EQ(wrong, 0);
}

TEST(Sdf, CacheRoundTripAndBatchedQueries) {
  const std::string dir = std::string(IWM_TEST_TMP) + "/assets_sdf_cache";
  std::filesystem::remove_all(dir);
  const TriMesh box = testing::Box(0.02, 0.02, 0.03);
  SdfOptions o;
  o.voxel_m = 0.0004;
  bool loaded = true;
  auto a = Sdf::BuildCached(box, o, dir, &loaded);
  EXPECT_FALSE(loaded);
  auto b = Sdf::BuildCached(box, o, dir, &loaded);
  EXPECT_TRUE(loaded);
  o.voxel_m = 0.0005;
  EXPECT_NE(Sdf::CacheKey(box, o), Sdf::CacheKey(box, SdfOptions{.voxel_m = 0.0004}));
  Rng rng(9);
  const int n = 4000;
  std::vector<double> pts(3 * n), va(n), vb(n), ga(3 * n), gb(3 * n), vp(n), gp(3 * n);
  for (double& x : pts) x = rng.Uniform(-0.005, 0.035);
  a->Query(pts.data(), n, va.data(), ga.data());
  b->Query(pts.data(), n, vb.data(), gb.data());
  EXPECT_EQ(va, vb);
  EXPECT_EQ(ga, gb);
  for (int i = 0; i < n; ++i) EXPECT_EQ(a->Value({pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]}), va[i]);
  // Concurrent const queries from the pool give the same answers.
  GlobalPool().ParallelFor(40, [&](size_t c, int) {
    a->Query(pts.data() + 3 * 100 * c, 100, vp.data() + 100 * c, gp.data() + 300 * c);
  });
  EXPECT_EQ(vp, va);
  // A corrupt cache file is rebuilt, not trusted.
  for (const auto& e : std::filesystem::directory_iterator(dir)) WriteFileAtomic(e.path().string(), "garbage");
  auto c = Sdf::BuildCached(box, SdfOptions{.voxel_m = 0.0004}, dir, &loaded);
  EXPECT_FALSE(loaded);
  EXPECT_THROW(Sdf::Load(dir + "/none.safetensors"), Error);
}

TEST(Sdf, AutomateSocketsMatchExactDistance) {
  const std::string dir = std::string(IWM_SHARED_DIR) + "/assets/automate";
  if (!std::filesystem::exists(dir + "/mesh")) GTEST_SKIP() << "AutoMate assets absent (" << dir << ")";
  // Two sockets (the CI budget allows two builds): one with defects repaired on load (00083)
  // and one of the tightest-clearance kind (00783, 0.04 mm).
  for (const char* id : {"00083", "00783"}) {
    TriMesh m = LoadMesh(dir + "/mesh/" + id + "/asset_socket.obj");
    ValidateMesh(m);
    const MeshQuery q(m);
    SdfOptions o;
    o.gap_m = 0.0004;  // the median AutoMate gap: voxel 0.2 mm
    auto sdf = Sdf::BuildCached(m, o, std::string(IWM_TEST_TMP) + "/assets_sdf_automate");
    const ErrorStats s =
        Compare(*sdf, BoundingBox(m), [&](const Vector3d& x) { return q.SignedDistance(x); }, 5000, 4);
    EXPECT_LE(s.p99, 2e-5) << id;
    EXPECT_EQ(s.wrong_sign_far, 0) << id;
    RecordProperty(std::string("max_error_um_") + id, static_cast<int>(s.max * 1e6));
    std::printf("%s: voxel %.2f mm, p99 %.4f mm, max %.4f mm, %.1f MB\n", id, sdf->voxel() * 1e3, s.p99 * 1e3,
                s.max * 1e3, sdf->MemoryBytes() / 1e6);
  }
}

}  // namespace
}  // namespace iwm::assets
