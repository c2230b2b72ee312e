// Shared helpers for the render tests: a camera with known intrinsics and small scenes.
#pragma once

#include <cmath>

#include "render/camera.h"
#include "render/primitives.h"

namespace iwm::render::testing {

inline CameraConfig TestConfig(int w = 96, int h = 96) {
  CameraConfig c;
  c.intrinsics = Intrinsics::FromFov(w, h, kD435DepthHfovDeg, kD435DepthVfovDeg);
  c.near_m = 0.05;
  c.far_m = 2.0;
  c.invalid_depth = 0.0f;
  return c;
}

inline Pose At(double x, double y, double z) {
  return Pose(Eigen::Vector3d(x, y, z), Eigen::Quaterniond::Identity());
}

// A plane facing the camera (identity camera pose looks along +z) at depth z.
inline Scene PlaneScene(double z, double size = 20.0) {
  Scene s;
  s.Add(MakePlane(size, size), At(0, 0, z), "plane", 0);
  return s;
}

// A small insertion-like scene seen from a camera at the origin looking along +z:
// "table" at 0.5 m, a socket block with a hole, a plug, two fingers.
inline Scene ClutterScene(double shift = 0.0) {
  Scene s;
  const Eigen::Quaterniond down(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()));
  s.Add(MakePlane(2, 2, 4), Pose(Eigen::Vector3d(0, 0, 0.5), down), "table", 0);
  s.Add(MakeBlockWithHole({0.08, 0.06, 0.04}, 0.012, 0.03, 32),
        Pose(Eigen::Vector3d(0.02 + shift, 0.01, 0.5), down), "socket", 0);
  s.Add(MakeCylinder(0.01, 0.05, 24), Pose(Eigen::Vector3d(-0.01, 0, 0.3 + shift), down), "plug",
        0);
  s.Add(MakeBox({0.02, 0.01, 0.05}), At(-0.01, 0.02, 0.28), "finger_l", 0);
  s.Add(MakeBox({0.02, 0.01, 0.05}), At(-0.01, -0.02, 0.28), "finger_r", 0);
  return s;
}

// d(depth)/d(buffer value) at depth z: the depth quantum of a 24-bit buffer.
inline double DepthQuantum(const DepthCamera& cam, double z) {
  const double n = cam.config().near_m * 0.5, f = cam.config().far_m;
  return z * z * (f - n) / (n * f) / 16777215.0;
}

}  // namespace iwm::render::testing
