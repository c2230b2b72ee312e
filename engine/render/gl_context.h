// GlContext: the calling thread's OSMesa context (internal to engine/render; nothing
// outside this folder includes OSMesa or GL headers).
// Owner: render engineer. Threading: one context per thread, created on first use by
// ThisThread() and destroyed when the thread ends; it is only ever current in its own
// thread, so no locking is needed after creation (creation itself is serialised). At
// process exit every thread's contexts are released (each in its thread, through the global
// pool) before Mesa's own exit handlers run.
// The context renders depth only (colour writes are masked off) into a 24-bit depth
// buffer of the requested size; a size change re-binds a buffer of the new size.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <unordered_map>
#include <utility>
#include <vector>

namespace iwm::render {

class RenderMesh;

class GlContext {
 public:
  // The calling thread's context for width x height, created (and warmed up) on first use.
  // Throws iwm::Error "iwm.render: cannot create an OSMesa context ..." if Mesa refuses.
  static GlContext& ForThisThread(int width, int height);
  // Number of contexts this thread holds.
  static int ThisThreadContexts();
  // Destroys this thread's contexts (their uploaded meshes too); the next use creates new ones.
  static void CloseThisThread();

  ~GlContext();
  GlContext(const GlContext&) = delete;
  GlContext& operator=(const GlContext&) = delete;

  // Makes the context current and clears depth.
  void Begin();
  int width() const { return width_; }
  int height() const { return height_; }
  // Column-major 4x4 matrices (GL convention).
  void SetProjection(const float* m);
  // Draws a mesh with a column-major model-view matrix; uploads it on first sight.
  void Draw(const std::shared_ptr<const RenderMesh>& mesh, const float* modelview);
  // Finishes the frame and returns the depth buffer: height rows of stride() uint32 values
  // (the first width() of each row are the image), row 0 is window y = 0; depth in the low
  // depth_bits() bits.
  const uint32_t* End();
  int stride() const { return fb_width_; }
  int depth_bits() const { return depth_bits_; }
  uint32_t depth_max() const { return depth_max_; }
  size_t uploaded_meshes() const { return meshes_.size(); }

 private:
  GlContext(int width, int height);
  void MakeCurrent();
  void Upload(const RenderMesh& mesh);
  void CollectGarbage();
  void WarmUp();

  struct GpuMesh {
    unsigned vbo = 0, ibo = 0;
    int count = 0;
    std::weak_ptr<const RenderMesh> owner;
  };
  void* ctx_ = nullptr;          // OSMesaContext
  std::vector<uint8_t> colour_;  // sized once; Mesa writes into it on flush
  int width_ = 0, height_ = 0, fb_width_ = 0;
  int depth_bits_ = 24;
  uint32_t depth_max_ = 0xFFFFFF;
  uint64_t frames_ = 0;
  bool cull_ = false;
  std::unordered_map<uint64_t, GpuMesh> meshes_;
};

}  // namespace iwm::render
