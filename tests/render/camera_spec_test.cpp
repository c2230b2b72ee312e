// The camera construction rules (render/camera_spec.h): a scene file's sensor and mounts, the
// external view's own intrinsics, a request's overrides and noise, and the named errors.
#include "render/camera_spec.h"

#include <gtest/gtest.h>

#include "core/error.h"

namespace iwm::render {
namespace {

CameraFile File() {
  CameraFile f;
  f.path = "cams.lua";
  f.width = 96;
  f.height = 96;
  f.near_m = 0.07;
  f.noise.sigma_rel = 0.01;
  f.mounts["default"] = Pose(Eigen::Vector3d(0.05, 0, 0.02), Eigen::Quaterniond::Identity());
  f.mounts["alt"] = Pose(Eigen::Vector3d(-0.05, 0, 0.02), Eigen::Quaterniond::Identity());
  ExternalView e;
  e.pose = Pose(Eigen::Vector3d(0.5, 0.5, 0.5), Eigen::Quaterniond::Identity());
  e.far_m = 3.0;
  f.external = e;
  return f;
}

std::string ErrorOf(const CameraFile& f, const CameraRequest& r) {
  try {
    ResolveCamera(f, r, "iwm.render.camera");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(CameraSpec, FileSensorAndNamedMount) {
  CameraRequest r;
  r.mount = "alt";
  const CameraConfig c = ResolveCamera(File(), r, "t");
  EXPECT_EQ(c.name, "alt");
  EXPECT_EQ(c.mount.p.x(), -0.05);
  EXPECT_EQ(c.near_m, 0.07);
  EXPECT_EQ(c.intrinsics.width, 96);
  const Intrinsics k = Intrinsics::FromFov(96, 96, kD435DepthHfovDeg, kD435DepthVfovDeg, "crop");
  EXPECT_DOUBLE_EQ(c.intrinsics.fx, k.fx);
  EXPECT_FALSE(c.noise.enabled) << "noise is off unless asked for";
  EXPECT_EQ(c.noise.sigma_rel, 0.01) << "the file's parameters are kept";
}

TEST(CameraSpec, ExternalViewHasItsOwnIntrinsicsAndRange) {
  CameraRequest r;
  r.mount = "external";
  const CameraConfig c = ResolveCamera(File(), r, "t");
  EXPECT_EQ(c.intrinsics.width, 320);
  EXPECT_EQ(c.intrinsics.height, 240);
  EXPECT_DOUBLE_EQ(c.intrinsics.fx, Intrinsics::FromFov(320, 240, 40, 30, "crop").fx);
  EXPECT_EQ(c.far_m, 3.0);
  EXPECT_EQ(c.near_m, 0.07) << "the file's near plane where the view sets none";
  CameraFile no_external = File();
  no_external.external.reset();
  EXPECT_NE(ErrorOf(no_external, r).find("'cams.lua' has no 'external' view table"),
            std::string::npos);
}

TEST(CameraSpec, OverridesRecomputeTheIntrinsicsFromTheAngles) {
  CameraRequest r;
  r.width = 64;
  r.height = 48;
  r.vfov_deg = 40;
  r.far_m = 0.5;
  const CameraConfig c = ResolveCamera(File(), r, "t");
  const Intrinsics k = Intrinsics::FromFov(64, 48, kD435DepthHfovDeg, 40, "crop");
  EXPECT_EQ(c.intrinsics.width, 64);
  EXPECT_DOUBLE_EQ(c.intrinsics.fx, k.fx);
  EXPECT_DOUBLE_EQ(c.intrinsics.cy, 24);
  EXPECT_EQ(c.far_m, 0.5);
  r.width = 5000;
  EXPECT_NE(ErrorOf(File(), r).find("iwm.render.camera: width and height must be in 1..4096 "
                                    "(got 5000x48)"),
            std::string::npos);
}

TEST(CameraSpec, CustomPoseAndUnknownMount) {
  CameraRequest r;
  r.pose = Pose(Eigen::Vector3d(0, 0, 0.1), Eigen::Quaterniond::Identity());
  EXPECT_EQ(ResolveCamera(File(), r, "t").name, "custom");
  CameraRequest bad;
  bad.mount = "side";
  EXPECT_NE(ErrorOf(File(), bad)
                .find("unknown mount 'side' (expected one of: alt, default, "
                      "external)"),
            std::string::npos);
}

TEST(CameraSpec, NoiseOnWithTheFileOrWithOverrides) {
  CameraRequest r;
  r.noise = CameraRequest::Noise::kOn;
  CameraConfig c = ResolveCamera(File(), r, "t");
  EXPECT_TRUE(c.noise.enabled);
  EXPECT_EQ(c.noise.sigma_rel, 0.01);
  r.noise = CameraRequest::Noise::kOverrides;
  r.noise_overrides.random_dropout = 0.25;
  r.noise_overrides.enabled = false;  // a table asks for noise: it is on regardless
  c = ResolveCamera(File(), r, "t");
  EXPECT_TRUE(c.noise.enabled);
  EXPECT_EQ(c.noise.random_dropout, 0.25);
  EXPECT_EQ(c.noise.sigma_rel, 0.01) << "the file's other parameters stay";
  r.noise_overrides.edge_dropout = 2;
  EXPECT_NE(ErrorOf(File(), r).find("iwm.render.camera: noise"), std::string::npos)
      << ErrorOf(File(), r);
}

}  // namespace
}  // namespace iwm::render
