// Vertex-clustering decimation: budgets, shape preservation, determinism, robustness.
#include "render/decimate.h"

#include <gtest/gtest.h>

#include <vector>

#include "core/error.h"
#include "render/camera.h"
#include "render/primitives.h"
#include "test_scenes.h"

namespace iwm::render {
namespace {

assets::TriMesh HeavyMesh() {
  // A finely tessellated plug-like shape: 19k triangles.
  assets::TriMesh m =
      Concat(MakeCylinder(0.01, 0.04, 2000),
             Transformed(MakeBox({0.03, 0.03, 0.01}, 30), Eigen::Matrix3d::Identity(),
                         Eigen::Vector3d(0, 0, 0.045)));
  m.name = "heavy";
  return m;
}

TEST(Decimate, MeetsTheBudgetAndUsesMostOfIt) {
  const assets::TriMesh heavy = HeavyMesh();
  ASSERT_GT(heavy.num_faces(), 15000);
  for (int budget : {300, 2000, 8000}) {
    const assets::TriMesh d = Decimate(heavy, budget);
    EXPECT_LE(d.num_faces(), budget);
    EXPECT_GE(d.num_faces(), budget / 4) << budget;
    EXPECT_NE(d.name.find("decimated"), std::string::npos);
    for (int f = 0; f < d.num_faces(); ++f)
      for (int j = 0; j < 3; ++j) ASSERT_LT(d.faces(f, j), d.num_vertices());
  }
  // Small meshes pass unchanged.
  const assets::TriMesh box = MakeBox({1, 1, 1});
  EXPECT_EQ(Decimate(box, 100).num_faces(), 12);
}

TEST(Decimate, KeepsTheShapeInDepth) {
  const assets::TriMesh heavy = HeavyMesh();
  const assets::TriMesh light = Decimate(heavy, 1500);
  // Bounding boxes agree to within a cell.
  const Eigen::RowVector3d lo_h = heavy.vertices.colwise().minCoeff(),
                           hi_h = heavy.vertices.colwise().maxCoeff();
  const Eigen::RowVector3d lo_l = light.vertices.colwise().minCoeff(),
                           hi_l = light.vertices.colwise().maxCoeff();
  EXPECT_LT((lo_h - lo_l).cwiseAbs().maxCoeff(), 0.004);
  EXPECT_LT((hi_h - hi_l).cwiseAbs().maxCoeff(), 0.004);
  // Depth images from 6-12 cm differ little.
  const DepthCamera cam(testing::TestConfig());
  const Eigen::Quaterniond down(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()));
  Scene a, b;
  a.Add(heavy, Pose(Eigen::Vector3d(0, 0, 0.12), down), "heavy", 0);
  b.Add(light, Pose(Eigen::Vector3d(0, 0, 0.12), down), "light", 0);
  std::vector<float> ia(cam.num_pixels()), ib(cam.num_pixels());
  cam.RenderFromCamera(a, Pose(), ia);
  cam.RenderFromCamera(b, Pose(), ib);
  int both = 0, differ = 0;
  double err = 0;
  for (size_t i = 0; i < ia.size(); ++i) {
    if ((ia[i] == 0) != (ib[i] == 0)) ++differ;
    if (ia[i] != 0 && ib[i] != 0) {
      ++both;
      err += std::abs(ia[i] - ib[i]);
    }
  }
  ASSERT_GT(both, 500);
  EXPECT_LT(err / both, 0.001);  // mean depth error under 1 mm
  EXPECT_LT(differ, both / 10);  // silhouettes agree on 90% of the object
}

TEST(Decimate, DeterministicAndRobust) {
  const assets::TriMesh heavy = HeavyMesh();
  const assets::TriMesh a = Decimate(heavy, 1000), b = Decimate(heavy, 1000);
  EXPECT_EQ(a.vertices, b.vertices);
  EXPECT_EQ(a.faces, b.faces);
  // Unwelded soup (every triangle has its own vertices) welds back to a box.
  const assets::TriMesh box = MakeBox({1, 2, 3});
  assets::TriMesh soup;
  soup.vertices.resize(box.num_faces() * 3, 3);
  soup.faces.resize(box.num_faces(), 3);
  for (int f = 0; f < box.num_faces(); ++f)
    for (int j = 0; j < 3; ++j) {
      soup.vertices.row(3 * f + j) = box.vertices.row(box.faces(f, j));
      soup.faces(f, j) = 3 * f + j;
    }
  const assets::TriMesh welded = Weld(soup);
  EXPECT_EQ(welded.num_vertices(), 8);
  EXPECT_EQ(welded.num_faces(), 12);
  // Degenerate inputs: all vertices at one point, an empty mesh.
  assets::TriMesh point = box;
  point.vertices.setConstant(0.5);
  EXPECT_EQ(Decimate(Concat(point, point), 4).num_faces(), 0);
  assets::TriMesh empty;
  EXPECT_EQ(ClusterVertices(empty, 0.1).num_faces(), 0);
  EXPECT_THROW(ClusterVertices(box, 0.0), Error);
  EXPECT_THROW(Decimate(box, 2), Error);
}

}  // namespace
}  // namespace iwm::render
