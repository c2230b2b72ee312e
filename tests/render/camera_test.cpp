// Exact geometry, clipping, determinism and threading of the depth camera.
#include "render/camera.h"

#include <gtest/gtest.h>

#include <cstring>
#include <thread>
#include <vector>

#include "core/error.h"
#include "core/thread_pool.h"
#include "render/gl_context.h"
#include "render/primitives.h"
#include "test_scenes.h"

namespace iwm::render {
namespace {
using testing::At;
using testing::ClutterScene;
using testing::PlaneScene;
using testing::TestConfig;

std::vector<float> RenderAt(const DepthCamera& cam, const Scene& s, const Pose& X_WC = Pose(),
                            Rng* rng = nullptr) {
  std::vector<float> img(cam.num_pixels(), -1.0f);
  cam.RenderFromCamera(s, X_WC, img, rng);
  return img;
}

TEST(Intrinsics, D435FieldOfViewCropAndStretch) {
  const Intrinsics crop = Intrinsics::FromFov(96, 96, 87, 58, "crop");
  EXPECT_NEAR(crop.fx, 48.0 / std::tan(29.0 * M_PI / 180), 1e-9);
  EXPECT_EQ(crop.fx, crop.fy);
  EXPECT_NEAR(crop.HfovDeg(), 58.0, 1e-9);
  EXPECT_NEAR(crop.cx, 48.0, 0);
  const Intrinsics st = Intrinsics::FromFov(96, 96, 87, 58, "stretch");
  EXPECT_NEAR(st.HfovDeg(), 87.0, 1e-9);
  EXPECT_NEAR(st.VfovDeg(), 58.0, 1e-9);
  EXPECT_THROW(Intrinsics::FromFov(96, 96, 87, 58, "squash"), Error);
}

TEST(DepthCamera, PlaneAtKnownDistanceHasThatDepthEverywhere) {
  const DepthCamera cam(TestConfig());
  for (double z : {0.07, 0.25, 0.5, 1.3}) {
    const std::vector<float> img = RenderAt(cam, PlaneScene(z));
    // One 24-bit step of the depth buffer, plus float rounding of the stored value.
    const double tol = 2 * testing::DepthQuantum(cam, z) + 2e-7 * z;
    double worst = 0;
    for (float d : img) worst = std::max(worst, std::abs(d - z));
    EXPECT_LE(worst, tol) << "plane at " << z << " m";
  }
}

TEST(DepthCamera, BoxEdgesLandOnPredictedPixels) {
  const DepthCamera cam(TestConfig());
  const auto& k = cam.config().intrinsics;
  const double z = 0.3;
  // Left edge at u = 40.3 and top edge at v = 30.7 (continuous image coordinates): pixel
  // centres at c + 0.5 >= 40.3 are covered, so column 40 is in and column 39 is out.
  const double x_e = (40.3 - k.cx) * z / k.fx, y_e = (30.7 - k.cy) * z / k.fy;
  Scene s;
  const double size = 1.0;
  s.Add(MakeBox({size, size, 0.1}), At(x_e + size / 2, y_e + size / 2, z + 0.05), "box", 0);
  const std::vector<float> img = RenderAt(cam, s);
  auto at = [&](int r, int c) { return img[r * 96 + c]; };
  for (int r = 31; r < 96; r += 7) {
    EXPECT_EQ(at(r, 39), 0.0f) << "row " << r;
    EXPECT_NEAR(at(r, 40), z, 1e-5) << "row " << r;
  }
  for (int c = 41; c < 96; c += 7) {
    EXPECT_EQ(at(30, c), 0.0f) << "col " << c;
    EXPECT_NEAR(at(31, c), z, 1e-5) << "col " << c;
  }
  // And the projection helper agrees.
  const Eigen::Vector3d uv = cam.Project({x_e, y_e, z});
  EXPECT_NEAR(uv.x(), 40.3, 1e-9);
  EXPECT_NEAR(uv.y(), 30.7, 1e-9);
}

TEST(DepthCamera, NearAndFarClipToTheInvalidValue) {
  CameraConfig c = TestConfig();
  c.near_m = 0.1;
  c.far_m = 0.6;
  c.invalid_depth = -1.0f;
  const DepthCamera cam(c);
  for (double z : {0.07, 0.09, 0.65, 1.5}) {
    const std::vector<float> img = RenderAt(cam, PlaneScene(z));
    for (float d : img) ASSERT_EQ(d, -1.0f) << "plane at " << z;
  }
  for (double z : {0.11, 0.59}) {
    const std::vector<float> img = RenderAt(cam, PlaneScene(z));
    for (float d : img) ASSERT_NEAR(d, z, 1e-5) << "plane at " << z;
  }
  // A steep plane through the range: a pixel is valid exactly when the analytic depth of
  // its centre is inside [near, far] (pixels within 1 mm of a limit are not judged).
  const double a = 70 * M_PI / 180;  // rotated about x: depth grows with the image row
  Scene s;
  s.Add(MakePlane(10, 10),
        Pose(Eigen::Vector3d(0, 0, 0.35),
             Eigen::Quaterniond(Eigen::AngleAxisd(a, Eigen::Vector3d::UnitX()))),
        "ramp", 0);
  const std::vector<float> img = RenderAt(cam, s);
  const auto& k = c.intrinsics;
  int valid = 0, invalid = 0;
  for (int r = 0; r < 96; ++r) {
    // Ray through the pixel centre: (x, y, 1) t; plane: n . (p - p0) = 0.
    const Eigen::Vector3d nrm =
        Eigen::AngleAxisd(a, Eigen::Vector3d::UnitX()) * Eigen::Vector3d::UnitZ();
    const Eigen::Vector3d ray((48.5 - k.cx) / k.fx, (r + 0.5 - k.cy) / k.fy, 1.0);
    const double t = nrm.dot(Eigen::Vector3d(0, 0, 0.35)) / nrm.dot(ray);
    const double zp = t;  // ray z component is 1
    const float d = img[r * 96 + 48];
    if (t <= 0 || zp < c.near_m - 1e-3 || zp > c.far_m + 1e-3) {
      EXPECT_EQ(d, -1.0f) << "row " << r << " depth " << zp;
      ++invalid;
    } else if (zp > c.near_m + 1e-3 && zp < c.far_m - 1e-3) {
      EXPECT_NEAR(d, zp, 1e-4) << "row " << r;
      ++valid;
    }
  }
  EXPECT_GT(valid, 10);
  EXPECT_GT(invalid, 5);
}

TEST(DepthCamera, MountComposesWithTheHandPose) {
  CameraConfig c = TestConfig();
  c.mount = LookAt({0.05, 0.0, 0.02}, {0, 0, 0.15}, {-1, 0, 0});
  const DepthCamera cam(c);
  const Scene s = ClutterScene();
  const Pose X_WH(Eigen::Vector3d(0.01, -0.02, 0.1),
                  Eigen::Quaterniond(Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitZ())));
  std::vector<float> a(cam.num_pixels()), b(cam.num_pixels());
  cam.Render(s, X_WH, a);
  cam.RenderFromCamera(s, X_WH * c.mount, b);
  EXPECT_EQ(0, std::memcmp(a.data(), b.data(), a.size() * sizeof(float)));
  // The mount looks at its target: the centre pixel sees along +z of the camera.
  const Eigen::Vector3d z_axis = c.mount.q * Eigen::Vector3d::UnitZ();
  EXPECT_NEAR(z_axis.dot(Eigen::Vector3d(-0.05, 0, 0.13).normalized()), 1.0, 1e-12);
}

TEST(DepthCamera, SameSceneSameBytesAndPosesUpdate) {
  CameraConfig c = TestConfig();
  c.noise.enabled = true;
  const DepthCamera cam(c);
  Scene s = ClutterScene();
  Rng r1(7), r2(7), r3(8);
  const auto a = RenderAt(cam, s, Pose(), &r1);
  const auto b = RenderAt(cam, s, Pose(), &r2);
  const auto d = RenderAt(cam, s, Pose(), &r3);
  EXPECT_EQ(0, std::memcmp(a.data(), b.data(), a.size() * sizeof(float)));
  EXPECT_NE(0, std::memcmp(a.data(), d.data(), a.size() * sizeof(float)));
  // Moving the plug changes the image; moving it back restores it exactly.
  const auto clean = RenderAt(cam, s);
  const Pose plug = s.pose(2);
  s.SetPose(2, Pose(plug.p + Eigen::Vector3d(0.02, 0, 0), plug.q));
  const auto moved = RenderAt(cam, s);
  EXPECT_NE(0, std::memcmp(clean.data(), moved.data(), clean.size() * sizeof(float)));
  s.SetPose(2, plug);
  const auto back = RenderAt(cam, s);
  EXPECT_EQ(0, std::memcmp(clean.data(), back.data(), clean.size() * sizeof(float)));
}

TEST(DepthCamera, TwoThreadsGiveTheImagesOfOne) {
  CameraConfig c = TestConfig();
  c.noise.enabled = true;
  const DepthCamera cam(c);
  const Scene scenes[2] = {ClutterScene(0.0), ClutterScene(0.015)};
  constexpr int kFrames = 20;
  auto run = [&](int which, std::vector<float>* out) {
    Rng rng(100 + which);
    out->assign(cam.num_pixels() * kFrames, 0.0f);
    for (int f = 0; f < kFrames; ++f) {
      const Pose X_WC(Eigen::Vector3d(0.001 * f, 0, 0), Eigen::Quaterniond::Identity());
      cam.RenderFromCamera(scenes[which], X_WC,
                           std::span<float>(out->data() + f * cam.num_pixels(), cam.num_pixels()),
                           &rng);
    }
  };
  std::vector<float> one[2], two[2];
  run(0, &one[0]);
  run(1, &one[1]);
  std::thread t0(run, 0, &two[0]), t1(run, 1, &two[1]);
  t0.join();
  t1.join();
  for (int i = 0; i < 2; ++i)
    EXPECT_EQ(0, std::memcmp(one[i].data(), two[i].data(), one[i].size() * sizeof(float)))
        << "scene " << i;
  EXPECT_NE(0, std::memcmp(one[0].data(), one[1].data(), one[0].size() * sizeof(float)));
  // The same through the pool, with warmed-up contexts.
  ThreadPool pool(2);
  WarmUpContexts(pool, 96, 96);
  std::vector<float> pooled[2];
  pool.ParallelFor(2, [&](size_t i, int) { run(static_cast<int>(i), &pooled[i]); });
  for (int i = 0; i < 2; ++i)
    EXPECT_EQ(0, std::memcmp(one[i].data(), pooled[i].data(), one[i].size() * sizeof(float)));
}

TEST(DepthCamera, MeshesUploadOnceAndAreFreedAfterTheirLastOwner) {
  const DepthCamera cam(TestConfig(32, 32));
  GlContext::CloseThisThread();
  {
    Scene s = ClutterScene();
    for (int i = 0; i < 10; ++i) RenderAt(cam, s);
    EXPECT_EQ(GlContext::ForThisThread(32, 32).uploaded_meshes(), 5u);
  }
  Scene other = PlaneScene(0.3);
  for (int i = 0; i < 300; ++i) RenderAt(cam, other);  // garbage collection runs every 256
  EXPECT_EQ(GlContext::ForThisThread(32, 32).uploaded_meshes(), 1u);
}

TEST(DepthCamera, ResolutionsAndSizesAreChecked) {
  // Sizes interleaved on one thread (each size has its own context).
  for (int rep = 0; rep < 2; ++rep) {
    for (auto [w, h] :
         {std::pair{96, 96}, std::pair{320, 240}, std::pair{64, 48}, std::pair{17, 5}}) {
      const DepthCamera cam(TestConfig(w, h));
      const auto img = RenderAt(cam, PlaneScene(0.4));
      ASSERT_EQ(img.size(), static_cast<size_t>(w * h));
      for (float d : img) ASSERT_NEAR(d, 0.4, 1e-5) << w << "x" << h;
    }
  }
  EXPECT_GE(GlContext::ThisThreadContexts(), 4);
  const DepthCamera cam(TestConfig());
  std::vector<float> small(10);
  EXPECT_THROW(cam.RenderFromCamera(PlaneScene(0.4), Pose(), small), Error);
  CameraConfig bad = TestConfig();
  bad.intrinsics.width = 0;
  EXPECT_THROW(DepthCamera{bad}, Error);
  bad = TestConfig();
  bad.near_m = 1.0;
  bad.far_m = 0.5;
  try {
    DepthCamera cam2(bad);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("near"), std::string::npos) << e.what();
  }
  bad = TestConfig();
  bad.noise.edge_dropout = 1.5;
  EXPECT_THROW(DepthCamera{bad}, Error);
}

TEST(RenderMesh, BadMeshesAreNamedErrors) {
  assets::TriMesh m = MakeBox({1, 1, 1});
  m.name = "broken.obj";
  m.faces(3, 1) = 99;
  try {
    RenderMesh::Make(m, 0);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("broken.obj"), std::string::npos) << e.what();
  }
  m = MakeBox({1, 1, 1});
  m.vertices(0, 0) = std::nan("");
  EXPECT_THROW(RenderMesh::Make(m, 0), Error);
  // Heavy meshes are decimated to the budget on Add.
  Scene s;
  s.Add(MakeBox({0.1, 0.1, 0.1}, 40), Pose(), "heavy", 1000);
  EXPECT_LE(s.num_triangles(), 1000);
  EXPECT_GT(s.num_triangles(), 100);
  EXPECT_EQ(s.mesh(0)->source_triangles(), 12 * 40 * 40);
}

}  // namespace
}  // namespace iwm::render

namespace iwm::render {
namespace {

TEST(RenderMesh, ClosedMeshesAreCulledAndInwardOnesFlipped) {
  EXPECT_TRUE(RenderMesh::Make(MakeBox({1, 1, 1}, 3), 0)->closed());
  EXPECT_TRUE(RenderMesh::Make(MakeCylinder(0.1, 0.2, 17), 0)->closed());
  EXPECT_TRUE(
      RenderMesh::Make(MakeBlockWithHole({0.08, 0.06, 0.04}, 0.012, 0.03, 32), 0)->closed());
  EXPECT_TRUE(
      RenderMesh::Make(MakeBlockWithHole({0.08, 0.08, 0.04}, 0.012, 0.03, 64), 0)->closed());
  EXPECT_FALSE(RenderMesh::Make(MakePlane(1, 1), 0)->closed());
  // An inside-out box renders exactly like the box.
  assets::TriMesh box = MakeBox({0.2, 0.2, 0.2}, 2), inverted = box;
  inverted.faces.col(1).swap(inverted.faces.col(2));
  auto a = RenderMesh::Make(box, 0), b = RenderMesh::Make(inverted, 0);
  EXPECT_FALSE(a->flipped());
  EXPECT_TRUE(b->flipped());
  EXPECT_TRUE(b->closed());
  const DepthCamera cam(testing::TestConfig());
  Scene sa, sb;
  const Pose X(Eigen::Vector3d(0.03, -0.02, 0.5),
               Eigen::Quaterniond(Eigen::AngleAxisd(0.5, Eigen::Vector3d(1, 1, 0).normalized())));
  sa.Add(a, X, "box");
  sb.Add(b, X, "inverted");
  std::vector<float> ia(cam.num_pixels()), ib(cam.num_pixels());
  cam.RenderFromCamera(sa, Pose(), ia);
  cam.RenderFromCamera(sb, Pose(), ib);
  // Same silhouette and depth (the flipped faces start at another vertex, so the
  // rasteriser's interpolation may differ in the last bits).
  int valid = 0;
  for (size_t i = 0; i < ia.size(); ++i) {
    ASSERT_EQ(ia[i] == 0.0f, ib[i] == 0.0f) << "pixel " << i;
    EXPECT_NEAR(ia[i], ib[i], 4 * testing::DepthQuantum(cam, ia[i])) << "pixel " << i;
    valid += ia[i] != 0.0f;
  }
  EXPECT_GT(valid, 500);
  // A culled box shows its near faces: along the ray through the box centre the surface
  // is nearer than the centre by at least half the box size and at most half its diagonal.
  const Eigen::Vector3d uv = cam.Project(X.p);
  const float centre = ia[static_cast<int>(uv.y()) * 96 + static_cast<int>(uv.x())];
  EXPECT_GE(centre, 0.5 - 0.1 * std::sqrt(3.0) - 1e-4);
  EXPECT_LE(centre, 0.5 - 0.1 + 1e-4);
}

}  // namespace
}  // namespace iwm::render
