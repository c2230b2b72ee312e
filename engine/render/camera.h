// DepthCamera: the wrist depth camera (a pinhole with D435-derived intrinsics), and the
// Scene it looks at (triangle meshes at poses). This is the API the sim layer's env pool
// calls from its worker threads.
// Owner: render engineer (engine/render/).
//
// Threading: a DepthCamera is immutable after construction; Render*() is const and may be
// called from any number of threads at once (each call uses the calling thread's own
// OSMesa context, created on first use and kept for the life of the thread; see
// gl_context.h and WarmUpContexts()). A Scene is written by one thread at a time (Add,
// SetPose) and may be read by many (Render). Output buffers belong to the caller.
//
// Frames and units: metres, X_AB = pose of frame B in frame A (core/pose.h).
//   W  world, H hand (the frame the camera is mounted on, e.g. panda_hand), C camera.
//   The camera frame C is the optical frame used by OpenCV and ROS: +z looks forward along
//   the optical axis, +x points right in the image and +y points down.
//   Image: row-major, row 0 at the top, column 0 at the left; pixel (row r, col c) covers
//   [c, c+1) x [r, r+1) in continuous image coordinates, so its centre is (c+0.5, r+0.5)
//   and a camera-frame point (x, y, z) projects to u = fx x/z + cx, v = fy y/z + cy.
//   Depth: z (distance along the optical axis, as depth sensors report it, not the range
//   along the ray), float32 metres. Pixels with no surface in [near_m, far_m] (and pixels
//   dropped by the noise model) hold invalid_depth (0 by default, as RealSense reports).
//
// Typical use (one Scene per env, one camera shared by all envs):
//   render::DepthCamera cam(config);                       // config from scenes/cameras.lua
//   render::Scene scene;
//   int plug = scene.Add(plug_mesh, X_WP, "plug");          // decimated if too heavy
//   ... every control step:
//   scene.SetPose(plug, X_WP);
//   cam.Render(scene, X_WH, obs_depth_ptr, &env_rng);       // obs_depth_ptr: w*h floats
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "assets/mesh.h"
#include "core/pose.h"
#include "core/rng.h"
#include "render/noise.h"

namespace iwm {
class ThreadPool;
}

namespace iwm::render {

// Pinhole intrinsics in pixels (see the image convention above).
struct Intrinsics {
  int width = 96;
  int height = 96;
  double fx = 0, fy = 0, cx = 0, cy = 0;

  // From a sensor's field of view (degrees, full angles). fit = "crop": square pixels,
  // the image keeps the narrower of the two angles for its shorter side (a centre crop of
  // the sensor); fit = "stretch": each axis keeps its own angle (non-square pixels).
  // The principal point is the image centre.
  static Intrinsics FromFov(int width, int height, double hfov_deg, double vfov_deg,
                            const std::string& fit = "crop");
  double HfovDeg() const;
  double VfovDeg() const;
};

// Field of view of the Intel RealSense D435 depth imager (datasheet: 87 x 58 degrees).
inline constexpr double kD435DepthHfovDeg = 87.0;
inline constexpr double kD435DepthVfovDeg = 58.0;

struct CameraConfig {
  std::string name = "default";  // mount name, for messages and records
  Intrinsics intrinsics = Intrinsics::FromFov(96, 96, kD435DepthHfovDeg, kD435DepthVfovDeg);
  double near_m = 0.03;  // valid range of the sensor
  double far_m = 1.0;
  float invalid_depth = 0.0f;         // value of pixels with no valid depth
  Pose mount;                         // X_HC: the camera frame in the hand frame
  NoiseParams noise;                  // noise.enabled = false: exact depth
  int max_triangles_per_mesh = 4000;  // Scene::Add decimates meshes above this

  // Throws iwm::Error naming the field if a value is out of range (sizes 1..4096,
  // 0 < near < far, finite focal lengths > 0, noise parameters >= 0 ...).
  void Validate() const;
};

// Mount pose from an eye position, a target point and an up hint, all in the hand frame:
// the optical axis (+z) points at `look_at`, image up (-y) is as close to `up` as possible.
Pose LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& look_at, const Eigen::Vector3d& up);

// A mesh prepared for rendering: float vertices and uint32 indices, welded, decimated to
// a triangle budget. Immutable; shared by every Scene that shows it. Each thread's GL
// context uploads it once, on first use (keyed by id()), and frees it after the last
// owner drops it. Closed, consistently oriented meshes (every edge shared by exactly two
// faces in opposite directions) are drawn with back faces culled, which roughly halves
// the fragment work; a closed mesh with inward normals (negative volume) is flipped
// first. Open or inconsistent meshes are drawn double-sided, so nothing ever vanishes.
class RenderMesh {
 public:
  // Validates the mesh (finite vertices, indices in range; the error names mesh.name),
  // decimates it by vertex clustering when it has more than max_triangles faces
  // (max_triangles <= 0: never), and converts it.
  static std::shared_ptr<const RenderMesh> Make(const assets::TriMesh& mesh, int max_triangles);
  uint64_t id() const { return id_; }
  int num_triangles() const { return static_cast<int>(indices_.size() / 3); }
  int num_vertices() const { return static_cast<int>(vertices_.size() / 3); }
  int source_triangles() const { return source_triangles_; }
  bool closed() const { return closed_; }    // drawn with back-face culling
  bool flipped() const { return flipped_; }  // its winding was reversed (inward normals)
  const Eigen::Vector3f& bbox_lo() const { return lo_; }
  const Eigen::Vector3f& bbox_hi() const { return hi_; }
  const std::vector<float>& vertices() const { return vertices_; }   // x y z per vertex
  const std::vector<uint32_t>& indices() const { return indices_; }  // 3 per triangle
  const std::string& name() const { return name_; }

 private:
  RenderMesh() = default;
  uint64_t id_ = 0;
  int source_triangles_ = 0;
  bool closed_ = false, flipped_ = false;
  Eigen::Vector3f lo_ = Eigen::Vector3f::Zero(), hi_ = Eigen::Vector3f::Zero();
  std::vector<float> vertices_;
  std::vector<uint32_t> indices_;
  std::string name_;
};

// What one camera sees: meshes at world poses. Objects keep their index for life.
class Scene {
 public:
  // Adds a mesh at X_WO (the mesh's own frame O placed in the world); returns its object
  // index (0-based; Lua shows it 1-based). The mesh is prepared by RenderMesh::Make with
  // max_triangles: pass the camera's CameraConfig::max_triangles_per_mesh, or 0 to keep the
  // mesh as is. A mesh shown by many envs should be prepared once and added with the
  // overload below.
  int Add(const assets::TriMesh& mesh, const Pose& X_WO, const std::string& name,
          int max_triangles);
  // Adds an already prepared mesh (shared between scenes: no second copy, no re-upload).
  int Add(std::shared_ptr<const RenderMesh> mesh, const Pose& X_WO, const std::string& name);
  void SetPose(int object, const Pose& X_WO);
  void SetVisible(int object, bool visible);
  const Pose& pose(int object) const;
  int size() const { return static_cast<int>(objects_.size()); }
  int num_triangles() const;  // of visible objects
  const std::string& name(int object) const;
  const std::shared_ptr<const RenderMesh>& mesh(int object) const;

  struct Object {
    std::shared_ptr<const RenderMesh> mesh;
    Pose X_WO;
    std::string name;
    bool visible = true;
  };
  const std::vector<Object>& objects() const { return objects_; }

 private:
  void CheckIndex(int object, const char* fname) const;
  std::vector<Object> objects_;
};

class DepthCamera {
 public:
  explicit DepthCamera(const CameraConfig& config);  // validates config

  const CameraConfig& config() const { return config_; }
  int width() const { return config_.intrinsics.width; }
  int height() const { return config_.intrinsics.height; }
  size_t num_pixels() const { return static_cast<size_t>(width()) * height(); }

  // Renders the scene seen from the camera mounted on a hand at X_WH (X_WC = X_WH *
  // mount) into out (width*height floats). If the noise model is enabled and noise_rng is
  // given, noise is drawn from *noise_rng (pass the env's own stream for determinism);
  // with noise_rng == nullptr the image is exact. Thread-safe (see above).
  void Render(const Scene& scene, const Pose& X_WH, std::span<float> out,
              Rng* noise_rng = nullptr) const;
  void Render(const Scene& scene, const Pose& X_WH, float* out, Rng* noise_rng = nullptr) const {
    Render(scene, X_WH, std::span<float>(out, num_pixels()), noise_rng);
  }
  // Same with the camera pose given directly in the world (an external, fixed camera).
  void RenderFromCamera(const Scene& scene, const Pose& X_WC, std::span<float> out,
                        Rng* noise_rng = nullptr) const;

  // Pixel (continuous image coordinates u, v) and depth of a camera-frame point.
  Eigen::Vector3d Project(const Eigen::Vector3d& p_C) const;

 private:
  void RenderView(const Scene& scene, const Pose& X_WC, std::span<float> out, Rng* noise_rng) const;
  CameraConfig config_;
  double gl_near_ = 0, gl_far_ = 0;  // GL clip planes (near_m / 2, far_m)
  float projection_[16] = {};        // column-major, rows flipped (image row 0 = window y 0)
};

// Creates and warms up (compiles the llvmpipe shaders of) the OSMesa context of every
// worker of the pool at the given size, so the first real frame is not 10-20 ms late.
// Safe to call more than once. Contexts are created lazily anyway; this only moves the
// cost out of the first step.
void WarmUpContexts(ThreadPool& pool, int width, int height);

}  // namespace iwm::render
