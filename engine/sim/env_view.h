// The depth camera's view of insertion envs (render layer): per env a render::Scene with the
// table, the socket, the plug, and the robot's visual primitives (from its URDF), posed from
// the simulator, rendered from the camera mounted on the hand (X_WH = the hand pose).
// - PoolCamera: one camera for a pool; Render(i, env) runs on any worker thread (each thread
//   has its own OSMesa context, render/camera.h) and writes env i's image into a contiguous
//   n x (h*w) float buffer. Noise (if the camera has it) comes from a per-env stream split off
//   the pool seed, so images are deterministic whatever the thread count.
// - RenderEnvView: one image of one env, now (for env:render_camera / cam:render(env)).
// This header is C++17-clean (engine/sim compiles as C++17); env_view.cpp includes the render
// headers and is compiled as C++20. Depth in metres, row-major, row 0 at the top.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "core/rng.h"

namespace iwm::render {
class DepthCamera;
}

namespace iwm::sim {

class InsertionEnv;

class PoolCamera {
 public:
  PoolCamera(std::shared_ptr<const render::DepthCamera> camera,
             const std::vector<const InsertionEnv*>& envs, uint64_t seed);
  ~PoolCamera();
  void Render(int i, const InsertionEnv& env);  // thread-safe for distinct i
  // Env i's image at the end of an episode (before its auto-reset) into final_depth(); with
  // valid = false (a diverged state) the image is filled with the camera's invalid depth.
  void RenderFinal(int i, const InsertionEnv& env, bool valid);
  int width() const;
  int height() const;
  const std::vector<float>& depth() const { return depth_; }              // n x (h * w)
  const std::vector<float>& final_depth() const { return final_depth_; }  // n x (h * w)
  const render::DepthCamera& camera() const { return *camera_; }
  // Env i's noise stream (drawn from only when the camera's noise model is on).
  Rng& rng(int i) { return rngs_[i]; }
  // The noise stream of an env whose own stream starts as env_stream (a child of it).
  static Rng NoiseStream(const Rng& env_stream) { return env_stream.Split(0xCA3E7A); }

 private:
  struct Views;
  std::shared_ptr<const render::DepthCamera> camera_;
  std::unique_ptr<Views> views_;
  std::vector<float> depth_, final_depth_;
  std::vector<Rng> rngs_;
};

// Renders env's current view into out (width * height floats); rng may be null (no noise).
// A fixed view of the scene: the camera's mount read as its pose in the socket frame (as the
// "external" view of scenes/cameras.lua is written: socket base at the origin), so it follows
// the socket wherever the reset put it, never the hand (for videos and figures).
void RenderEnvExternal(const render::DepthCamera& camera, const InsertionEnv& env, float* out);
void RenderEnvView(const render::DepthCamera& camera, const InsertionEnv& env, float* out,
                   Rng* rng);

}  // namespace iwm::sim
