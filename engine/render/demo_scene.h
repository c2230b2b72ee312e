// An insertion-like stand-in scene made of primitives: table, socket block with a round
// hole, a cylindrical plug held by two fingers of a hand above the hole. Used by the
// benchmarks, the sample images of docs/render.md and tests, and by anyone who wants to
// look at a mount without the simulator. The hand frame follows panda_hand (z towards the
// fingers, fingertip centre at z = 0.1034); the world is z up with the socket base at the
// origin on the table top (z = 0).
// Owner: render engineer. Threading: pure function.
#pragma once

#include "render/camera.h"

namespace iwm::render {

struct DemoScene {
  Scene scene;
  Pose X_WH;  // hand pose (gripper pointing down)
  int table = 0, socket = 0, plug = 0, finger_left = 0, finger_right = 0, hand = 0;
};

struct DemoSceneOptions {
  int detail = 2;            // tessellation: 1 ~ 1.8k triangles, 2 ~ 5.8k, 3 ~ 12k
  double plug_gap_m = 0.01;  // plug bottom above the socket top
  double plug_radius_m = 0.011;
  double plug_length_m = 0.05;
  double hole_radius_m = 0.012;
};

DemoScene MakeInsertionDemoScene(const DemoSceneOptions& options = {});

}  // namespace iwm::render
