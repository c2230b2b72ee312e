// Signed distance fields: accuracy against analytic shapes and exact point-to-mesh distances
// (including shared AutoMate sockets), sign on imperfect meshes, cache, batched and parallel
// queries.
#include "assets/sdf.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>

#include "assets/generator.h"
#include "assets/mesh_io.h"
#include "assets/mesh_props.h"
#include "assets/mesh_query.h"
#include "assets/mesh_validate.h"
#include "assets/sampling.h"
#include "assets/sdf_check.h"
#include "core/atomic_file.h"
#include "core/error.h"
#include "core/rng.h"
#include "core/safetensors.h"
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

// Points near the surface of a box [lo, hi] whose exact |d| <= 2 mm: half uniform in the box
// grown by 3 mm, half concentrated around its 12 edges and 8 corners (offset 2 mm * u^3).
ErrorStats CompareBox(const Sdf& sdf, const Vector3d& lo, const Vector3d& hi, int n,
                      uint64_t seed) {
  Rng rng(seed);
  std::vector<double> err;
  ErrorStats s;
  while (static_cast<int>(err.size()) < n) {
    Vector3d p;
    if (err.size() % 2 == 0) {
      for (int k = 0; k < 3; ++k) p[k] = rng.Uniform(lo[k] - 0.003, hi[k] + 0.003);
    } else {
      // A point on an edge (two coordinates at a bound, one free) or a corner, then an offset.
      const int free_axis = static_cast<int>(rng.Below(4));  // 3 = corner
      for (int k = 0; k < 3; ++k)
        p[k] = k == free_axis ? rng.Uniform(lo[k], hi[k]) : (rng.Below(2) ? hi[k] : lo[k]);
      Vector3d dir(rng.Normal(), rng.Normal(), rng.Normal());
      const double u = rng.Uniform();
      p += 0.002 * u * u * u * dir.normalized();
    }
    const double d = BoxSdf(p, lo, hi);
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
  const Aabb b = BoundingBox(box);
  for (double gap : {0.0004, 0.0008}) {  // voxel 0.2 and 0.4 mm
    SdfOptions o;
    o.gap_m = gap;
    auto sdf = Sdf::Build(box, o);
    EXPECT_NEAR(sdf->voxel(), gap / 2, 1e-12);
    const ErrorStats s = CompareBox(*sdf, b.lo, b.hi, 40000, 1);
    EXPECT_LE(s.max, 2e-5) << "max |error| within 2 mm of the surface (m), voxel " << sdf->voxel();
    EXPECT_EQ(s.wrong_sign_far, 0);
    // The library's own checker agrees (exact distances from MeshQuery).
    const SdfCheckReport r =
        CheckSdf(box, *sdf, {.random_points = 5000, .edge_points = 5000, .seed = 2});
    EXPECT_LE(r.max_error, 2e-5);
    EXPECT_EQ(r.wrong_sign_far, 0);
    EXPECT_GT(r.edge_points, 4000);
    EXPECT_LE(r.max_gradient_error, 0.15);
  }
  SdfOptions o;
  o.gap_m = 0.0004;
  auto sdf = Sdf::Build(box, o);
  // Gradient: unit and along the face normal in a face region.
  Vector3d g;
  const double v = sdf->ValueAndGradient({0.005, 0.01, 0.0285}, &g);
  EXPECT_NEAR(v, 0.0015, 1e-6);
  // Values are stored as int16 steps of ~0.15 um, so the gradient is good to ~1e-3.
  EXPECT_NEAR(g.z(), 1.0, 2e-3);
  EXPECT_NEAR(g.norm(), 1.0, 2e-3);
  // Beside an edge, outside both faces: the gradient points away from the edge.
  const double ve = sdf->ValueAndGradient({0.0205, 0.01, 0.0275}, &g);
  EXPECT_NEAR(ve, std::sqrt(2.0) * 0.0005, 2e-5);
  EXPECT_NEAR(g.x(), std::sqrt(0.5), 0.02);
  EXPECT_NEAR(g.z(), std::sqrt(0.5), 0.02);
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
  SdfOptions o;
  o.gap_m = p.clearance_m;
  auto sdf = Sdf::Build(*a.plug, o);
  const SdfCheckReport r =
      CheckSdf(*a.plug, *sdf, {.random_points = 20000, .edge_points = 10000, .seed = 2});
  EXPECT_LE(r.max_error, 2e-5);
  EXPECT_EQ(r.wrong_sign_far, 0);
  EXPECT_GT(r.edge_points, 9000);
  // Against the analytic cylinder: the 48-gon's apothem is the radius, so on a face normal the
  // field is the cylinder's (between faces the polygon lies up to r (1/cos(pi/48) - 1) = 21 um
  // outside the circle).
  EXPECT_NEAR(sdf->Value({0.0085, 0.0, p.floor_m + 0.01}), -0.0015, 2e-5);
  EXPECT_NEAR(sdf->Value({0.0110, 0.0, p.floor_m + 0.01}), 0.0010, 2e-5);
  // And the socket around it (a pocket 0.4 mm wider: concave edges and the entry rim).
  auto socket = Sdf::Build(*a.socket, o);
  const SdfCheckReport rs =
      CheckSdf(*a.socket, *socket, {.random_points = 20000, .edge_points = 10000, .seed = 3});
  EXPECT_LE(rs.max_error, 2e-5);
  EXPECT_EQ(rs.wrong_sign_far, 0);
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
  // An open mesh's field keeps its winding-number hierarchy (rebuilt on load): the loaded field
  // answers identically, and it agrees in sign with the exact winding number near the lid.
  const std::string path = std::string(IWM_TEST_TMP) + "/assets_sdf_open.safetensors";
  MakeDirs(IWM_TEST_TMP);
  sdf->Save(path);
  auto loaded = Sdf::Load(path);
  std::vector<double> pts;
  for (int i = 0; i < 4000; ++i)
    for (int k = 0; k < 3; ++k)
      pts.push_back(k == 2 ? rng.Uniform(0.018, 0.022) : rng.Uniform(-0.002, 0.022));
  std::vector<double> va(4000), vb(4000);
  sdf->Query(pts.data(), 4000, va.data(), nullptr);
  loaded->Query(pts.data(), 4000, vb.data(), nullptr);
  EXPECT_EQ(va, vb);
  // The hierarchy is rebuilt from the stored triangles with their corners welded again, so it
  // is the built one (not a soup in which every edge is a boundary edge).
  EXPECT_EQ(loaded->MemoryBytes(), sdf->MemoryBytes());
  const SdfCheckReport r =
      CheckSdf(m, *sdf, {.random_points = 10000, .edge_points = 5000, .seed = 6});
  EXPECT_EQ(r.wrong_sign_far, 0);
}

// The bound the build uses to carry the winding side along the lattice of an open mesh: over
// a ball free of the surface, w changes by no more than the ball's radius times the bound;
// checked against finite differences of the exact winding number, and 0 on a closed box.
TEST(Sdf, WindingGradientBoundHoldsOnAnOpenMesh) {
  const TriMesh closed = testing::Box(0.02, 0.02, 0.02);
  EXPECT_EQ(MeshQuery(closed).WindingGradientBound(Vector3d(0.03, 0.01, 0.01), 0.001), 0.0);
  TriMesh m = closed;
  m.faces.conservativeResize(10, 3);  // no top
  const MeshQuery q(m);
  Rng rng(11);
  int checked = 0;
  double tightest = 1e300;
  for (int i = 0; i < 3000; ++i) {
    const Vector3d p(rng.Uniform(-0.01, 0.03), rng.Uniform(-0.01, 0.03), rng.Uniform(-0.01, 0.03));
    const double clear = std::sqrt(q.ClosestPoint(p).dist2);
    const double r = 0.5 * clear;
    const double bound = q.WindingGradientBound(p, r);
    ASSERT_TRUE(bound >= 0) << "at " << p.transpose();
    for (int k = 0; k < 4; ++k) {
      Vector3d dir(rng.Normal(), rng.Normal(), rng.Normal());
      const Vector3d x = p + r * dir.normalized();
      const double dw = std::abs(q.WindingNumberExact(x) - q.WindingNumberExact(p));
      ASSERT_LE(dw, r * bound * (1 + 1e-9) + 1e-12)
          << "at " << p.transpose() << " to " << x.transpose();
      if (dw > 1e-3) tightest = std::min(tightest, r * bound / dw);
      ++checked;
    }
  }
  EXPECT_EQ(checked, 12000);
  EXPECT_LT(tightest, 50.0);  // the bound is not vacuous somewhere
  // Where w is known, SignedClosest takes the given side instead of evaluating it (beside a
  // side wall, whose faces touch the open top, w decides the sign).
  const Vector3d beside(0.021, 0.01, 0.019);
  const MeshQuery::Signed evaluated = q.SignedClosest(beside);
  ASSERT_TRUE(std::isfinite(evaluated.w));
  EXPECT_GT(evaluated.d, 0.0);
  EXPECT_GT(q.SignedClosest(beside, -1, -1).d, 0.0);
  const MeshQuery::Signed forced = q.SignedClosest(beside, -1, 1);
  EXPECT_NEAR(forced.d, -evaluated.d, 1e-15);
  EXPECT_FALSE(std::isfinite(forced.w));
}

TEST(Sdf, SignRightWhereFacesOverlapOrCoincide) {
  // Three boxes joined without merging: A and B overlap (B's faces cross A's and lie inside it),
  // C sits on A (A's top and C's bottom coincide with opposite normals), and A's and B's
  // bottoms coincide with the same normal. The solid is their union; pseudo-normals of the
  // buried and coincident faces point the wrong way, so the sign must come from the winding
  // number there.
  const TriMesh a = testing::Box(0.02, 0.02, 0.02);
  const TriMesh b = testing::Box(0.02, 0.02, 0.02, 0.01, 0.005, 0.0);
  const TriMesh c = testing::Box(0.02, 0.02, 0.02, 0.0, 0.0, 0.02);
  const TriMesh m = testing::Join(testing::Join(a, b), c);
  auto in_box = [](const Vector3d& p, const Vector3d& lo) {
    return (p.array() > lo.array()).all() && (p.array() < lo.array() + 0.02).all();
  };
  auto inside = [&](const Vector3d& p) {
    return in_box(p, {0, 0, 0}) || in_box(p, {0.01, 0.005, 0}) || in_box(p, {0, 0, 0.02});
  };
  const MeshQuery q(m);
  EXPECT_GT(q.num_suspect_faces(), 0);
  for (double gap : {0.0004, 0.0008}) {
    SdfOptions o;
    o.gap_m = gap;
    auto sdf = Sdf::Build(m, o);
    Rng rng(11);
    int checked = 0, wrong = 0, wrong_near = 0;
    std::vector<double> pts;
    while (checked < 20000) {
      // Half the points near the buried and coincident faces (x in 8..22 mm or z near 20 mm).
      Vector3d p(rng.Uniform(-0.002, 0.032), rng.Uniform(-0.002, 0.027),
                 rng.Uniform(-0.002, 0.042));
      if (checked % 2) {
        if (rng.Below(2))
          p.x() = rng.Uniform(0.008, 0.022);
        else
          p.z() = rng.Uniform(0.018, 0.022);
      }
      const double u = q.UnsignedDistance(p);
      if (u > 0.002) continue;
      ++checked;
      const bool wrong_sign = (sdf->Value(p) < 0) != inside(p);
      if (wrong_sign && u > sdf->voxel()) ++wrong;
      if (wrong_sign && u > 1e-5) ++wrong_near;
      pts.insert(pts.end(), p.data(), p.data() + 3);
    }
    // The winding cells survive the cache: a loaded field answers identically.
    const std::string path = std::string(IWM_TEST_TMP) + "/assets_sdf_overlap.safetensors";
    MakeDirs(IWM_TEST_TMP);
    sdf->Save(path);
    auto loaded = Sdf::Load(path);
    const int64_t np = static_cast<int64_t>(pts.size() / 3);
    std::vector<double> va(np), vb(np);
    sdf->Query(pts.data(), np, va.data(), nullptr);
    loaded->Query(pts.data(), np, vb.data(), nullptr);
    EXPECT_EQ(va, vb);
    EXPECT_EQ(wrong, 0) << "wrong sign farther than one voxel, voxel " << sdf->voxel();
    EXPECT_EQ(wrong_near, 0) << "wrong sign farther than 10 um, voxel " << sdf->voxel();
    // Just above and below the coincident sheet (inside A or C) and beside a buried face.
    EXPECT_LT(sdf->Value({0.005, 0.01, 0.0201}), 0);
    EXPECT_LT(sdf->Value({0.005, 0.01, 0.0199}), 0);
    EXPECT_NEAR(sdf->Value({0.005, 0.01, 0.0203}), -0.0003, 2e-5);
    EXPECT_LT(sdf->Value({0.0102, 0.012, 0.01}), 0);  // beside B's buried face x = 10 mm
    EXPECT_LT(sdf->Value({0.0198, 0.012, 0.01}), 0);  // beside A's buried face x = 20 mm
    const SdfCheckReport r =
        CheckSdf(m, *sdf, {.random_points = 10000, .edge_points = 5000, .seed = 5});
    EXPECT_LE(r.max_error, 2e-5) << "worst at (" << r.worst_point.transpose() << "), exact "
                                 << r.worst_exact;
    EXPECT_EQ(r.wrong_sign_far, 0);
  }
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
  for (int i = 0; i < n; ++i)
    EXPECT_EQ(a->Value({pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]}), va[i]);
  // Concurrent const queries from the pool give the same answers.
  GlobalPool().ParallelFor(40, [&](size_t c, int) {
    a->Query(pts.data() + 3 * 100 * c, 100, vp.data() + 100 * c, gp.data() + 300 * c);
  });
  EXPECT_EQ(vp, va);
  // A corrupt cache file is rebuilt, not trusted.
  for (const auto& e : std::filesystem::directory_iterator(dir))
    WriteFileAtomic(e.path().string(), "garbage");
  auto c = Sdf::BuildCached(box, SdfOptions{.voxel_m = 0.0004}, dir, &loaded);
  EXPECT_FALSE(loaded);
  EXPECT_THROW(Sdf::Load(dir + "/none.safetensors"), Error);
  // Each rejected file is named in the error; a file of an older format is not misread.
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    const std::string path = e.path().string();
    WriteFileAtomic(path, "garbage");
    try {
      Sdf::Load(path);
      ADD_FAILURE() << "garbage accepted";
    } catch (const Error& err) {
      EXPECT_NE(std::string(err.what()).find(path), std::string::npos) << err.what();
    }
  }
  const std::string old_path = dir + "/old_format.safetensors";
  const double meta[8] = {0, 0, 0, 0.0004, 0.002, 1e-7, 0, 1};
  SaveSafetensors(old_path, {{"meta", TensorView{DType::kF64, {8}, meta}}},
                  {{"format", "iwm-sdf-6"}});
  try {
    Sdf::Load(old_path);
    ADD_FAILURE() << "old format accepted";
  } catch (const Error& err) {
    EXPECT_NE(std::string(err.what()).find("iwm-sdf-6"), std::string::npos) << err.what();
  }
}

TEST(Sdf, AutomateSocketsMatchExactDistance) {
  const std::string dir = std::string(IWM_SHARED_DIR) + "/assets/automate";
  if (!std::filesystem::exists(dir + "/mesh"))
    GTEST_SKIP() << "AutoMate assets absent (" << dir << ")";
  // Five sockets fit the CI budget (scripts/sdf_accuracy.lua checks all 90): one with defects
  // repaired on load (00083), the tightest-clearance kind with the largest box (00783, memory
  // cap), the densest mesh (00015, 10,624 faces), and two below.
  // Two former failures at the 0.4 mm voxel of wide or interpenetrating assemblies: 00615
  // (overlapping pieces and coincident faces: the sign was wrong 0.5 mm from the surface) and
  // 00014 (a thin slot inside trilinear cells: 0.077 mm error).
  const std::pair<const char*, double> cases[] = {{"00083", 0.0004},
                                                  {"00783", 0.0004},
                                                  {"00015", 0.0004},
                                                  {"00615", 0.0008},
                                                  {"00014", 0.0008}};
  for (const auto& [id, gap] : cases) {
    TriMesh m = LoadMesh(dir + "/mesh/" + id + "/asset_socket.obj");
    ValidateMesh(m);
    SdfOptions o;
    o.gap_m = gap;  // 0.4 mm: the median AutoMate gap (voxel 0.2 mm); 0.8 mm: voxel 0.4 mm
    auto sdf = Sdf::BuildCached(m, o, std::string(IWM_TEST_TMP) + "/assets_sdf_automate");
    const SdfCheckReport r =
        CheckSdf(m, *sdf, {.random_points = 20000, .edge_points = 10000, .seed = 4});
    EXPECT_LE(r.max_error, 2e-5) << id << " worst at (" << r.worst_point.transpose() << "), exact "
                                 << r.worst_exact;
    EXPECT_EQ(r.wrong_sign_far, 0) << id;
    EXPECT_GT(r.edge_points, 5000) << id;
    EXPECT_LE(sdf->MemoryBytes(), 32e6) << id;
    RecordProperty(std::string("max_error_um_") + id, static_cast<int>(r.max_error * 1e6));
    std::printf("%s: voxel %.3f mm, %d points (%d near edges), p99 %.4f mm, max %.4f mm, %.1f MB\n",
                id, sdf->voxel() * 1e3, r.points, r.edge_points, r.p99_error * 1e3,
                r.max_error * 1e3, sdf->MemoryBytes() / 1e6);
  }
}

// The batched query (eight points across SIMD lanes, exact cells answered in stages) returns
// the very bits of the scalar path (Value, ValueAndGradient) for every point: trilinear fine
// and coarse cells, exact cells, winding cells (overlapping and coincident faces), an open
// mesh whose winding cells evaluate w per query, points beyond the lattice, non-finite
// coordinates, every batch length around the lane width and the prefetching threshold, and
// calls without gradients.
TEST(Sdf, BatchedQueryBitIdenticalToScalar) {
  auto same = [](double a, double b) {
    return std::memcmp(&a, &b, sizeof a) == 0 || (std::isnan(a) && std::isnan(b));
  };
  TriMesh open_box = testing::Box(0.02, 0.02, 0.02);
  open_box.faces.conservativeResize(10, 3);
  const TriMesh overlap =
      testing::Join(testing::Join(testing::Box(0.02, 0.02, 0.02),
                                  testing::Box(0.02, 0.02, 0.02, 0.01, 0.005, 0.0)),
                    testing::Box(0.02, 0.02, 0.02, 0.0, 0.0, 0.02));
  GeneratorOptions gen;
  gen.seed = 3;
  gen.count = 12;
  const TriMesh socket = *BuildAssembly(DrawParams(gen, 5), "00006").socket;
  struct Case {
    const char* name;
    const TriMesh* mesh;
    SdfOptions options;
  };
  const Case cases[] = {{"open box", &open_box, SdfOptions{.voxel_m = 0.0005}},
                        {"overlapping boxes", &overlap, SdfOptions{.gap_m = 0.0008}},
                        {"generated socket", &socket, SdfOptions{.gap_m = 0.0006}}};
  for (const Case& c : cases) {
    auto sdf = Sdf::Build(*c.mesh, c.options);
    const Vector3d lo = sdf->origin(), hi = sdf->origin() + sdf->extent();
    Rng rng(21);
    std::vector<double> pts;
    // Near the surface (many exact and winding cells), anywhere in the lattice, and beyond it.
    Rng srng(4);
    const SurfaceSamples ss =
        Concat(SampleSurface(*c.mesh, 6000, srng), SampleSharpEdges(*c.mesh, 0.0003));
    for (int i = 0; i < ss.num(); ++i)
      for (int k = 0; k < 3; ++k) pts.push_back(ss.points(i, k) + rng.Uniform(-0.0006, 0.0006));
    for (int i = 0; i < 6000; ++i)
      for (int k = 0; k < 3; ++k) pts.push_back(rng.Uniform(lo[k] - 0.004, hi[k] + 0.004));
    const double inf = std::numeric_limits<double>::infinity(), nan = std::nan("");
    const double odd[][3] = {
        {nan, 0.01, 0.01}, {0.01, 0.01, inf}, {-inf, 0.0, 0.0}, {0.01, nan, nan}};
    for (const auto& o : odd) pts.insert(pts.end(), o, o + 3);
    const int64_t n = static_cast<int64_t>(pts.size() / 3);
    EXPECT_GT(sdf->CountExact(pts.data(), n), n / 20) << c.name;
    std::vector<double> ref(n), ref_g(3 * n);
    for (int64_t i = 0; i < n; ++i) {
      Vector3d g;
      ref[i] = sdf->ValueAndGradient({pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]}, &g);
      for (int k = 0; k < 3; ++k) ref_g[3 * i + k] = g[k];
      ASSERT_TRUE(same(ref[i], sdf->Value({pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]})))
          << c.name << " point " << i;
    }
    for (int k = 0; k < 4; ++k)
      EXPECT_TRUE(std::isnan(ref[n - 4 + k]) == (k != 1 && k != 2)) << c.name;
    // Whole batch, with and without gradients, then batches of every length 1..40 and around
    // 4096 (the prefetching threshold) at shifting offsets.
    std::vector<std::pair<int64_t, int64_t>> batches = {{0, n}};
    for (int64_t len = 1, at = 0; len <= 40; at += len, ++len) batches.push_back({at, len});
    for (int64_t len : {4095, 4096, 4097, 4103}) batches.push_back({n - len - 3, len});
    int64_t bad = 0;
    for (const auto& [at, len] : batches) {
      std::vector<double> v(len), g(3 * len), v_only(len);
      sdf->Query(pts.data() + 3 * at, len, v.data(), g.data());
      sdf->Query(pts.data() + 3 * at, len, v_only.data(), nullptr);
      for (int64_t i = 0; i < len; ++i) {
        bool ok = same(v[i], ref[at + i]) && same(v_only[i], ref[at + i]);
        for (int k = 0; k < 3; ++k) ok &= same(g[3 * i + k], ref_g[3 * (at + i) + k]);
        if (!ok && bad++ < 5)
          ADD_FAILURE() << c.name << ": point " << at + i << " (" << pts[3 * (at + i)] << ", "
                        << pts[3 * (at + i) + 1] << ", " << pts[3 * (at + i) + 2] << ") batched "
                        << v[i] << " scalar " << ref[at + i];
      }
    }
    EXPECT_EQ(bad, 0) << c.name;
    // Split over two threads (n is above twice the 4096-point minimum block): the same bits.
    std::vector<double> pv(n), pg(3 * n);
    sdf->QueryParallel(pts.data(), n, pv.data(), pg.data(), 2);
    int64_t bad_parallel = 0;
    for (int64_t i = 0; i < n; ++i) {
      bool ok = same(pv[i], ref[i]);
      for (int k = 0; k < 3; ++k) ok &= same(pg[3 * i + k], ref_g[3 * i + k]);
      bad_parallel += !ok;
    }
    EXPECT_GE(n, 2 * 4096) << c.name;
    EXPECT_EQ(bad_parallel, 0) << c.name;
  }
}

}  // namespace
}  // namespace iwm::assets
