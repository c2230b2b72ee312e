#include "render/camera.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <utility>
#include <vector>

#include "core/error.h"
#include "core/thread_pool.h"
#include "render/decimate.h"
#include "render/gl_context.h"

namespace iwm::render {
namespace {

constexpr double kDegToRad = M_PI / 180.0;

std::atomic<uint64_t> next_mesh_id{1};

struct Orientation {
  bool closed = false;  // every directed edge has exactly one reversed twin
  double volume = 0;    // signed (positive for outward normals)
};

Orientation AnalyseOrientation(const assets::TriMesh& m) {
  Orientation o;
  const int nf = m.num_faces();
  if (nf < 4) return o;
  std::vector<std::pair<int, int>> edges;
  edges.reserve(static_cast<size_t>(nf) * 3);
  for (int f = 0; f < nf; ++f) {
    for (int j = 0; j < 3; ++j) edges.emplace_back(m.faces(f, j), m.faces(f, (j + 1) % 3));
    const Eigen::Vector3d a = m.vertices.row(m.faces(f, 0)), b = m.vertices.row(m.faces(f, 1)),
                          c = m.vertices.row(m.faces(f, 2));
    o.volume += a.dot(b.cross(c)) / 6.0;
  }
  std::sort(edges.begin(), edges.end());
  for (size_t i = 1; i < edges.size(); ++i)
    if (edges[i] == edges[i - 1]) return o;  // a directed edge used twice: inconsistent
  for (const auto& [a, b] : edges)
    if (!std::binary_search(edges.begin(), edges.end(), std::make_pair(b, a))) return o;
  o.closed = std::abs(o.volume) > 0;
  return o;
}

}  // namespace

// ---- Intrinsics ----

Intrinsics Intrinsics::FromFov(int width, int height, double hfov_deg, double vfov_deg,
                               const std::string& fit) {
  IWM_CHECK(width >= 1 && height >= 1, "iwm.render.camera: image size must be positive (got ",
            width, "x", height, ")");
  IWM_CHECK(hfov_deg > 0 && hfov_deg < 179 && vfov_deg > 0 && vfov_deg < 179,
            "iwm.render.camera: field of view must be in (0, 179) degrees (got ", hfov_deg, " x ",
            vfov_deg, ")");
  Intrinsics k;
  k.width = width;
  k.height = height;
  k.cx = width / 2.0;
  k.cy = height / 2.0;
  const double fx_h = (width / 2.0) / std::tan(hfov_deg * kDegToRad / 2);
  const double fy_v = (height / 2.0) / std::tan(vfov_deg * kDegToRad / 2);
  if (fit == "stretch") {
    k.fx = fx_h;
    k.fy = fy_v;
  } else if (fit == "crop") {
    // Square pixels: the larger focal length (narrower angle) wins on both axes, i.e.
    // the image is a centre crop of the sensor's field.
    k.fx = k.fy = std::max(fx_h, fy_v);
  } else {
    Fail("iwm.render.camera: fit must be \"crop\" or \"stretch\" (got \"", fit, "\")");
  }
  return k;
}

double Intrinsics::HfovDeg() const { return 2 * std::atan(width / (2 * fx)) / kDegToRad; }
double Intrinsics::VfovDeg() const { return 2 * std::atan(height / (2 * fy)) / kDegToRad; }

// ---- CameraConfig ----

void CameraConfig::Validate() const {
  const auto& k = intrinsics;
  IWM_CHECK(k.width >= 1 && k.width <= 4096 && k.height >= 1 && k.height <= 4096,
            "iwm.render.camera: width and height must be in 1..4096 (got ", k.width, "x", k.height,
            ")");
  IWM_CHECK(std::isfinite(k.fx) && std::isfinite(k.fy) && k.fx > 0 && k.fy > 0,
            "iwm.render.camera: focal lengths must be finite and > 0 (got fx=", k.fx, ", fy=", k.fy,
            ")");
  IWM_CHECK(std::isfinite(k.cx) && std::isfinite(k.cy),
            "iwm.render.camera: principal point must be finite (got ", k.cx, ", ", k.cy, ")");
  IWM_CHECK(std::isfinite(near_m) && std::isfinite(far_m) && near_m > 0 && far_m > near_m,
            "iwm.render.camera: range must satisfy 0 < near < far (got near=", near_m,
            ", far=", far_m, ")");
  // The agent reads depth <= 0 (and NaN) as invalid (agent.h): any other value would look
  // like a real surface to it.
  IWM_CHECK(std::isfinite(invalid_depth) && invalid_depth <= 0,
            "iwm.render.camera: invalid_depth must be 0 (a D435's value) or negative, which the "
            "agent reads as no return (got ",
            invalid_depth, ")");
  IWM_CHECK(mount.p.allFinite() && mount.q.coeffs().allFinite(),
            "iwm.render.camera: mount pose must be finite");
  IWM_CHECK(max_triangles_per_mesh == 0 || max_triangles_per_mesh >= 4,
            "iwm.render.camera: max_triangles_per_mesh must be 0 (no limit) or >= 4 (got ",
            max_triangles_per_mesh, ")");
  noise.Validate("iwm.render.camera");
}

Pose LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& look_at, const Eigen::Vector3d& up) {
  const Eigen::Vector3d fwd = look_at - eye;
  IWM_CHECK(fwd.norm() > 1e-9, "iwm.render: look_at must differ from the eye position");
  const Eigen::Vector3d z = fwd.normalized();
  Eigen::Vector3d x = z.cross(up);  // image right = forward x up (y points down)
  IWM_CHECK(x.norm() > 1e-9 * std::max(1.0, up.norm()),
            "iwm.render: the up vector must not be parallel to the viewing direction");
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d R;
  R.col(0) = x;
  R.col(1) = y;
  R.col(2) = z;
  return Pose(eye, Eigen::Quaterniond(R));
}

// ---- RenderMesh ----

std::shared_ptr<const RenderMesh> RenderMesh::Make(const assets::TriMesh& mesh, int max_triangles) {
  const std::string label = mesh.name.empty() ? std::string("(unnamed)") : mesh.name;
  const int nv = mesh.num_vertices();
  IWM_CHECK(mesh.vertices.allFinite(), "iwm.render: mesh '", label,
            "' has non-finite vertex coordinates");
  for (int f = 0; f < mesh.num_faces(); ++f) {
    for (int j = 0; j < 3; ++j) {
      const int i = mesh.faces(f, j);
      IWM_CHECK(i >= 0 && i < nv, "iwm.render: mesh '", label, "' face ", f, " has vertex index ",
                i, " (expected 0..", nv - 1, ")");
    }
  }
  std::shared_ptr<RenderMesh> out(new RenderMesh());
  out->id_ = next_mesh_id.fetch_add(1);
  out->source_triangles_ = mesh.num_faces();
  out->name_ = label;
  const assets::TriMesh welded = Weld(mesh);
  // Orientation is judged on the welded source: clustering may pinch a closed surface,
  // but it keeps the winding of every face it keeps.
  const Orientation orient = AnalyseOrientation(welded);
  out->closed_ = orient.closed;
  out->flipped_ = orient.closed && orient.volume < 0;
  const bool decimate = max_triangles > 0 && welded.num_faces() > max_triangles;
  const assets::TriMesh reduced = decimate ? Decimate(welded, max_triangles) : assets::TriMesh{};
  const assets::TriMesh& m = decimate ? reduced : welded;
  out->vertices_.resize(static_cast<size_t>(m.num_vertices()) * 3);
  for (int i = 0; i < m.num_vertices(); ++i)
    for (int j = 0; j < 3; ++j) out->vertices_[3 * i + j] = static_cast<float>(m.vertices(i, j));
  out->indices_.resize(static_cast<size_t>(m.num_faces()) * 3);
  for (int f = 0; f < m.num_faces(); ++f) {
    for (int j = 0; j < 3; ++j) {
      const int src = out->flipped_ ? 2 - j : j;  // reverse the winding of inward meshes
      out->indices_[3 * f + j] = static_cast<uint32_t>(m.faces(f, src));
    }
  }
  if (m.num_vertices() > 0) {
    out->lo_ = m.vertices.colwise().minCoeff().cast<float>().transpose();
    out->hi_ = m.vertices.colwise().maxCoeff().cast<float>().transpose();
  }
  return out;
}

// ---- Scene ----

int Scene::Add(const assets::TriMesh& mesh, const Pose& X_WO, const std::string& name,
               int max_triangles) {
  return Add(RenderMesh::Make(mesh, max_triangles), X_WO, name);
}

int Scene::Add(std::shared_ptr<const RenderMesh> mesh, const Pose& X_WO, const std::string& name) {
  IWM_CHECK(mesh != nullptr, "iwm.render.scene:add: mesh is null");
  IWM_CHECK(X_WO.p.allFinite() && X_WO.q.coeffs().allFinite(), "iwm.render.scene:add: pose of '",
            name, "' is not finite");
  objects_.push_back(Object{std::move(mesh), X_WO, name, true});
  return size() - 1;
}

void Scene::CheckIndex(int object, const char* fname) const {
  IWM_CHECK(object >= 0 && object < size(), fname, ": object index out of range (got ", object,
            ", expected 0..", size() - 1, ")");
}

void Scene::SetPose(int object, const Pose& X_WO) {
  CheckIndex(object, "iwm.render.scene:set_pose");
  IWM_CHECK(X_WO.p.allFinite() && X_WO.q.coeffs().allFinite(),
            "iwm.render.scene:set_pose: pose of '", objects_[object].name, "' is not finite");
  objects_[object].X_WO = X_WO;
}

void Scene::SetVisible(int object, bool visible) {
  CheckIndex(object, "iwm.render.scene:set_visible");
  objects_[object].visible = visible;
}

const Pose& Scene::pose(int object) const {
  CheckIndex(object, "iwm.render.scene:pose");
  return objects_[object].X_WO;
}

const std::string& Scene::name(int object) const {
  CheckIndex(object, "iwm.render.scene:name");
  return objects_[object].name;
}

const std::shared_ptr<const RenderMesh>& Scene::mesh(int object) const {
  CheckIndex(object, "iwm.render.scene:mesh");
  return objects_[object].mesh;
}

int Scene::num_triangles() const {
  int n = 0;
  for (const auto& o : objects_)
    if (o.visible) n += o.mesh->num_triangles();
  return n;
}

// ---- DepthCamera ----

DepthCamera::DepthCamera(const CameraConfig& config) : config_(config) {
  config_.Validate();
  const auto& k = config_.intrinsics;
  const double W = k.width, H = k.height;
  gl_near_ = config_.near_m * 0.5;
  gl_far_ = config_.far_m;
  const double n = gl_near_, f = gl_far_;
  // Row-major P, rows 0 and 1 map the optical frame to the image convention of camera.h
  // with image row 0 at window y = 0 (so the depth buffer needs no flip).
  const double P[4][4] = {{2 * k.fx / W, 0, 1 - 2 * k.cx / W, 0},
                          {0, -2 * k.fy / H, 1 - 2 * k.cy / H, 0},
                          {0, 0, -(f + n) / (f - n), -2 * f * n / (f - n)},
                          {0, 0, -1, 0}};
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) projection_[c * 4 + r] = static_cast<float>(P[r][c]);
}

Eigen::Vector3d DepthCamera::Project(const Eigen::Vector3d& p_C) const {
  const auto& k = config_.intrinsics;
  return {k.fx * p_C.x() / p_C.z() + k.cx, k.fy * p_C.y() / p_C.z() + k.cy, p_C.z()};
}

void DepthCamera::Render(const Scene& scene, const Pose& X_WH, std::span<float> out,
                         Rng* noise_rng) const {
  IWM_CHECK(X_WH.p.allFinite() && X_WH.q.coeffs().allFinite(),
            "iwm.render.camera:render: hand pose is not finite");
  RenderView(scene, X_WH * config_.mount, out, noise_rng);
}

void DepthCamera::RenderFromCamera(const Scene& scene, const Pose& X_WC, std::span<float> out,
                                   Rng* noise_rng) const {
  IWM_CHECK(X_WC.p.allFinite() && X_WC.q.coeffs().allFinite(),
            "iwm.render.camera:render_from: camera pose is not finite");
  RenderView(scene, X_WC, out, noise_rng);
}

void DepthCamera::RenderView(const Scene& scene, const Pose& X_WC, std::span<float> out,
                             Rng* noise_rng) const {
  IWM_CHECK(out.size() == num_pixels(), "iwm.render.camera:render: output buffer has ", out.size(),
            " floats (expected ", width(), "x", height(), " = ", num_pixels(), ")");
  GlContext& gl = GlContext::ForThisThread(width(), height());
  gl.Begin();
  gl.SetProjection(projection_);
  // GL eye frame = optical frame rotated by pi about x (GL looks down -z with y up).
  const Pose X_CW = X_WC.Inverse();
  Eigen::Matrix4d E = Eigen::Matrix4d::Identity();
  E(1, 1) = -1;
  E(2, 2) = -1;
  Eigen::Matrix4d V = Eigen::Matrix4d::Identity();
  V.topLeftCorner<3, 3>() = X_CW.q.toRotationMatrix();
  V.topRightCorner<3, 1>() = X_CW.p;
  const Eigen::Matrix4d EV = E * V;
  // Near objects first, so the depth test rejects the fragments they hide early. The
  // order is a pure function of scene and pose (ties by index): same bytes every time.
  thread_local std::vector<std::pair<double, int>> order;
  order.clear();
  const auto& objects = scene.objects();
  for (int i = 0; i < static_cast<int>(objects.size()); ++i) {
    const auto& o = objects[i];
    if (!o.visible || o.mesh->num_triangles() == 0) continue;
    const Eigen::Vector3d centre = 0.5 * (o.mesh->bbox_lo() + o.mesh->bbox_hi()).cast<double>();
    order.emplace_back((X_CW * (o.X_WO * centre)).z(), i);
  }
  std::sort(order.begin(), order.end());
  float mv[16];
  for (const auto& [z, i] : order) {
    const auto& o = objects[i];
    Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
    M.topLeftCorner<3, 3>() = o.X_WO.q.toRotationMatrix();
    M.topRightCorner<3, 1>() = o.X_WO.p;
    const Eigen::Matrix4d MV = EV * M;  // column-major storage, as GL wants
    for (int k = 0; k < 16; ++k) mv[k] = static_cast<float>(MV.data()[k]);
    gl.Draw(o.mesh, mv);
  }
  const uint32_t* depth = gl.End();
  const uint32_t mask = gl.depth_max();
  const double inv_max = 1.0 / static_cast<double>(mask);
  const double n = gl_near_, f = gl_far_;
  const double nf = n * f, fmn = f - n;
  const double lo = config_.near_m, hi = config_.far_m;
  const float bad = config_.invalid_depth;
  const int W = width(), H = height(), stride = gl.stride();
  for (int r = 0; r < H; ++r) {
    const uint32_t* row = depth + static_cast<size_t>(r) * stride;
    float* dst = out.data() + static_cast<size_t>(r) * W;
    for (int c = 0; c < W; ++c) {
      const uint32_t v = row[c] & mask;
      if (v >= mask) {
        dst[c] = bad;
        continue;
      }
      const double z = nf / (f - (v * inv_max) * fmn);
      dst[c] = (z >= lo && z <= hi) ? static_cast<float>(z) : bad;
    }
  }
  if (config_.noise.enabled && noise_rng != nullptr) {
    ApplyNoise(config_.noise, config_.intrinsics, lo, hi, bad, out, *noise_rng);
  }
}

void WarmUpContexts(ThreadPool& pool, int width, int height) {
  pool.RunOnEachWorker([width, height](int) {
    GlContext::ForThisThread(width, height);  // creation warms up
  });
}

}  // namespace iwm::render
