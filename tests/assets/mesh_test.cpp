// Mesh I/O, validation (one test per defect class, on meshes built here), mass properties,
// exact queries and surface sampling.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <map>

#include "assets/mesh_io.h"
#include "assets/mesh_props.h"
#include "assets/mesh_query.h"
#include "assets/mesh_validate.h"
#include "assets/sampling.h"
#include "core/atomic_file.h"
#include "core/error.h"
#include "core/rng.h"
#include "test_meshes.h"

namespace iwm::assets {
namespace {

using testing::Box;
using testing::Join;

TEST(MeshValidate, CleanBoxHasNoIssues) {
  TriMesh m = Box(0.02, 0.03, 0.04);
  const ValidationReport r = ValidateMesh(m);
  EXPECT_TRUE(r.clean()) << r.Summary();
  EXPECT_TRUE(r.watertight());
  EXPECT_NEAR(r.volume, 0.02 * 0.03 * 0.04, 1e-15);
}

TEST(MeshValidate, Empty) {
  TriMesh m;
  m.name = "nothing.obj";
  const ValidationReport r = ValidateMesh(m);
  ASSERT_TRUE(r.Has("empty"));
  EXPECT_NE(r.errors[0].message.find("nothing.obj"), std::string::npos);
  EXPECT_THROW(ValidateOrThrow(m), Error);
}

TEST(MeshValidate, NonFiniteVertex) {
  TriMesh m = Box(0.02, 0.02, 0.02);
  m.vertices(3, 1) = std::nan("");
  m.vertices(5, 0) = INFINITY;
  const ValidationReport r = ValidateMesh(m);
  ASSERT_TRUE(r.Has("non_finite"));
  EXPECT_EQ(r.errors[0].count, 2);
}

TEST(MeshValidate, BadIndex) {
  TriMesh m = Box(0.02, 0.02, 0.02);
  m.faces(4, 2) = 99;
  EXPECT_TRUE(ValidateMesh(m).Has("bad_index"));
}

TEST(MeshValidate, AbsurdSize) {
  TriMesh big = Box(2.0, 0.1, 0.1);  // a 2 m part: millimetres read as metres?
  TriMesh tiny = Box(0.0005, 0.0005, 0.0005);
  EXPECT_TRUE(ValidateMesh(big).Has("absurd_size"));
  EXPECT_TRUE(ValidateMesh(tiny).Has("absurd_size"));
}

TEST(MeshValidate, NoEnclosedVolume) {
  TriMesh m;
  m.name = "flat";
  m.vertices.resize(4, 3);
  m.vertices << 0, 0, 0, 0.01, 0, 0, 0.01, 0.01, 0, 0, 0.01, 0;
  m.faces.resize(2, 3);
  m.faces << 0, 1, 2, 0, 2, 3;
  const ValidationReport r = ValidateMesh(m);
  EXPECT_TRUE(r.Has("no_volume")) << r.Summary();
  EXPECT_TRUE(r.Has("open_boundary"));
}

TEST(MeshValidate, DuplicateVerticesAreMerged) {
  TriMesh m = Box(0.02, 0.02, 0.02);
  // Give faces 0 and 1 their own copy of vertex 2.
  m.vertices.conservativeResize(9, 3);
  m.vertices.row(8) = m.vertices.row(2);
  m.faces(0, 1) = 8;
  m.faces(1, 1) = 8;
  EXPECT_FALSE(CheckMesh(m).watertight() && CheckMesh(m).warnings.empty());
  const ValidationReport r = ValidateMesh(m);
  EXPECT_TRUE(r.Has("duplicate_vertices"));
  EXPECT_EQ(r.merged_vertices, 1);
  EXPECT_EQ(m.num_vertices(), 8);
  EXPECT_TRUE(ValidateMesh(m).clean());
}

TEST(MeshValidate, DegenerateAndDuplicateFacesAreDropped) {
  TriMesh m = Box(0.02, 0.02, 0.02);
  m.faces.conservativeResize(14, 3);
  m.faces.row(12) << 0, 0, 1;        // repeated vertex
  m.faces.row(13) = m.faces.row(5);  // duplicate
  const ValidationReport r = ValidateMesh(m);
  EXPECT_TRUE(r.Has("degenerate_faces"));
  EXPECT_TRUE(r.Has("duplicate_faces"));
  EXPECT_EQ(m.num_faces(), 12);
  EXPECT_TRUE(ValidateMesh(m).clean());
}

TEST(MeshValidate, SliverIsRemovedWithoutOpeningTheSurface) {
  // Split the bottom edge 0-1 at its midpoint w with a zero-area sliver (0, 1, w) glued
  // to the two front faces: dropping the sliver alone would leave a hole.
  TriMesh m = Box(0.02, 0.02, 0.02);
  m.vertices.conservativeResize(9, 3);
  m.vertices.row(8) << 0.01, 0, 0;
  // Front face (y = 0) faces {0,1,4} and {1,5,4} become {0,8,4}, {8,1,5}, {8,5,4}.
  m.faces.row(4) << 0, 8, 4;
  m.faces.row(5) << 8, 1, 5;
  m.faces.conservativeResize(14, 3);
  m.faces.row(12) << 8, 5, 4;
  m.faces.row(13) << 0, 1, 8;  // the sliver, against the bottom face {0,2,1}
  ASSERT_TRUE(CheckMesh(m).watertight());
  const ValidationReport r = ValidateMesh(m);
  EXPECT_TRUE(r.Has("degenerate_faces"));
  EXPECT_TRUE(r.watertight()) << r.Summary();
  const ValidationReport again = ValidateMesh(m);
  EXPECT_TRUE(again.clean()) << again.Summary();
  EXPECT_NEAR(again.volume, 8e-6, 1e-15);
}

TEST(MeshValidate, InconsistentOrientationIsFixed) {
  TriMesh m = Box(0.02, 0.02, 0.02);
  std::swap(m.faces(3, 1), m.faces(3, 2));
  const ValidationReport r = ValidateMesh(m);
  EXPECT_TRUE(r.Has("inconsistent_orientation"));
  EXPECT_EQ(r.flipped_faces, 1);
  EXPECT_TRUE(ValidateMesh(m).clean());
}

TEST(MeshValidate, InwardOrientationIsFixed) {
  TriMesh m = Box(0.02, 0.02, 0.02);
  m.faces.col(1).swap(m.faces.col(2));
  EXPECT_LT(SignedVolume(m), 0);
  const ValidationReport r = ValidateMesh(m);
  EXPECT_TRUE(r.Has("inward_orientation"));
  EXPECT_GT(SignedVolume(m), 0);
  EXPECT_TRUE(ValidateMesh(m).clean());
}

TEST(MeshValidate, NonManifoldEdge) {
  // Two boxes sharing the edge x = 0.02, y = 0.02 (welded): four faces on that edge.
  TriMesh m = Join(Box(0.02, 0.02, 0.02), Box(0.02, 0.02, 0.02, 0.02, 0.02, 0));
  const ValidationReport r = ValidateMesh(m);
  EXPECT_TRUE(r.Has("non_manifold_edges")) << r.Summary();
  EXPECT_EQ(r.non_manifold_edges, 1);
  EXPECT_TRUE(r.ok());
}

TEST(MeshValidate, OpenBoundary) {
  TriMesh m = Box(0.02, 0.02, 0.02);
  m.faces.conservativeResize(11, 3);  // drop one top triangle
  const ValidationReport r = ValidateMesh(m);
  EXPECT_TRUE(r.Has("open_boundary"));
  EXPECT_EQ(r.boundary_edges, 3);
  EXPECT_TRUE(r.ok()) << "an open mesh still encloses volume";
}

TEST(MeshValidate, SeveralPieces) {
  TriMesh m = Join(Box(0.01, 0.01, 0.01), Box(0.01, 0.01, 0.01, 0.05, 0, 0));
  const ValidationReport r = ValidateMesh(m);
  EXPECT_TRUE(r.Has("several_pieces"));
  EXPECT_EQ(r.components, 2);
  EXPECT_NE(r.Summary().find("test box+test box"), std::string::npos);
}

TEST(MassProperties, BoxMatchesAnalytic) {
  const double a = 0.02, b = 0.03, c = 0.05, rho = 8000;
  const MassProperties mp = ComputeMassProperties(Box(a, b, c, 0.1, -0.2, 0.3), rho);
  const double m = rho * a * b * c;
  EXPECT_NEAR(mp.mass, m, 1e-12);
  EXPECT_NEAR(mp.com.x(), 0.1 + a / 2, 1e-12);
  EXPECT_NEAR(mp.com.y(), -0.2 + b / 2, 1e-12);
  EXPECT_NEAR(mp.com.z(), 0.3 + c / 2, 1e-12);
  EXPECT_NEAR(mp.inertia_com(0, 0), m / 12 * (b * b + c * c), 1e-12);
  EXPECT_NEAR(mp.inertia_com(1, 1), m / 12 * (a * a + c * c), 1e-12);
  EXPECT_NEAR(mp.inertia_com(2, 2), m / 12 * (a * a + b * b), 1e-12);
  EXPECT_NEAR(mp.inertia_com(0, 1), 0, 1e-14);
  EXPECT_NEAR(mp.inertia_com(1, 2), 0, 1e-14);
  EXPECT_THROW(ComputeMassProperties(Box(a, b, c), -1), Error);
}

TEST(MeshIo, SaveAndLoadEveryFormat) {
  const std::string dir = std::string(IWM_TEST_TMP) + "/assets_mesh_io";
  std::filesystem::create_directories(dir);
  const TriMesh box = Box(0.02, 0.03, 0.04, 0.001, 0.002, 0.003);
  for (const char* ext : {".obj", ".stl", ".ply"}) {
    const std::string path = dir + "/box" + ext;
    SaveMesh(box, path);
    TriMesh back = LoadMesh(path);
    EXPECT_EQ(back.num_faces(), 12) << ext;
    EXPECT_EQ(back.num_vertices(), 8) << ext << " (STL needs welding)";
    const ValidationReport r = ValidateMesh(back);
    EXPECT_TRUE(r.clean()) << ext << ": " << r.Summary();
    EXPECT_NEAR(r.volume, 0.02 * 0.03 * 0.04, 1e-10) << ext;  // assimp keeps float coordinates
    EXPECT_NEAR(BoundingBox(back).lo.x(), 0.001, 1e-7) << ext;
  }
  EXPECT_EQ(LoadMesh(dir + "/box.obj", 1000.0).vertices.maxCoeff() > 40, true);
  EXPECT_THROW(LoadMesh(dir + "/missing.obj"), Error);
  EXPECT_THROW(SaveMesh(box, dir + "/box.xyz"), Error);
  // A corrupt file is an error naming it, not a crash.
  std::FILE* f = std::fopen((dir + "/bad.ply").c_str(), "w");
  std::fputs("ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n", f);
  std::fclose(f);
  try {
    LoadMesh(dir + "/bad.ply");
    ADD_FAILURE() << "corrupt PLY loaded";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("bad.ply"), std::string::npos) << e.what();
  }
  // A small file whose header claims 1e9 vertices is refused before anything is allocated
  // for them (assimp took 3.2 GB for it): 12 bytes per float vertex, 1 per face's count.
  f = std::fopen((dir + "/huge.ply").c_str(), "wb");
  std::fputs(
      "ply\nformat binary_little_endian 1.0\nelement vertex 1000000000\nproperty float x\n"
      "property float y\nproperty float z\nelement face 1\nproperty list uchar int "
      "vertex_indices\nend_header\n0123456789",
      f);
  std::fclose(f);
  try {
    LoadMesh(dir + "/huge.ply");
    ADD_FAILURE() << "a PLY claiming 1e9 vertices in a few bytes loaded";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("huge.ply"), std::string::npos) << m;
    EXPECT_NE(m.find("element counts need at least 12000000001 bytes"), std::string::npos) << m;
  }
}

// Loads path and returns the iwm::Error message ("" if it loaded).
std::string LoadError(const std::string& path) {
  try {
    LoadMesh(path);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

void WriteBytes(const std::string& path, const std::string& bytes) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  ASSERT_NE(f, nullptr) << path;
  std::fwrite(bytes.data(), 1, bytes.size(), f);
  std::fclose(f);
}

TEST(MeshIo, CountsAndCoordinatesCheckedBeforeUse) {
  const std::string dir = std::string(IWM_TEST_TMP) + "/assets_mesh_counts";
  std::filesystem::create_directories(dir);
  // Writes name, loads it, expects an error containing needle ("" : expects a load).
  auto expect = [&](const std::string& name, const std::string& bytes, const std::string& needle) {
    WriteBytes(dir + "/" + name, bytes);
    const std::string m = LoadError(dir + "/" + name);
    if (needle.empty())
      EXPECT_EQ(m, "") << name;
    else
      EXPECT_NE(m.find(name + needle), std::string::npos) << m;
  };
  // A binary STL claiming 85899346 triangles in 88 bytes: 50 x that count is 2^32 + 4, so a
  // 32-bit size check passes and a reader would run gigabytes past the end.
  std::string stl(80, 'x');
  const uint32_t count = 85899346;
  stl.append(reinterpret_cast<const char*>(&count), 4);
  stl.append(4, '\0');
  expect("huge.stl", stl,
         ": the binary STL header claims 85899346 triangles, which need "
         "4294967384 bytes (got 88 bytes");
  // Truncated: the header claims 12 triangles, the file holds 2.
  SaveMesh(Box(0.02, 0.02, 0.02), dir + "/box.stl");
  std::string bytes = ReadFile(dir + "/box.stl");
  expect("short.stl", bytes.substr(0, 84 + 2 * 50),
         ": the binary STL header claims 12 triangles, which need 684 bytes (got 184 bytes");
  // OBJ: indices past the vertex count, past 64 bits, before the first vertex.
  const std::string verts = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
  expect("far.obj", verts + "f 1 2 3\nf 1 2 4000000000\n",
         ":5: face index 4000000000 is out of range (the file has 3 vertices");
  expect("overflow.obj", verts + "f 1 2 99999999999999999999999\n",
         ":4: face index 99999999999999999999999 is out of range");
  expect("back.obj", verts + "f -1 -2 -4\n",
         ":4: face index -4 is out of range (3 vertices so far");
  expect("relative.obj", verts + "f -3 -2/1 -1//1\n", "");  // relative indices are valid OBJ
  // A NaN or infinite vertex is named, not welded into another one.
  expect("nan.obj", verts + "v nan 0 0\nf 1 2 3\nf 1 2 4\n",
         ":4: vertex 4 has coordinate nan (expected finite numbers)");
  expect("inf.obj", verts + "v 0 -inf 0\nf 1 2 3\nf 1 2 4\n", ":4: vertex 4 has coordinate -inf");
  // Binary STL with a NaN coordinate: named after assimp has read it.
  const float nan = std::nanf("");
  std::memcpy(&bytes[84 + 12], &nan, 4);  // triangle 0, first corner, x
  expect("nan.stl", bytes, ": vertex ");
  // A finite mesh whose scale overflows double.
  WriteBytes(dir + "/big.obj", "v 1e300 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\n");
  try {
    LoadMesh(dir + "/big.obj", 1e10);
    ADD_FAILURE() << "coordinates scaled past double's range loaded";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("x scale 1e+10 (expected finite coordinates)"),
              std::string::npos)
        << e.what();
  }
}

TEST(MeshQuery, DistanceAndWindingOnABox) {
  const TriMesh box = Box(0.02, 0.02, 0.02);
  const MeshQuery q(box);
  EXPECT_NEAR(q.SignedDistance({0.01, 0.01, 0.01}), -0.01, 1e-15);
  EXPECT_NEAR(q.SignedDistance({0.01, 0.01, 0.025}), 0.005, 1e-15);
  EXPECT_NEAR(q.SignedDistance({0.023, 0.024, 0.01}), 0.005, 1e-15);  // edge region
  EXPECT_NEAR(q.SignedDistance({-0.003, -0.004, -0.012}), std::sqrt(9 + 16 + 144) * 1e-3, 1e-15);
  EXPECT_NEAR(q.WindingNumber({0.01, 0.005, 0.002}), 1.0, 1e-6);
  EXPECT_NEAR(q.WindingNumber({0.05, 0.005, 0.002}), 0.0, 1e-6);
  EXPECT_NEAR(q.WindingNumberExact({0.01, 0.005, 0.002}), 1.0, 1e-12);
}

TEST(MeshQuery, OpenMeshSignFromWindingNumber) {
  TriMesh m = Box(0.02, 0.02, 0.02);
  m.faces.conservativeResize(10, 3);  // the whole top (z = 0.02) is missing
  const MeshQuery q(m);
  EXPECT_LT(q.SignedDistance({0.01, 0.01, 0.012}), 0);  // inside, below the hole
  EXPECT_GT(q.SignedDistance({0.01, 0.01, 0.03}), 0);   // above the hole
  EXPECT_GT(q.SignedDistance({0.03, 0.01, 0.01}), 0);
  EXPECT_LT(q.SignedDistance({0.01, 0.01, 0.004}), 0);
}

// A box of side s whose sides are n x n grids of squares (two faces each), corners welded,
// with the vertices off the box's edges moved by up to `jitter` along the side's normal: many
// faces on the sides of BVH boxes (distance ties) when jitter is 0.
TriMesh GridBox(int n, double s, double jitter, uint64_t seed) {
  std::vector<Eigen::Vector3d> verts;
  std::map<std::array<int, 3>, int> index;
  Rng rng(seed);
  auto vertex = [&](std::array<int, 3> g) {
    auto it = index.find(g);
    if (it != index.end()) return it->second;
    Eigen::Vector3d v(g[0] * s / n, g[1] * s / n, g[2] * s / n);
    int on_edge = 0;
    for (int k = 0; k < 3; ++k) on_edge += g[k] == 0 || g[k] == n;
    if (on_edge == 1)
      for (int k = 0; k < 3; ++k)
        if (g[k] == 0 || g[k] == n) v[k] += jitter * rng.Uniform(-1, 1);
    index[g] = static_cast<int>(verts.size());
    verts.push_back(v);
    return index[g];
  };
  std::vector<std::array<int, 3>> faces;
  for (int axis = 0; axis < 3; ++axis)
    for (int side = 0; side <= n; side += n)
      for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
          int q[4];
          for (int c = 0; c < 4; ++c) {
            std::array<int, 3> g;
            g[axis] = side;
            g[(axis + 1) % 3] = i + (c == 1 || c == 2);
            g[(axis + 2) % 3] = j + (c >= 2);
            q[c] = vertex(g);
          }
          if (side == 0) std::swap(q[1], q[3]);  // outward on both sides
          faces.push_back({q[0], q[1], q[2]});
          faces.push_back({q[0], q[2], q[3]});
        }
  TriMesh m;
  m.name = "grid box";
  m.vertices.resize(static_cast<int>(verts.size()), 3);
  for (size_t i = 0; i < verts.size(); ++i)
    m.vertices.row(static_cast<int>(i)) = verts[i].transpose();
  m.faces.resize(static_cast<int>(faces.size()), 3);
  for (size_t f = 0; f < faces.size(); ++f)
    for (int k = 0; k < 3; ++k) m.faces(static_cast<int>(f), k) = faces[f][k];
  return m;
}

// TriangleDist2Lanes gives SquaredDistance(ClosestOnTriangle) bit for bit, and the packet walks
// (ClosestPoints, FacesWithinDist2s, WindingNumbers) give what one walk per point gives, bit for bit, including
// ties between faces (points on the grid of a grid box) and bounded searches that find nothing.
TEST(MeshQuery, PacketWalksMatchOnePointWalks) {
  Rng rng(7);
  {
    double xs[64], ys[64], zs[64], d2[64];
    for (int t = 0; t < 3000; ++t) {
      Eigen::Vector3d a(rng.Uniform(-1, 1), rng.Uniform(-1, 1), rng.Uniform(-1, 1));
      Eigen::Vector3d b(rng.Uniform(-1, 1), rng.Uniform(-1, 1), rng.Uniform(-1, 1));
      Eigen::Vector3d c(rng.Uniform(-1, 1), rng.Uniform(-1, 1), rng.Uniform(-1, 1));
      if (t % 7 == 0) c = a;               // degenerate: a point twice
      if (t % 11 == 0) c = 0.5 * (a + b);  // degenerate: collinear
      for (int m = 0; m < 64; ++m) {
        xs[m] = 2 * rng.Uniform(-1, 1);
        ys[m] = 2 * rng.Uniform(-1, 1);
        zs[m] = 2 * rng.Uniform(-1, 1);
      }
      const int n = 1 + t % 64;
      TriangleDist2Lanes(xs, ys, zs, n, a, b, c, d2);
      for (int m = 0; m < n; ++m) {
        const Eigen::Vector3d p(xs[m], ys[m], zs[m]);
        int feature;
        const double want = SquaredDistance(ClosestOnTriangle(p, a, b, c, &feature), p);
        ASSERT_EQ(std::memcmp(&want, &d2[m], sizeof(double)), 0)
            << "triangle " << t << " point " << m << ": " << want << " vs " << d2[m];
      }
    }
  }
  for (const double jitter : {0.0, 0.0004}) {
    const TriMesh mesh = GridBox(6, 0.02, jitter, 3);
    const MeshQuery q(mesh);
    int found_none = 0, ties = 0;
    for (int t = 0; t < 600; ++t) {
      const int n = 1 + t % MeshQuery::kPacket;
      double xs[8], ys[8], zs[8], bound[8], radius[8];
      int seeds[3];
      for (int m = 0; m < n; ++m) {
        if (t % 3 == 0) {  // on the grid (points equidistant from several faces)
          xs[m] = 0.02 / 6 * rng.Below(9) - 0.005;
          ys[m] = 0.02 / 6 * rng.Below(9) - 0.005;
          zs[m] = 0.02 / 6 * rng.Below(9) - 0.005;
        } else {
          xs[m] = rng.Uniform(-0.01, 0.03);
          ys[m] = rng.Uniform(-0.01, 0.03);
          zs[m] = rng.Uniform(-0.01, 0.03);
        }
        bound[m] = t % 5 == 1 ? std::pow(rng.Uniform(0, 0.004), 2) : 1e300;
        radius[m] = rng.Uniform(0, 0.008);
      }
      const int num_seeds = t % 4;
      for (int s = 0; s < num_seeds; ++s) seeds[s] = static_cast<int>(rng.Below(mesh.num_faces()));
      MeshQuery::Closest got[8];
      q.ClosestPoints(xs, ys, zs, n, bound, seeds, num_seeds, got);
      std::vector<std::pair<double, int>> lists[8];
      std::vector<std::pair<double, int>>* outs[8];
      for (int m = 0; m < n; ++m) outs[m] = &lists[m];
      q.FacesWithinDist2s(xs, ys, zs, n, radius, outs);
      for (int m = 0; m < n; ++m) {
        const Eigen::Vector3d p(xs[m], ys[m], zs[m]);
        const MeshQuery::Closest want = q.ClosestPoint(p, bound[m]);
        ASSERT_EQ(got[m].face, want.face)
            << "jitter " << jitter << " packet " << t << " point " << m;
        ASSERT_EQ(std::memcmp(&got[m].dist2, &want.dist2, sizeof(double)), 0);
        if (want.face < 0) {
          ++found_none;
          continue;
        }
        ASSERT_EQ(got[m].feature, want.feature);
        ASSERT_EQ(std::memcmp(got[m].point.data(), want.point.data(), 3 * sizeof(double)), 0);
        std::vector<std::pair<double, int>> within;
        q.FacesWithinDist2(p, radius[m], &within);
        ASSERT_EQ(lists[m], within) << "jitter " << jitter << " packet " << t << " point " << m;
        if (m == 0) {  // WindingNumbers, bit for bit (lanes past n are not written)
          double w[8];
          if (n < 8) w[n] = -7;
          q.WindingNumbers(xs, ys, zs, n, w);
          for (int k = 0; k < n; ++k) {
            const double want_w = q.WindingNumber(Eigen::Vector3d(xs[k], ys[k], zs[k]));
            ASSERT_EQ(std::memcmp(&w[k], &want_w, sizeof(double)), 0)
                << "winding, packet " << t << " point " << k;
          }
          if (n < 8) {
            EXPECT_EQ(w[n], -7);
          }
        }
        std::vector<std::pair<double, int>> near;
        q.FacesWithinDist2(p, std::sqrt(want.dist2) * (1 + 1e-12), &near);
        ties += near.size() > 1 && near[0].first == near[1].first;
      }
    }
    EXPECT_GT(found_none, 10);  // the bounded searches were exercised
    if (jitter == 0) {
      EXPECT_GT(ties, 50);
    }
  }
  {  // an open mesh: w varies smoothly
    TriMesh open = GridBox(4, 0.02, 0.0, 5);
    open.faces.conservativeResize(open.num_faces() - 8, 3);
    const MeshQuery q(open);
    ASSERT_FALSE(q.balanced());
    for (int t = 0; t < 50; ++t) {
      double xs[8], ys[8], zs[8], w[8];
      for (int m = 0; m < 8; ++m) {
        xs[m] = rng.Uniform(-0.01, 0.03);
        ys[m] = rng.Uniform(-0.01, 0.03);
        zs[m] = rng.Uniform(-0.01, 0.03);
      }
      q.WindingNumbers(xs, ys, zs, 8, w);
      for (int m = 0; m < 8; ++m) {
        const double want_w = q.WindingNumber(Eigen::Vector3d(xs[m], ys[m], zs[m]));
        ASSERT_EQ(std::memcmp(&w[m], &want_w, sizeof(double)), 0)
            << "open mesh winding, point " << m;
      }
    }
  }
  const MeshQuery q(Box(0.02, 0.02, 0.02));
  double x[9] = {}, bound[9] = {};
  MeshQuery::Closest out[9];
  EXPECT_THROW(q.ClosestPoints(x, x, x, 0, bound, nullptr, 0, out), Error);
  EXPECT_THROW(q.ClosestPoints(x, x, x, 9, bound, nullptr, 0, out), Error);
  EXPECT_THROW(q.WindingNumbers(x, x, x, 9, bound), Error);
  const int bad_seed = 12;
  EXPECT_THROW(q.ClosestPoints(x, x, x, 1, bound, &bad_seed, 1, out), Error);
}

TEST(Sampling, EvenSeededAndOnTheSurface) {
  const TriMesh box = Box(0.02, 0.02, 0.02);
  Rng r1(5), r2(5);
  const SurfaceSamples a = SampleSurface(box, 600, r1), b = SampleSurface(box, 600, r2);
  ASSERT_EQ(a.num(), 600);
  EXPECT_EQ(a.points, b.points);
  const MeshQuery q(box);
  double min_gap = 1e9;
  for (int i = 0; i < a.num(); ++i) {
    EXPECT_LT(q.UnsignedDistance(a.points.row(i).transpose()), 1e-12);
    EXPECT_NEAR(a.normals.row(i).norm(), 1.0, 1e-12);
    for (int j = 0; j < i; ++j)
      min_gap = std::min(min_gap, (a.points.row(i) - a.points.row(j)).norm());
  }
  // 600 points on 2400 mm^2: a hexagonal packing would space them ~2.1 mm. Random sampling
  // would put a pair within ~0.05 mm; the farthest-point thinning keeps them > 1 mm apart.
  EXPECT_GT(min_gap, 0.001);
  EXPECT_THROW(SampleSurface(box, 0, r1), Error);
}

TEST(Sampling, SharpEdgesOfABox) {
  const TriMesh box = Box(0.02, 0.02, 0.02);
  const SurfaceSamples e = SampleSharpEdges(box, 0.002);
  // 12 edges of 20 mm at 2 mm spacing (10 each), plus 8 corners; face diagonals are flat.
  EXPECT_EQ(e.num(), 12 * 10 + 8);
  const MeshQuery q(box);
  for (int i = 0; i < e.num(); ++i)
    EXPECT_LT(q.UnsignedDistance(e.points.row(i).transpose()), 1e-12);
}

}  // namespace
}  // namespace iwm::assets
