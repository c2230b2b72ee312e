// Compiled as C++20 (render/camera.h uses std::span); no Simbody here.
#include "sim/env_view.h"

#include <algorithm>
#include <map>

#ifndef IWM_SIM_HAVE_RENDER
#include "core/error.h"
namespace iwm::sim {
struct PoolCamera::Views {};
PoolCamera::PoolCamera(std::shared_ptr<const render::DepthCamera>,
                       const std::vector<const InsertionEnv*>&, uint64_t) {
  Fail("pool:set_camera: built without the render layer");
}
PoolCamera::~PoolCamera() = default;
void PoolCamera::Render(int, const InsertionEnv&) {}
void PoolCamera::RenderFinal(int, const InsertionEnv&, bool) {}
int PoolCamera::width() const { return 0; }
int PoolCamera::height() const { return 0; }
void RenderEnvView(const render::DepthCamera&, const InsertionEnv&, float*, Rng*) {
  Fail("env:render_camera: built without the render layer");
}
void RenderEnvExternal(const render::DepthCamera&, const InsertionEnv&, float*) {
  Fail("env:render_external: built without the render layer");
}
}  // namespace iwm::sim
#else

#include "core/error.h"
#include "render/camera.h"
#include "render/primitives.h"
#include "sim/insertion_env.h"

namespace iwm::sim {
namespace {

assets::TriMesh ShapeMesh(const ShapeSpec& s) {
  switch (s.kind) {
    case ShapeSpec::Kind::kBox:
      return render::MakeBox(s.size);
    case ShapeSpec::Kind::kCylinder:  // URDF cylinders are centred; MakeCylinder starts at z = 0
      return render::Transformed(render::MakeCylinder(s.size.x(), s.size.z(), 24),
                                 Eigen::Matrix3d::Identity(),
                                 Eigen::Vector3d(0, 0, -0.5 * s.size.z()));
    case ShapeSpec::Kind::kSphere:
      return render::MakeBox(Eigen::Vector3d::Constant(2 * s.size.x()));
    case ShapeSpec::Kind::kMesh:
      break;
  }
  return {};
}

struct View {
  render::Scene scene;
  int socket = -1, plug = -1;
  std::vector<std::pair<int, int> > links;  // (scene object, link index)
  std::vector<Pose> link_shape_pose;        // X_LS per object in links
};

// Shared prepared meshes: robot primitives (same for every env) and per-assembly meshes.
struct MeshCache {
  std::vector<std::shared_ptr<const render::RenderMesh> > robot_meshes;  // per (link, visual)
  std::vector<std::pair<int, Pose> > robot_owner;                        // link and X_LS
  std::shared_ptr<const render::RenderMesh> table;
  std::map<const ContactAssembly*, std::pair<std::shared_ptr<const render::RenderMesh>,
                                             std::shared_ptr<const render::RenderMesh> > >
      assemblies;

  void Build(const RobotSpec& robot, int budget) {
    if (table) return;
    table = render::RenderMesh::Make(render::MakePlane(2.0, 2.0), 0);
    for (size_t l = 0; l < robot.links.size(); ++l)
      for (const ShapeSpec& s : robot.links[l].visuals) {
        assets::TriMesh m = ShapeMesh(s);
        if (m.num_faces() == 0) continue;
        m.name = robot.links[l].name;
        robot_meshes.push_back(render::RenderMesh::Make(m, budget));
        robot_owner.emplace_back(static_cast<int>(l), s.X_LS);
      }
  }
  const std::pair<std::shared_ptr<const render::RenderMesh>,
                  std::shared_ptr<const render::RenderMesh> >&
  For(const ContactAssembly& a, int budget) {
    auto it = assemblies.find(&a);
    if (it != assemblies.end()) return it->second;
    std::shared_ptr<const render::RenderMesh> plug, socket;
    if (a.plug_mesh) plug = render::RenderMesh::Make(*a.plug_mesh, budget);
    if (a.socket_mesh) socket = render::RenderMesh::Make(*a.socket_mesh, budget);
    return assemblies.emplace(&a, std::make_pair(plug, socket)).first->second;
  }
};

View MakeView(MeshCache& cache, const InsertionEnv& env, int budget) {
  cache.Build(env.robot(), budget);
  View v;
  const SceneConfig& c = env.config();
  v.scene.Add(cache.table, Pose(Eigen::Vector3d(0.5, 0, c.table_z), Eigen::Quaterniond::Identity()),
              "table");
  const auto& [plug, socket] = cache.For(env.assembly(), budget);
  if (socket) v.socket = v.scene.Add(socket, Pose(), "socket");
  if (plug) v.plug = v.scene.Add(plug, Pose(), "plug");
  for (size_t k = 0; k < cache.robot_meshes.size(); ++k) {
    const int obj = v.scene.Add(cache.robot_meshes[k], Pose(), cache.robot_meshes[k]->name());
    v.links.emplace_back(obj, cache.robot_owner[k].first);
    v.link_shape_pose.push_back(cache.robot_owner[k].second);
  }
  return v;
}

void UpdateView(View& v, const InsertionEnv& env) {
  const TruePoses p = env.Poses();
  if (v.socket >= 0) v.scene.SetPose(v.socket, p.socket);
  if (v.plug >= 0) v.scene.SetPose(v.plug, p.plug);
  for (size_t k = 0; k < v.links.size(); ++k)
    v.scene.SetPose(v.links[k].first, env.LinkPose(v.links[k].second) * v.link_shape_pose[k]);
}

}  // namespace

struct PoolCamera::Views {
  MeshCache cache;
  std::vector<View> views;
};

PoolCamera::PoolCamera(std::shared_ptr<const render::DepthCamera> camera,
                       const std::vector<const InsertionEnv*>& envs, uint64_t seed)
    : camera_(std::move(camera)), views_(std::make_unique<Views>()) {
  IWM_CHECK(camera_ != nullptr, "pool:set_camera: camera is nil");
  const int budget = camera_->config().max_triangles_per_mesh;
  for (const InsertionEnv* e : envs) views_->views.push_back(MakeView(views_->cache, *e, budget));
  depth_.assign(envs.size() * camera_->num_pixels(), camera_->config().invalid_depth);
  final_depth_ = depth_;
  const Rng root(seed);
  for (size_t i = 0; i < envs.size(); ++i) rngs_.push_back(NoiseStream(root.Split(i)));
}

PoolCamera::~PoolCamera() = default;

int PoolCamera::width() const { return camera_->width(); }
int PoolCamera::height() const { return camera_->height(); }

void PoolCamera::Render(int i, const InsertionEnv& env) {
  View& v = views_->views[i];
  UpdateView(v, env);
  Rng* rng = camera_->config().noise.enabled ? &rngs_[i] : nullptr;
  camera_->Render(v.scene, env.Poses().hand,
                  depth_.data() + static_cast<size_t>(i) * camera_->num_pixels(), rng);
}

void PoolCamera::RenderFinal(int i, const InsertionEnv& env, bool valid) {
  float* out = final_depth_.data() + static_cast<size_t>(i) * camera_->num_pixels();
  if (!valid) {
    std::fill(out, out + camera_->num_pixels(), camera_->config().invalid_depth);
    return;
  }
  View& v = views_->views[i];
  UpdateView(v, env);
  Rng* rng = camera_->config().noise.enabled ? &rngs_[i] : nullptr;
  camera_->Render(v.scene, env.Poses().hand, out, rng);
}

void RenderEnvView(const render::DepthCamera& camera, const InsertionEnv& env, float* out,
                   Rng* rng) {
  MeshCache cache;
  View v = MakeView(cache, env, camera.config().max_triangles_per_mesh);
  UpdateView(v, env);
  camera.Render(v.scene, env.Poses().hand, out, rng);
}

void RenderEnvExternal(const render::DepthCamera& camera, const InsertionEnv& env, float* out) {
  MeshCache cache;
  View v = MakeView(cache, env, camera.config().max_triangles_per_mesh);
  UpdateView(v, env);
  const Pose X_WC = env.Poses().socket * camera.config().mount;
  camera.RenderFromCamera(v.scene, X_WC, std::span<float>(out, camera.num_pixels()), nullptr);
}

}  // namespace iwm::sim
#endif  // IWM_SIM_HAVE_RENDER
