#include "render/gl_context.h"

#define GL_GLEXT_PROTOTYPES 1
#include <GL/gl.h>
#include <GL/glext.h>
#include <GL/osmesa.h>

#include <atomic>
#include <cstdlib>
#include <map>
#include <mutex>
#include <utility>

#include "core/error.h"
#include "core/thread_pool.h"
#include "render/camera.h"

namespace iwm::render {
namespace {

// Guards context creation and every OSMesaMakeCurrent (which edits Mesa's global list
// of framebuffers).
std::mutex& CreationMutex() {
  static std::mutex mu;
  return mu;
}

std::atomic<int> next_serial{0};

// The thread's contexts by size. unique_ptrs so CloseThisThread can drop them; destroyed
// at thread exit (before Mesa's own globals, which live until the library unloads).
// tls_gone (trivially destructible, so readable to the end) marks a map whose destructor
// has run: exit() runs the main thread's thread_local destructors before its atexit
// handlers.
thread_local bool tls_gone = false;
struct ThreadContexts {
  std::map<std::pair<int, int>, std::unique_ptr<GlContext>> by_size;
  ~ThreadContexts() {
    by_size.clear();
    tls_gone = true;
  }
};
thread_local ThreadContexts tls_contexts;
thread_local GlContext* tls_current = nullptr;

// At exit, Mesa's own exit handlers (registered while the first context was created:
// llvmpipe's queues, the GLSL type tables) ran before the static destructors that end the
// pool's worker threads, whose thread_local contexts then called OSMesaMakeCurrent on a
// torn-down Mesa and crashed. So every worker releases its contexts first, in its own
// thread: this handler is registered after the first context exists, hence runs before
// Mesa's handlers. If the first context was made before the pool existed (a render on the
// main thread first), the pool's destructor runs before this handler and has already ended
// its workers, their contexts with them (still before Mesa's handlers): nothing is left to
// release, and the dead pool must not be touched (it used to hang here, waiting on it).
void ReleaseContextsAtExit() {
  try {
    if (ThreadPool* pool = ExistingGlobalPool())
      pool->RunOnEachWorker([](int) { GlContext::CloseThisThread(); });
  } catch (...) {
  }
}

}  // namespace

GlContext& GlContext::ForThisThread(int width, int height) {
  IWM_CHECK(width >= 1 && width <= 4096 && height >= 1 && height <= 4096,
            "iwm.render: framebuffer size must be in 1..4096 (got ", width, "x", height, ")");
  IWM_CHECK(!tls_gone, "iwm.render: a render after this thread's GL contexts were released");
  auto& slot = tls_contexts.by_size[{width, height}];
  if (!slot) slot.reset(new GlContext(width, height));
  return *slot;
}

int GlContext::ThisThreadContexts() {
  return tls_gone ? 0 : static_cast<int>(tls_contexts.by_size.size());
}

void GlContext::CloseThisThread() {
  if (!tls_gone) tls_contexts.by_size.clear();
  tls_current = nullptr;
}
// (A destroyed context's framebuffer stays in Mesa's list, unused: Mesa never frees them.)

GlContext::GlContext(int width, int height)
    : width_(width), height_(height), fb_width_(width + next_serial.fetch_add(1)) {
  // llvmpipe would otherwise start its own rasteriser threads per context; with one
  // context per pool worker they only oversubscribe the cores (native-stack.md 4).
  // A user's own setting wins.
  setenv("LP_NUM_THREADS", "0", 0);
  OSMesaContext ctx = nullptr;
  {
    std::lock_guard<std::mutex> lock(CreationMutex());
    ctx = OSMesaCreateContextExt(OSMESA_RGBA, 24, 0, 0, nullptr);
  }
  IWM_CHECK(ctx != nullptr,
            "iwm.render: cannot create an OSMesa context (OSMesaCreateContextExt returned "
            "NULL; is libOSMesa from Mesa installed and linked before any libGL?)");
  ctx_ = ctx;
  colour_.resize(static_cast<size_t>(fb_width_) * height * 4);
  MakeCurrent();
  const GLubyte* version = glGetString(GL_VERSION);
  if (version == nullptr) {
    std::lock_guard<std::mutex> lock(CreationMutex());
    OSMesaMakeCurrent(nullptr, nullptr, GL_UNSIGNED_BYTE, 0, 0);
    OSMesaDestroyContext(ctx);
    ctx_ = nullptr;
    tls_current = nullptr;
    Fail(
        "iwm.render: the OSMesa context has no GL version (gl* calls are bound to another "
        "libGL; link OSMesa first and never -lGL)");
  }
  GLint bits = 0;
  glGetIntegerv(GL_DEPTH_BITS, &bits);
  depth_bits_ = bits > 0 ? bits : 24;
  depth_max_ = depth_bits_ >= 32 ? 0xFFFFFFFFu : ((1u << depth_bits_) - 1u);
  glViewport(0, 0, width_, height_);
  // Depth only: colour writes off, so llvmpipe skips the colour stores.
  glColorMask(GL_FALSE, GL_FALSE, GL_FALSE, GL_FALSE);
  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_LESS);
  glDepthMask(GL_TRUE);
  // Culling is set per mesh (RenderMesh::closed). The projection flips y so that image
  // row 0 is window row 0, which turns counter-clockwise faces clockwise on screen.
  glFrontFace(GL_CW);
  glCullFace(GL_BACK);
  glDisable(GL_CULL_FACE);
  glDisable(GL_LIGHTING);
  glDisable(GL_DITHER);
  glClearDepth(1.0);
  glEnableClientState(GL_VERTEX_ARRAY);
  WarmUp();
  static std::once_flag at_exit;
  std::call_once(at_exit, [] { std::atexit(ReleaseContextsAtExit); });
}

GlContext::~GlContext() {
  if (ctx_ == nullptr) return;
  OSMesaContext ctx = static_cast<OSMesaContext>(ctx_);
  std::lock_guard<std::mutex> lock(CreationMutex());
  if (OSMesaMakeCurrent(ctx, colour_.data(), GL_UNSIGNED_BYTE, fb_width_, height_)) {
    for (auto& [id, m] : meshes_) {
      glDeleteBuffers(1, &m.vbo);
      glDeleteBuffers(1, &m.ibo);
    }
  }
  meshes_.clear();
  tls_current = nullptr;  // whatever was current, nothing is now
  OSMesaDestroyContext(ctx);
}

void GlContext::MakeCurrent() {
  if (tls_current == this) return;
  std::lock_guard<std::mutex> lock(CreationMutex());
  IWM_CHECK(OSMesaMakeCurrent(static_cast<OSMesaContext>(ctx_), colour_.data(), GL_UNSIGNED_BYTE,
                              fb_width_, height_),
            "iwm.render: OSMesaMakeCurrent failed for a ", fb_width_, "x", height_, " framebuffer");
  tls_current = this;
}

void GlContext::Begin() {
  MakeCurrent();
  glClear(GL_DEPTH_BUFFER_BIT);
}

void GlContext::SetProjection(const float* m) {
  glMatrixMode(GL_PROJECTION);
  glLoadMatrixf(m);
  glMatrixMode(GL_MODELVIEW);
}

void GlContext::Upload(const RenderMesh& mesh) {
  GpuMesh g;
  glGenBuffers(1, &g.vbo);
  glGenBuffers(1, &g.ibo);
  glBindBuffer(GL_ARRAY_BUFFER, g.vbo);
  glBufferData(GL_ARRAY_BUFFER, mesh.vertices().size() * sizeof(float), mesh.vertices().data(),
               GL_STATIC_DRAW);
  glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, g.ibo);
  glBufferData(GL_ELEMENT_ARRAY_BUFFER, mesh.indices().size() * sizeof(uint32_t),
               mesh.indices().data(), GL_STATIC_DRAW);
  g.count = static_cast<int>(mesh.indices().size());
  meshes_[mesh.id()] = g;
}

void GlContext::Draw(const std::shared_ptr<const RenderMesh>& mesh, const float* modelview) {
  auto it = meshes_.find(mesh->id());
  if (it == meshes_.end()) {
    Upload(*mesh);
    it = meshes_.find(mesh->id());
    it->second.owner = mesh;
  }
  const GpuMesh& g = it->second;
  if (g.count == 0) return;
  if (mesh->closed() != cull_) {
    cull_ = mesh->closed();
    if (cull_)
      glEnable(GL_CULL_FACE);
    else
      glDisable(GL_CULL_FACE);
  }
  glLoadMatrixf(modelview);
  glBindBuffer(GL_ARRAY_BUFFER, g.vbo);
  glVertexPointer(3, GL_FLOAT, 0, nullptr);
  glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, g.ibo);
  glDrawElements(GL_TRIANGLES, g.count, GL_UNSIGNED_INT, nullptr);
}

const uint32_t* GlContext::End() {
  glFinish();
  GLint w = 0, h = 0, bpv = 0;
  void* buf = nullptr;
  const GLboolean ok = OSMesaGetDepthBuffer(static_cast<OSMesaContext>(ctx_), &w, &h, &bpv, &buf);
  IWM_CHECK(ok && buf != nullptr && w == fb_width_ && h == height_ && bpv == 4,
            "iwm.render: OSMesaGetDepthBuffer gave no 32-bit depth buffer (got ", w, "x", h, ", ",
            bpv, " bytes per value, expected ", fb_width_, "x", height_, ", 4)");
  if ((++frames_ & 255) == 0) CollectGarbage();
  return static_cast<const uint32_t*>(buf);
}

void GlContext::CollectGarbage() {
  for (auto it = meshes_.begin(); it != meshes_.end();) {
    if (it->second.owner.expired()) {
      glDeleteBuffers(1, &it->second.vbo);
      glDeleteBuffers(1, &it->second.ibo);
      it = meshes_.erase(it);
    } else {
      ++it;
    }
  }
}

void GlContext::WarmUp() {
  // One real draw through the same state the renders use, so llvmpipe compiles its
  // shader variants now (12-19 ms) rather than in the first env step.
  static const float kTri[9] = {-0.5f, -0.5f, -1.0f, 0.5f, -0.5f, -1.0f, 0.0f, 0.5f, -1.0f};
  const float identity[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  Begin();
  SetProjection(identity);
  glLoadMatrixf(identity);
  static const uint32_t kIdx[3] = {0, 1, 2};
  GLuint buf[2] = {0, 0};
  glGenBuffers(2, buf);
  glBindBuffer(GL_ARRAY_BUFFER, buf[0]);
  glBufferData(GL_ARRAY_BUFFER, sizeof(kTri), kTri, GL_STATIC_DRAW);
  glVertexPointer(3, GL_FLOAT, 0, nullptr);
  glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, buf[1]);
  glBufferData(GL_ELEMENT_ARRAY_BUFFER, sizeof(kIdx), kIdx, GL_STATIC_DRAW);
  glDrawElements(GL_TRIANGLES, 3, GL_UNSIGNED_INT, nullptr);
  glEnable(GL_CULL_FACE);  // the culling setup variant too
  glDrawElements(GL_TRIANGLES, 3, GL_UNSIGNED_INT, nullptr);
  glDisable(GL_CULL_FACE);
  cull_ = false;
  glFinish();
  glDeleteBuffers(2, buf);
}

}  // namespace iwm::render
