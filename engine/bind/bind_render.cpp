// Lua module iwm.render: depth cameras, scenes of meshes, depth images and their writers.
// Exports:
//   iwm.render.camera{mount=, width=, height=, noise=, near_m=, far_m=, invalid_depth=, seed=,
//                     hfov_deg=, vfov_deg=, max_triangles=, scene_file=}   a Camera; mount = "default" | "alt" | "external" (names
//                                    from scenes/cameras.lua) or a table {position=, look_at=,
//                                    up=} / {position=, quat_xyzw=}; noise = false | true |
//                                    {param = value} (overrides of the scene file's noise)
//   iwm.render.mounts([scene_file])  sorted list of the mount names in scenes/cameras.lua
//   iwm.render.scene()               an empty Scene
//   iwm.render.mesh(m [, {max_triangles=, name=}])  a prepared Mesh from a Mesh, an
//                                    iwm.assets mesh or {vertices={{x,y,z},...}, faces=
//                                    {{i,j,k},...}} (1-based indices), decimated to the budget
//   iwm.render.box{size=, subdivisions=}          a box Mesh centred at the origin
//   iwm.render.plane{size=, subdivisions=}        a square in z = 0, normal +z
//   iwm.render.cylinder{radius=, height=, segments=}  along z, base at z = 0
//   iwm.render.block_with_hole{size=, hole_radius=, hole_depth=, segments=}  a socket block
//   iwm.render.demo_scene{detail=, plug_gap_m=}  -> Scene, hand_pose: an insertion-like stand-in
//                                    (table, socket, plug, fingers, hand; objects 1..6 in that order)
//   iwm.render.look_at(eye, target, up)  pose {p=, q=} of a camera at eye looking at target
//   iwm.render.image(width, height [, values])  a DepthImage (values: table, row-major)
//   iwm.render.save_depth_png(img, path)         16-bit PNG, 0.1 mm units, 0 = invalid
//   iwm.render.load_depth_png(path)              -> DepthImage
//   iwm.render.save_color_png(img, path [, {min=, max=, shade=, camera=, scale=}])
//                                    8-bit colour-mapped PNG (Turbo, near red, invalid black);
//                                    shade = true draws shaded surfaces (needs camera=)
//   iwm.render.save_grid{images=, path=, labels=, cols=, cell=, title=, camera=, min=, max=}
//                                    a contact sheet: shaded images in a labelled grid
//   iwm.render.recorder{path=, fps=, scale=, min=, max=, quality=, camera=, external_camera=}
//                                    an MJPG/AVI episode Recorder
//   iwm.render.warm_up([width, height])  creates and warms the GL context of every worker
//   cam:render(scene [, hand_pose])  -> DepthImage seen from the mount on a hand at hand_pose
//                                    (identity if absent; for "external", the world pose).
//                                    cam:render(x, ...) with any other x calls
//                                    x:render_camera(cam, ...) (the sim layer's env hook)
//   cam:render_from(scene, camera_pose)  -> DepthImage from a camera pose in the world
//   cam:intrinsics()                 {width=, height=, fx=, fy=, cx=, cy=, hfov_deg=, vfov_deg=}
//   cam:info()                       {mount=, near_m=, far_m=, invalid_depth=, noise=, mount_pose=}
//   cam:project(p)                   u, v, z of a camera-frame point (pixel units)
//   cam:width(), cam:height(), cam:seed(n)  (re)seeds the camera's noise stream
//   scene:add(mesh [, pose [, name]]) -> object index (1-based); mesh as for iwm.render.mesh
//   scene:set_pose(i, pose), scene:pose(i), scene:set_visible(i, bool), scene:size(),
//   scene:triangles(), scene:name(i)
//   img:width(), img:height(), img:at(row, col) (1-based), img:stats() {valid=, min=, max=,
//   mean=}, img:to_table(), img:bytes() (raw float32 little-endian), #img
//   mesh:triangles(), mesh:source_triangles(), mesh:name()   (an iwm.render.Mesh)
//   rec:add(img [, external_img]), rec:frames(), rec:close() -> frame count
// Poses are {p = {x, y, z}, q = {x, y, z, w}} (q optional), or {x, y, z [, qx, qy, qz, qw]}.
// Other layers' bindings take a camera with CheckShared<render::DepthCamera>(L, i,
// "iwm.render.Camera", fname).
#include <algorithm>
#include <cstring>
#include <string>
#include <vector>

#include "bind/modules.h"
#include "bind/runtime.h"
#include "core/error.h"
#include "core/rng.h"
#include "core/thread_pool.h"
#include "render/camera.h"
#include "render/demo_scene.h"
#include "render/image_io.h"
#include "render/primitives.h"
#include "render/recorder.h"

namespace iwm::bind {
namespace {

using render::DepthCamera;
using render::DepthImage;
using render::RenderMesh;
using render::Scene;

constexpr const char* kCamera = "iwm.render.Camera";
constexpr const char* kScene = "iwm.render.Scene";
constexpr const char* kMesh = "iwm.render.Mesh";
constexpr const char* kImage = "iwm.render.DepthImage";
constexpr const char* kRecorder = "iwm.render.Recorder";
constexpr const char* kAssetsMesh = "iwm.assets.Mesh";  // bind_assets.cpp: shared_ptr<const TriMesh>
constexpr uint64_t kNoiseStream = 0x72656e646572ull;  // "render"

// ---------------------------------------------------------------- poses and vectors

Eigen::Vector3d Vec3(const std::vector<double>& v, const std::string& what) {
  IWM_CHECK(v.size() == 3, what, " must have 3 numbers (got ", v.size(), ")");
  return {v[0], v[1], v[2]};
}

Eigen::Vector3d CheckVec3(lua_State* L, int idx, const char* fname, const char* what) {
  return Vec3(CheckNumberArray(L, idx, fname, what), std::string(fname) + ": " + what);
}

Pose CheckPose(lua_State* L, int idx, const char* fname) {
  idx = lua_absindex(L, idx);
  IWM_CHECK(lua_istable(L, idx), fname, ": pose must be a table {p=, q=} or {x, y, z, ...} (got ",
            TypeName(L, idx), ")");
  lua_getfield(L, idx, "p");
  const bool keyed = !lua_isnil(L, -1);
  lua_pop(L, 1);
  Eigen::Vector3d p;
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  if (keyed) {
    Options o(L, idx, fname);
    p = Vec3(*o.NumberArray("p", true), std::string(fname) + ": pose.p");
    if (auto qv = o.NumberArray("q")) {
      IWM_CHECK(qv->size() == 4, fname, ": pose.q must have 4 numbers x, y, z, w (got ",
                qv->size(), ")");
      q = Eigen::Quaterniond((*qv)[3], (*qv)[0], (*qv)[1], (*qv)[2]);
    }
    o.Finish();
  } else {
    const std::vector<double> v = CheckNumberArray(L, idx, fname, "pose");
    IWM_CHECK(v.size() == 3 || v.size() == 7, fname,
              ": pose must have 3 (x, y, z) or 7 (x, y, z, qx, qy, qz, qw) numbers (got ",
              v.size(), ")");
    p = {v[0], v[1], v[2]};
    if (v.size() == 7) q = Eigen::Quaterniond(v[6], v[3], v[4], v[5]);
  }
  IWM_CHECK(q.norm() > 1e-9, fname, ": pose quaternion has zero length");
  return Pose(p, q.normalized());
}


// ---------------------------------------------------------------- meshes

std::shared_ptr<const RenderMesh> MeshFromTable(lua_State* L, int idx, const char* fname,
                                                int max_triangles, const std::string& name) {
  assets::TriMesh m;
  m.name = name.empty() ? "lua mesh" : name;
  auto rows = [&](const char* key, int* count) {
    lua_getfield(L, idx, key);
    IWM_CHECK(lua_istable(L, -1), fname, ": mesh table needs '", key,
              "' as a table of triples (got ", TypeName(L, -1), ")");
    *count = static_cast<int>(luaL_len(L, -1));
  };
  int nv = 0, nf = 0;
  rows("vertices", &nv);
  m.vertices.resize(nv, 3);
  for (int i = 0; i < nv; ++i) {
    lua_rawgeti(L, -1, i + 1);
    m.vertices.row(i) = Vec3(CheckNumberArray(L, -1, fname, "vertex"), std::string(fname) +
                                                                          ": vertex " +
                                                                          std::to_string(i + 1))
                            .transpose();
    lua_pop(L, 1);
  }
  lua_pop(L, 1);
  rows("faces", &nf);
  m.faces.resize(nf, 3);
  for (int f = 0; f < nf; ++f) {
    lua_rawgeti(L, -1, f + 1);
    const std::vector<double> v = CheckNumberArray(L, -1, fname, "face");
    IWM_CHECK(v.size() == 3, fname, ": face ", f + 1, " must have 3 indices (got ", v.size(), ")");
    for (int j = 0; j < 3; ++j) {
      IWM_CHECK(v[j] == std::floor(v[j]) && v[j] >= 1 && v[j] <= nv, fname, ": face ", f + 1,
                " index ", v[j], " is not a vertex (expected 1..", nv, ")");
      m.faces(f, j) = static_cast<int>(v[j]) - 1;
    }
    lua_pop(L, 1);
  }
  lua_pop(L, 1);
  return RenderMesh::Make(m, max_triangles);
}

// Accepts a prepared Mesh, an iwm.assets mesh (through its to_render hook) or a table.
std::shared_ptr<const RenderMesh> CheckMesh(lua_State* L, int idx, const char* fname,
                                            int max_triangles, const std::string& name) {
  idx = lua_absindex(L, idx);
  if (IsType(L, idx, kMesh)) return CheckShared<const RenderMesh>(L, idx, kMesh, fname);
  if (IsType(L, idx, kAssetsMesh)) {
    const auto& m = CheckShared<const assets::TriMesh>(L, idx, kAssetsMesh, fname);
    return RenderMesh::Make(*m, max_triangles);
  }
  if (lua_istable(L, idx)) return MeshFromTable(L, idx, fname, max_triangles, name);
  // Another layer's mesh userdata: it may offer to_render_table() -> {vertices=, faces=}.
  if (lua_isuserdata(L, idx) && luaL_getmetafield(L, idx, "__index") != LUA_TNIL) {
    lua_getfield(L, -1, "to_render_table");
    lua_remove(L, -2);
    if (lua_isfunction(L, -1)) {
      lua_pushvalue(L, idx);
      lua_call(L, 1, 1);
      auto mesh = MeshFromTable(L, lua_gettop(L), fname, max_triangles, name);
      lua_pop(L, 1);
      return mesh;
    }
    lua_pop(L, 1);
  }
  Fail(fname, ": expected a mesh (iwm.render.Mesh, an iwm.assets mesh or {vertices=, faces=}), got ",
       TypeName(L, idx));
}

void PushMesh(lua_State* L, std::shared_ptr<const RenderMesh> m) {
  PushShared<const RenderMesh>(L, std::move(m), kMesh);
}

// ---------------------------------------------------------------- images

DepthImage& CheckImage(lua_State* L, int idx, const char* fname) {
  return *CheckShared<DepthImage>(L, idx, kImage, fname);
}

void PushImage(lua_State* L, DepthImage img) {
  PushShared<DepthImage>(L, std::make_shared<DepthImage>(std::move(img)), kImage);
}

// ---------------------------------------------------------------- scene file

// Pushes the table returned by the camera scene file (default: <iwm.root>/scenes/cameras.lua).
std::string PushSceneFile(lua_State* L, const std::optional<std::string>& path_opt) {
  std::string path;
  if (path_opt) {
    path = *path_opt;
  } else {
    lua_getglobal(L, "iwm");
    lua_getfield(L, -1, "root");
    path = lua_isstring(L, -1) ? lua_tostring(L, -1) : ".";
    lua_pop(L, 2);
    path += "/scenes/cameras.lua";
  }
  if (luaL_loadfile(L, path.c_str()) != LUA_OK) {
    const std::string msg = lua_tostring(L, -1);
    lua_pop(L, 1);
    Fail("iwm.render.camera: cannot load the camera scene file '", path, "' (", msg, ")");
  }
  if (lua_pcall(L, 0, 1, 0) != LUA_OK) {
    const std::string msg = lua_tostring(L, -1);
    lua_pop(L, 1);
    Fail("iwm.render.camera: error running '", path, "' (", msg, ")");
  }
  IWM_CHECK(lua_istable(L, -1), "iwm.render.camera: '", path,
            "' must return a table (got ", TypeName(L, -1), ")");
  return path;
}

void ReadNoise(lua_State* L, int idx, const std::string& fname, render::NoiseParams* p) {
  Options o(L, lua_absindex(L, idx), fname.c_str());
  auto num = [&](const char* key, double* dst) {
    if (auto v = o.Number(key)) *dst = *v;
  };
  num("sigma_abs_m", &p->sigma_abs_m);
  num("sigma_rel", &p->sigma_rel);
  num("edge_threshold_m", &p->edge_threshold_m);
  num("edge_dropout", &p->edge_dropout);
  num("grazing_angle_deg", &p->grazing_angle_deg);
  num("grazing_dropout", &p->grazing_dropout);
  num("random_dropout", &p->random_dropout);
  num("quantum_m", &p->quantum_m);
  if (auto e = o.Boolean("enabled")) p->enabled = *e;
  o.Finish();
  p->Validate(fname);
}

// A mount table {position=, look_at= [, up=]} or {position=, quat_xyzw=}, plus the optional
// keys `extra` lets through (the external view's intrinsics).
Pose ReadMount(Options& o, const std::string& fname) {
  const Eigen::Vector3d pos = Vec3(*o.NumberArray("position", true), fname + ".position");
  o.String("description");
  auto look = o.NumberArray("look_at");
  auto quat = o.NumberArray("quat_xyzw");
  auto up = o.NumberArray("up");
  IWM_CHECK(look.has_value() != quat.has_value(), fname,
            ": a mount needs exactly one of 'look_at' and 'quat_xyzw'");
  if (look) {
    const Eigen::Vector3d u = up ? Vec3(*up, fname + ".up") : Eigen::Vector3d(0, 0, -1);
    return render::LookAt(pos, Vec3(*look, fname + ".look_at"), u);
  }
  IWM_CHECK(quat->size() == 4, fname, ".quat_xyzw must have 4 numbers (got ", quat->size(), ")");
  const Eigen::Quaterniond q((*quat)[3], (*quat)[0], (*quat)[1], (*quat)[2]);
  IWM_CHECK(q.norm() > 1e-9, fname, ".quat_xyzw has zero length");
  return Pose(pos, q.normalized());
}

struct FileDefaults {
  double hfov = render::kD435DepthHfovDeg, vfov = render::kD435DepthVfovDeg;
  std::string fit = "crop";
  render::CameraConfig config;
};

// Reads the top level of the scene file at idx (keeps mounts/external for later).
FileDefaults ReadSceneFile(lua_State* L, int idx, const std::string& path) {
  FileDefaults d;
  const std::string fn = path;
  Options o(L, idx, fn.c_str());
  o.PushRaw("sensor");
  if (!lua_isnil(L, -1)) {
    Options s(L, lua_gettop(L), (fn + ": sensor").c_str());
    s.String("name");
    if (auto v = s.Number("hfov_deg")) d.hfov = *v;
    if (auto v = s.Number("vfov_deg")) d.vfov = *v;
    if (auto v = s.String("fit")) d.fit = *v;
    s.Finish();
  }
  lua_pop(L, 1);
  const int w = static_cast<int>(o.Integer("width").value_or(96));
  const int h = static_cast<int>(o.Integer("height").value_or(96));
  d.config.intrinsics = render::Intrinsics::FromFov(w, h, d.hfov, d.vfov, d.fit);
  if (auto v = o.Number("near_m")) d.config.near_m = *v;
  if (auto v = o.Number("far_m")) d.config.far_m = *v;
  if (auto v = o.Number("invalid_depth")) d.config.invalid_depth = static_cast<float>(*v);
  if (auto v = o.Integer("max_triangles_per_mesh"))
    d.config.max_triangles_per_mesh = static_cast<int>(*v);
  o.PushRaw("noise");
  if (!lua_isnil(L, -1)) ReadNoise(L, -1, fn + ": noise", &d.config.noise);
  lua_pop(L, 1);
  o.PushRaw("mounts");
  lua_pop(L, 1);
  o.PushRaw("external");
  lua_pop(L, 1);
  o.Finish();
  return d;
}

// ---------------------------------------------------------------- camera

struct NoiseState {  // kept in the camera userdata's user value
  uint64_t seed;
  uint64_t frame;
};

Rng NextNoiseRng(lua_State* L, int cam_idx) {
  lua_getiuservalue(L, cam_idx, 1);
  auto* st = static_cast<NoiseState*>(lua_touserdata(L, -1));
  lua_pop(L, 1);
  IWM_CHECK(st != nullptr, "iwm.render.Camera: missing noise state");
  return Rng(st->seed, kNoiseStream).Split(st->frame++);
}

IWM_LUA_FN(l_camera) {
  const char* fn = "iwm.render.camera";
  CheckArgCount(L, 0, 1, fn);
  Options o(L, 1, fn, true);
  const auto scene_file = o.String("scene_file");
  const std::string path = PushSceneFile(L, scene_file);
  const int file = lua_gettop(L);
  FileDefaults d = ReadSceneFile(L, file, path);
  render::CameraConfig c = d.config;
  // The mount: a name from the file, or a table.
  std::string mount_name = "default";
  o.PushRaw("mount");
  const int mount_arg = lua_gettop(L);
  if (lua_isstring(L, mount_arg)) {
    mount_name = lua_tostring(L, mount_arg);
  } else if (!lua_isnil(L, mount_arg) && !lua_istable(L, mount_arg)) {
    Fail(fn, ": option 'mount' must be a mount name or a table (got ", TypeName(L, mount_arg), ")");
  }
  if (lua_istable(L, mount_arg)) {
    Options m(L, mount_arg, "iwm.render.camera: mount");
    c.mount = ReadMount(m, "iwm.render.camera: mount");
    m.Finish();
    mount_name = "custom";
  } else if (mount_name == "external") {
    lua_getfield(L, file, "external");
    IWM_CHECK(lua_istable(L, -1), fn, ": '", path, "' has no 'external' view table");
    const std::string en = path + ": external";
    Options m(L, lua_gettop(L), en.c_str());
    c.mount = ReadMount(m, en);
    const double hf = m.Number("hfov_deg").value_or(40), vf = m.Number("vfov_deg").value_or(30);
    const int w = static_cast<int>(m.Integer("width").value_or(320));
    const int h = static_cast<int>(m.Integer("height").value_or(240));
    d.hfov = hf;
    d.vfov = vf;
    c.intrinsics = render::Intrinsics::FromFov(w, h, hf, vf, "crop");
    d.fit = "crop";
    if (auto v = m.Number("near_m")) c.near_m = *v;
    if (auto v = m.Number("far_m")) c.far_m = *v;
    m.Finish();
    lua_pop(L, 1);
  } else {
    lua_getfield(L, file, "mounts");
    IWM_CHECK(lua_istable(L, -1), fn, ": '", path, "' has no 'mounts' table");
    lua_getfield(L, -1, mount_name.c_str());
    if (!lua_istable(L, -1)) {
      std::string names;
      lua_pushnil(L);
      while (lua_next(L, -3) != 0) {
        lua_pop(L, 1);
        if (lua_type(L, -1) == LUA_TSTRING) names += std::string(names.empty() ? "" : ", ") + lua_tostring(L, -1);
      }
      Fail(fn, ": unknown mount '", mount_name, "' (expected one of: ", names, ", external)");
    }
    const std::string mn = path + ": mounts." + mount_name;
    Options m(L, lua_gettop(L), mn.c_str());
    c.mount = ReadMount(m, mn);
    m.Finish();
    lua_pop(L, 2);
  }
  lua_pop(L, 1);  // mount option
  c.name = mount_name;
  // Overrides.
  const auto w = o.Integer("width"), h = o.Integer("height");
  const auto hfov = o.Number("hfov_deg"), vfov = o.Number("vfov_deg");
  if (hfov) d.hfov = *hfov;
  if (vfov) d.vfov = *vfov;
  if (w || h || hfov || vfov) {
    const int64_t ww = w.value_or(c.intrinsics.width), hh = h.value_or(c.intrinsics.height);
    IWM_CHECK(ww >= 1 && ww <= 4096 && hh >= 1 && hh <= 4096, fn,
              ": width and height must be in 1..4096 (got ", ww, "x", hh, ")");
    c.intrinsics = render::Intrinsics::FromFov(static_cast<int>(ww), static_cast<int>(hh), d.hfov,
                                               d.vfov, d.fit);
  }
  if (auto v = o.Number("near_m")) c.near_m = *v;
  if (auto v = o.Number("far_m")) c.far_m = *v;
  if (auto v = o.Number("invalid_depth")) c.invalid_depth = static_cast<float>(*v);
  if (auto v = o.Integer("max_triangles")) c.max_triangles_per_mesh = static_cast<int>(*v);
  o.PushRaw("noise");
  if (lua_isboolean(L, -1)) {
    c.noise.enabled = lua_toboolean(L, -1);
  } else if (lua_istable(L, -1)) {
    ReadNoise(L, -1, "iwm.render.camera: noise", &c.noise);
    c.noise.enabled = true;
  } else if (!lua_isnil(L, -1)) {
    Fail(fn, ": option 'noise' must be a boolean or a table of parameters (got ",
         TypeName(L, -1), ")");
  } else {
    c.noise.enabled = false;
  }
  lua_pop(L, 1);
  const int64_t seed = o.Integer("seed").value_or(static_cast<int64_t>(GlobalSeed()));
  IWM_CHECK(seed >= 0, fn, ": seed must be >= 0 (got ", seed, ")");
  o.Finish();
  lua_pop(L, 1);  // scene file table
  auto cam = std::make_shared<DepthCamera>(c);
  PushShared<DepthCamera>(L, cam, kCamera);
  auto* st = static_cast<NoiseState*>(lua_newuserdatauv(L, sizeof(NoiseState), 0));
  *st = NoiseState{static_cast<uint64_t>(seed), 0};
  lua_setiuservalue(L, -2, 1);
  return 1;
}

IWM_LUA_FN(l_mounts) {
  CheckArgCount(L, 0, 1, "iwm.render.mounts");
  std::optional<std::string> path;
  if (!lua_isnoneornil(L, 1)) path = CheckString(L, 1, "iwm.render.mounts", "scene_file");
  PushSceneFile(L, path);
  lua_getfield(L, -1, "mounts");
  std::vector<std::string> names;
  if (lua_istable(L, -1)) {
    lua_pushnil(L);
    while (lua_next(L, -2) != 0) {
      lua_pop(L, 1);
      if (lua_type(L, -1) == LUA_TSTRING) names.push_back(lua_tostring(L, -1));
    }
  }
  std::sort(names.begin(), names.end());
  lua_createtable(L, static_cast<int>(names.size()), 0);
  for (size_t i = 0; i < names.size(); ++i) {
    lua_pushstring(L, names[i].c_str());
    lua_rawseti(L, -2, static_cast<lua_Integer>(i + 1));
  }
  return 1;
}

const DepthCamera& CheckCamera(lua_State* L, int idx, const char* fname) {
  return *CheckShared<DepthCamera>(L, idx, kCamera, fname);
}

int RenderInto(lua_State* L, const DepthCamera& cam, const Scene& scene, const Pose& X,
               bool from_camera) {
  DepthImage img(cam.width(), cam.height(), cam.config().invalid_depth);
  Rng rng = cam.config().noise.enabled ? NextNoiseRng(L, 1) : Rng();
  Rng* r = cam.config().noise.enabled ? &rng : nullptr;
  if (from_camera) {
    cam.RenderFromCamera(scene, X, img.data, r);
  } else {
    cam.Render(scene, X, img.data, r);
  }
  PushImage(L, std::move(img));
  return 1;
}

IWM_LUA_FN(l_cam_render) {
  const char* fn = "iwm.render.Camera:render";
  const DepthCamera& cam = CheckCamera(L, 1, fn);
  if (!IsType(L, 2, kScene)) {
    // Anything else (a sim env) renders itself: x:render_camera(cam, ...).
    const int n = lua_gettop(L);
    if (n >= 2 && (lua_isuserdata(L, 2) || lua_istable(L, 2))) {
      lua_getfield(L, 2, "render_camera");
      if (lua_isfunction(L, -1)) {
        lua_pushvalue(L, 2);
        lua_pushvalue(L, 1);
        for (int i = 3; i <= n; ++i) lua_pushvalue(L, i);
        lua_call(L, n, LUA_MULTRET);
        return lua_gettop(L) - n;
      }
      lua_pop(L, 1);
    }
    Fail(fn, ": argument 2 must be an iwm.render.Scene or an object with a render_camera "
         "method such as a sim env (got ", TypeName(L, 2), ")");
  }
  const Scene& scene = *CheckShared<Scene>(L, 2, kScene, fn);
  const Pose X_WH = lua_isnoneornil(L, 3) ? Pose() : CheckPose(L, 3, fn);
  return RenderInto(L, cam, scene, X_WH, false);
}

IWM_LUA_FN(l_cam_render_from) {
  const char* fn = "iwm.render.Camera:render_from";
  CheckArgCount(L, 3, 3, fn);
  const DepthCamera& cam = CheckCamera(L, 1, fn);
  const Scene& scene = *CheckShared<Scene>(L, 2, kScene, fn);
  return RenderInto(L, cam, scene, CheckPose(L, 3, fn), true);
}

IWM_LUA_FN(l_cam_intrinsics) {
  const auto& k = CheckCamera(L, 1, "iwm.render.Camera:intrinsics").config().intrinsics;
  lua_createtable(L, 0, 8);
  lua_pushinteger(L, k.width);
  lua_setfield(L, -2, "width");
  lua_pushinteger(L, k.height);
  lua_setfield(L, -2, "height");
  const std::pair<const char*, double> kv[] = {{"fx", k.fx}, {"fy", k.fy}, {"cx", k.cx},
                                               {"cy", k.cy}, {"hfov_deg", k.HfovDeg()},
                                               {"vfov_deg", k.VfovDeg()}};
  for (const auto& [key, v] : kv) {
    lua_pushnumber(L, v);
    lua_setfield(L, -2, key);
  }
  return 1;
}

IWM_LUA_FN(l_cam_info) {
  const auto& c = CheckCamera(L, 1, "iwm.render.Camera:info").config();
  lua_createtable(L, 0, 8);
  lua_pushstring(L, c.name.c_str());
  lua_setfield(L, -2, "mount");
  lua_pushnumber(L, c.near_m);
  lua_setfield(L, -2, "near_m");
  lua_pushnumber(L, c.far_m);
  lua_setfield(L, -2, "far_m");
  lua_pushnumber(L, c.invalid_depth);
  lua_setfield(L, -2, "invalid_depth");
  lua_pushinteger(L, c.max_triangles_per_mesh);
  lua_setfield(L, -2, "max_triangles");
  PushPose(L, c.mount);
  lua_setfield(L, -2, "mount_pose");
  lua_pushboolean(L, c.noise.enabled);
  lua_setfield(L, -2, "noise");
  lua_createtable(L, 0, 8);
  const std::pair<const char*, double> kv[] = {
      {"sigma_abs_m", c.noise.sigma_abs_m},   {"sigma_rel", c.noise.sigma_rel},
      {"edge_threshold_m", c.noise.edge_threshold_m}, {"edge_dropout", c.noise.edge_dropout},
      {"grazing_angle_deg", c.noise.grazing_angle_deg},
      {"grazing_dropout", c.noise.grazing_dropout}, {"random_dropout", c.noise.random_dropout},
      {"quantum_m", c.noise.quantum_m}};
  for (const auto& [key, v] : kv) {
    lua_pushnumber(L, v);
    lua_setfield(L, -2, key);
  }
  lua_setfield(L, -2, "noise_params");
  return 1;
}

IWM_LUA_FN(l_cam_project) {
  const char* fn = "iwm.render.Camera:project";
  const DepthCamera& cam = CheckCamera(L, 1, fn);
  const Eigen::Vector3d p = CheckVec3(L, 2, fn, "point");
  IWM_CHECK(p.z() > 0, fn, ": point must be in front of the camera (got z = ", p.z(), ")");
  const Eigen::Vector3d uv = cam.Project(p);
  for (int i = 0; i < 3; ++i) lua_pushnumber(L, uv(i));
  return 3;
}

IWM_LUA_FN(l_cam_width) {
  lua_pushinteger(L, CheckCamera(L, 1, "iwm.render.Camera:width").width());
  return 1;
}
IWM_LUA_FN(l_cam_height) {
  lua_pushinteger(L, CheckCamera(L, 1, "iwm.render.Camera:height").height());
  return 1;
}
IWM_LUA_FN(l_cam_seed) {
  const char* fn = "iwm.render.Camera:seed";
  CheckCamera(L, 1, fn);
  const int64_t s = CheckInteger(L, 2, fn, "seed");
  IWM_CHECK(s >= 0, fn, ": seed must be >= 0 (got ", s, ")");
  lua_getiuservalue(L, 1, 1);
  auto* st = static_cast<NoiseState*>(lua_touserdata(L, -1));
  *st = NoiseState{static_cast<uint64_t>(s), 0};
  return 0;
}

int CameraToString(lua_State* L) {
  auto* box = static_cast<Box<DepthCamera>*>(luaL_testudata(L, 1, kCamera));
  if (!box || !box->ptr) {
    lua_pushstring(L, "Camera (closed)");
  } else {
    const auto& c = box->ptr->config();
    lua_pushfstring(L, "Camera(%s, %dx%d, %s)", c.name.c_str(), c.intrinsics.width,
                    c.intrinsics.height, c.noise.enabled ? "noise" : "exact");
  }
  return 1;
}

// ---------------------------------------------------------------- scene and meshes

constexpr int kDefaultBudget = 3000;  // as scenes/cameras.lua max_triangles_per_mesh


int ObjectIndex(lua_State* L, int idx, const Scene& s, const char* fn) {
  const int64_t i = CheckInteger(L, idx, fn, "object index");
  IWM_CHECK(i >= 1 && i <= s.size(), fn, ": object index out of range (got ", i,
            ", expected 1..", s.size(), ")");
  return static_cast<int>(i - 1);
}

IWM_LUA_FN(l_scene) {
  CheckArgCount(L, 0, 0, "iwm.render.scene");
  PushShared<Scene>(L, std::make_shared<Scene>(), kScene);
  return 1;
}

IWM_LUA_FN(l_scene_add) {
  const char* fn = "iwm.render.Scene:add";
  CheckArgCount(L, 2, 4, fn);
  Scene& s = *CheckShared<Scene>(L, 1, kScene, fn);
  const std::string name = lua_isnoneornil(L, 4) ? "object " + std::to_string(s.size() + 1)
                                                  : CheckString(L, 4, fn, "name");
  auto mesh = CheckMesh(L, 2, fn, kDefaultBudget, name);
  const Pose X = lua_isnoneornil(L, 3) ? Pose() : CheckPose(L, 3, fn);
  lua_pushinteger(L, s.Add(std::move(mesh), X, name) + 1);
  return 1;
}

IWM_LUA_FN(l_scene_set_pose) {
  const char* fn = "iwm.render.Scene:set_pose";
  CheckArgCount(L, 3, 3, fn);
  Scene& s = *CheckShared<Scene>(L, 1, kScene, fn);
  s.SetPose(ObjectIndex(L, 2, s, fn), CheckPose(L, 3, fn));
  return 0;
}

IWM_LUA_FN(l_scene_pose) {
  const char* fn = "iwm.render.Scene:pose";
  const Scene& s = *CheckShared<Scene>(L, 1, kScene, fn);
  PushPose(L, s.pose(ObjectIndex(L, 2, s, fn)));
  return 1;
}

IWM_LUA_FN(l_scene_set_visible) {
  const char* fn = "iwm.render.Scene:set_visible";
  CheckArgCount(L, 3, 3, fn);
  Scene& s = *CheckShared<Scene>(L, 1, kScene, fn);
  s.SetVisible(ObjectIndex(L, 2, s, fn), CheckBoolean(L, 3, fn, "visible"));
  return 0;
}

IWM_LUA_FN(l_scene_size) {
  lua_pushinteger(L, CheckShared<Scene>(L, 1, kScene, "iwm.render.Scene:size")->size());
  return 1;
}

IWM_LUA_FN(l_scene_triangles) {
  lua_pushinteger(L, CheckShared<Scene>(L, 1, kScene, "iwm.render.Scene:triangles")->num_triangles());
  return 1;
}

IWM_LUA_FN(l_scene_name) {
  const char* fn = "iwm.render.Scene:name";
  const Scene& s = *CheckShared<Scene>(L, 1, kScene, fn);
  lua_pushstring(L, s.name(ObjectIndex(L, 2, s, fn)).c_str());
  return 1;
}

IWM_LUA_FN(l_mesh) {
  const char* fn = "iwm.render.mesh";
  CheckArgCount(L, 1, 2, fn);
  Options o(L, 2, fn, true);
  const int budget = static_cast<int>(o.Integer("max_triangles").value_or(kDefaultBudget));
  IWM_CHECK(budget == 0 || budget >= 4, fn, ": max_triangles must be 0 (no limit) or >= 4 (got ",
            budget, ")");
  const std::string name = o.String("name").value_or("");
  o.Finish();
  if (IsType(L, 1, kMesh)) {
    // Re-prepare an existing mesh under a new budget: rebuild it from its arrays.
    const auto& m = *CheckShared<const RenderMesh>(L, 1, kMesh, fn);
    assets::TriMesh t;
    t.name = name.empty() ? m.name() : name;
    t.vertices.resize(m.num_vertices(), 3);
    for (int i = 0; i < m.num_vertices(); ++i)
      for (int j = 0; j < 3; ++j) t.vertices(i, j) = m.vertices()[3 * i + j];
    t.faces.resize(m.num_triangles(), 3);
    for (int f = 0; f < m.num_triangles(); ++f)
      for (int j = 0; j < 3; ++j) t.faces(f, j) = static_cast<int>(m.indices()[3 * f + j]);
    PushMesh(L, RenderMesh::Make(t, budget));
    return 1;
  }
  PushMesh(L, CheckMesh(L, 1, fn, budget, name));
  return 1;
}

IWM_LUA_FN(l_mesh_triangles) {
  lua_pushinteger(L, CheckShared<const RenderMesh>(L, 1, kMesh, "iwm.render.Mesh:triangles")->num_triangles());
  return 1;
}
IWM_LUA_FN(l_mesh_source_triangles) {
  lua_pushinteger(L, CheckShared<const RenderMesh>(L, 1, kMesh, "iwm.render.Mesh:source_triangles")
                         ->source_triangles());
  return 1;
}
IWM_LUA_FN(l_mesh_name) {
  lua_pushstring(L, CheckShared<const RenderMesh>(L, 1, kMesh, "iwm.render.Mesh:name")->name().c_str());
  return 1;
}

int PrimitiveSubdiv(Options& o, int def) {
  return static_cast<int>(o.Integer("subdivisions").value_or(def));
}

IWM_LUA_FN(l_box) {
  const char* fn = "iwm.render.box";
  Options o(L, 1, fn);
  const Eigen::Vector3d size = Vec3(*o.NumberArray("size", true), "iwm.render.box: size");
  const int n = PrimitiveSubdiv(o, 1);
  o.Finish();
  PushMesh(L, RenderMesh::Make(render::MakeBox(size, n), 0));
  return 1;
}

IWM_LUA_FN(l_plane) {
  const char* fn = "iwm.render.plane";
  Options o(L, 1, fn);
  const auto size = *o.NumberArray("size", true);
  IWM_CHECK(size.size() == 2, fn, ": size must be {x, y} (got ", size.size(), " numbers)");
  const int n = PrimitiveSubdiv(o, 1);
  o.Finish();
  PushMesh(L, RenderMesh::Make(render::MakePlane(size[0], size[1], n), 0));
  return 1;
}

IWM_LUA_FN(l_cylinder) {
  const char* fn = "iwm.render.cylinder";
  Options o(L, 1, fn);
  const double r = *o.Number("radius", true), h = *o.Number("height", true);
  const int seg = static_cast<int>(o.Integer("segments").value_or(32));
  o.Finish();
  PushMesh(L, RenderMesh::Make(render::MakeCylinder(r, h, seg), 0));
  return 1;
}

IWM_LUA_FN(l_block_with_hole) {
  const char* fn = "iwm.render.block_with_hole";
  Options o(L, 1, fn);
  const Eigen::Vector3d size = Vec3(*o.NumberArray("size", true), "iwm.render.block_with_hole: size");
  const double r = *o.Number("hole_radius", true), d = *o.Number("hole_depth", true);
  const int seg = static_cast<int>(o.Integer("segments").value_or(48));
  o.Finish();
  PushMesh(L, RenderMesh::Make(render::MakeBlockWithHole(size, r, d, seg), 0));
  return 1;
}

IWM_LUA_FN(l_demo_scene) {
  const char* fn = "iwm.render.demo_scene";
  CheckArgCount(L, 0, 1, fn);
  Options o(L, 1, fn, true);
  render::DemoSceneOptions d;
  if (auto v = o.Integer("detail")) d.detail = static_cast<int>(*v);
  if (auto v = o.Number("plug_gap_m")) d.plug_gap_m = *v;
  o.Finish();
  render::DemoScene s = render::MakeInsertionDemoScene(d);
  PushShared<Scene>(L, std::make_shared<Scene>(std::move(s.scene)), kScene);
  PushPose(L, s.X_WH);
  return 2;
}

IWM_LUA_FN(l_look_at) {
  const char* fn = "iwm.render.look_at";
  CheckArgCount(L, 2, 3, fn);
  const Eigen::Vector3d up = lua_isnoneornil(L, 3) ? Eigen::Vector3d(0, 0, 1) : CheckVec3(L, 3, fn, "up");
  PushPose(L, render::LookAt(CheckVec3(L, 1, fn, "eye"), CheckVec3(L, 2, fn, "target"), up));
  return 1;
}

// ---------------------------------------------------------------- images

IWM_LUA_FN(l_image) {
  const char* fn = "iwm.render.image";
  CheckArgCount(L, 2, 3, fn);
  const int64_t w = CheckInteger(L, 1, fn, "width"), h = CheckInteger(L, 2, fn, "height");
  IWM_CHECK(w >= 1 && w <= 4096 && h >= 1 && h <= 4096, fn,
            ": width and height must be in 1..4096 (got ", w, "x", h, ")");
  DepthImage img(static_cast<int>(w), static_cast<int>(h), 0.0f);
  if (!lua_isnoneornil(L, 3)) {
    const std::vector<double> v = CheckNumberArray(L, 3, fn, "values");
    IWM_CHECK(v.size() == img.size(), fn, ": values has ", v.size(), " numbers (expected ", w,
              "x", h, " = ", img.size(), ")");
    for (size_t i = 0; i < v.size(); ++i) img.data[i] = static_cast<float>(v[i]);
  }
  PushImage(L, std::move(img));
  return 1;
}

IWM_LUA_FN(l_img_width) {
  lua_pushinteger(L, CheckImage(L, 1, "iwm.render.DepthImage:width").width);
  return 1;
}
IWM_LUA_FN(l_img_height) {
  lua_pushinteger(L, CheckImage(L, 1, "iwm.render.DepthImage:height").height);
  return 1;
}
IWM_LUA_FN(l_img_len) {
  lua_pushinteger(L, static_cast<lua_Integer>(CheckImage(L, 1, "#DepthImage").size()));
  return 1;
}
IWM_LUA_FN(l_img_at) {
  const char* fn = "iwm.render.DepthImage:at";
  CheckArgCount(L, 3, 3, fn);
  const DepthImage& img = CheckImage(L, 1, fn);
  const int64_t r = CheckInteger(L, 2, fn, "row"), c = CheckInteger(L, 3, fn, "col");
  IWM_CHECK(r >= 1 && r <= img.height && c >= 1 && c <= img.width, fn, ": pixel (", r, ", ", c,
            ") is outside the ", img.width, "x", img.height, " image (rows 1..", img.height,
            ", cols 1..", img.width, ")");
  lua_pushnumber(L, img.at(static_cast<int>(r - 1), static_cast<int>(c - 1)));
  return 1;
}
IWM_LUA_FN(l_img_stats) {
  const render::DepthStats s = render::ComputeStats(CheckImage(L, 1, "iwm.render.DepthImage:stats"));
  lua_createtable(L, 0, 4);
  lua_pushinteger(L, static_cast<lua_Integer>(s.valid));
  lua_setfield(L, -2, "valid");
  lua_pushnumber(L, s.min);
  lua_setfield(L, -2, "min");
  lua_pushnumber(L, s.max);
  lua_setfield(L, -2, "max");
  lua_pushnumber(L, s.mean);
  lua_setfield(L, -2, "mean");
  return 1;
}
IWM_LUA_FN(l_img_to_table) {
  const DepthImage& img = CheckImage(L, 1, "iwm.render.DepthImage:to_table");
  PushNumberArray(L, img.data.data(), img.data.size());
  return 1;
}
IWM_LUA_FN(l_img_bytes) {
  const DepthImage& img = CheckImage(L, 1, "iwm.render.DepthImage:bytes");
  lua_pushlstring(L, reinterpret_cast<const char*>(img.data.data()), img.data.size() * sizeof(float));
  return 1;
}
int ImageToString(lua_State* L) {
  auto* box = static_cast<Box<DepthImage>*>(luaL_testudata(L, 1, kImage));
  if (!box || !box->ptr) {
    lua_pushstring(L, "DepthImage (closed)");
  } else {
    const render::DepthStats s = render::ComputeStats(*box->ptr);
    lua_pushfstring(L, "DepthImage(%dx%d, %d valid, %f..%f m)", box->ptr->width, box->ptr->height,
                    static_cast<int>(s.valid), s.min, s.max);
  }
  return 1;
}

IWM_LUA_FN(l_save_depth_png) {
  const char* fn = "iwm.render.save_depth_png";
  CheckArgCount(L, 2, 2, fn);
  render::SaveDepthPng16(CheckImage(L, 1, fn), CheckString(L, 2, fn, "path"));
  return 0;
}

IWM_LUA_FN(l_load_depth_png) {
  const char* fn = "iwm.render.load_depth_png";
  CheckArgCount(L, 1, 1, fn);
  PushImage(L, render::LoadDepthPng16(CheckString(L, 1, fn, "path")));
  return 1;
}

// Colour view of an image from options {min=, max=, shade=, camera=, scale=}.
struct ViewOptions {
  double min = 0, max = 0;
  bool shade = false;
  const DepthCamera* camera = nullptr;
  int scale = 1;
};

void ReadView(lua_State* L, Options& o, const char* fn, ViewOptions* v) {
  if (auto x = o.Number("min")) v->min = *x;
  if (auto x = o.Number("max")) v->max = *x;
  if (auto x = o.Boolean("shade")) v->shade = *x;
  if (auto x = o.Integer("scale")) v->scale = static_cast<int>(*x);
  o.PushRaw("camera");
  if (!lua_isnil(L, -1)) v->camera = &*CheckShared<DepthCamera>(L, lua_gettop(L), kCamera, fn);
  lua_pop(L, 1);  // the camera stays alive: the options table holds it
  IWM_CHECK(!v->shade || v->camera, fn, ": shade = true needs camera = (for its intrinsics)");
}

render::Image8 View(const DepthImage& img, const ViewOptions& v) {
  render::Image8 out;
  if (v.shade) {
    const auto& k = v.camera->config().intrinsics;
    IWM_CHECK(k.width == img.width && k.height == img.height, "iwm.render: image is ", img.width,
              "x", img.height, " but the camera is ", k.width, "x", k.height);
    out = render::ShadeDepth(img, k);
  } else {
    out = render::ColorizeDepth(img, v.min, v.max);
  }
  return render::Upscale(out, v.scale);
}

IWM_LUA_FN(l_save_color_png) {
  const char* fn = "iwm.render.save_color_png";
  CheckArgCount(L, 2, 3, fn);
  const DepthImage& img = CheckImage(L, 1, fn);
  const std::string path = CheckString(L, 2, fn, "path");
  Options o(L, 3, fn, true);
  ViewOptions v;
  ReadView(L, o, fn, &v);
  o.Finish();
  render::SavePng(View(img, v), path);
  return 0;
}

IWM_LUA_FN(l_save_grid) {
  const char* fn = "iwm.render.save_grid";
  CheckArgCount(L, 1, 1, fn);
  Options o(L, 1, fn);
  const std::string path = *o.String("path", true);
  const int cols = static_cast<int>(o.Integer("cols").value_or(10));
  const int cell = static_cast<int>(o.Integer("cell").value_or(160));
  const std::string title = o.String("title").value_or("");
  ViewOptions v;
  const bool shade_given = o.Has("shade");
  ReadView(L, o, fn, &v);
  if (!shade_given) v.shade = v.camera != nullptr;  // shaded when a camera is given
  std::vector<render::Image8> images;
  o.PushRaw("images");
  IWM_CHECK(lua_istable(L, -1), fn, ": images must be a list of DepthImage (got ", TypeName(L, -1), ")");
  const int n = static_cast<int>(luaL_len(L, -1));
  for (int i = 1; i <= n; ++i) {
    lua_rawgeti(L, -1, i);
    images.push_back(View(CheckImage(L, lua_gettop(L), fn), v));
    lua_pop(L, 1);
  }
  lua_pop(L, 1);
  std::vector<std::string> labels;
  o.PushRaw("labels");
  if (!lua_isnil(L, -1)) {
    IWM_CHECK(lua_istable(L, -1), fn, ": labels must be a list of strings");
    const int m = static_cast<int>(luaL_len(L, -1));
    for (int i = 1; i <= m; ++i) {
      lua_rawgeti(L, -1, i);
      labels.push_back(luaL_tolstring(L, -1, nullptr));
      lua_pop(L, 2);
    }
  }
  lua_pop(L, 1);
  o.Finish();
  const int cell_h = images.empty() ? cell : cell * images[0].height / std::max(1, images[0].width);
  render::SavePng(render::ComposeGrid(images, labels, cols, cell, std::max(8, cell_h), title), path);
  return 0;
}

// ---------------------------------------------------------------- recorder

struct LuaRecorder {
  std::unique_ptr<render::VideoRecorder> rec;
  ViewOptions depth_view, external_view;
  std::shared_ptr<DepthCamera> camera_keep, external_keep;  // keep shade cameras alive
};

IWM_LUA_FN(l_recorder) {
  const char* fn = "iwm.render.recorder";
  CheckArgCount(L, 1, 1, fn);
  Options o(L, 1, fn);
  auto r = std::make_shared<LuaRecorder>();
  const std::string path = *o.String("path", true);
  const double fps = o.Number("fps").value_or(60.0);
  const int quality = static_cast<int>(o.Integer("quality").value_or(90));
  ReadView(L, o, fn, &r->depth_view);
  if (r->depth_view.scale == 1 && !o.Has("scale")) r->depth_view.scale = 3;
  o.PushRaw("camera");
  if (!lua_isnil(L, -1)) r->camera_keep = CheckShared<DepthCamera>(L, lua_gettop(L), kCamera, fn);
  lua_pop(L, 1);
  o.PushRaw("external_camera");
  if (!lua_isnil(L, -1)) {
    r->external_keep = CheckShared<DepthCamera>(L, lua_gettop(L), kCamera, fn);
    r->external_view.camera = r->external_keep.get();
    r->external_view.shade = true;
  }
  lua_pop(L, 1);
  o.Finish();
  r->depth_view.camera = r->camera_keep.get();
  r->rec = std::make_unique<render::VideoRecorder>(path, fps, quality);
  PushShared<LuaRecorder>(L, r, kRecorder);
  return 1;
}

IWM_LUA_FN(l_rec_add) {
  const char* fn = "iwm.render.Recorder:add";
  CheckArgCount(L, 2, 3, fn);
  LuaRecorder& r = *CheckShared<LuaRecorder>(L, 1, kRecorder, fn);
  render::Image8 frame = View(CheckImage(L, 2, fn), r.depth_view);
  if (!lua_isnoneornil(L, 3)) {
    const DepthImage& ext = CheckImage(L, 3, fn);
    ViewOptions v = r.external_view;
    if (v.shade && (v.camera->width() != ext.width || v.camera->height() != ext.height)) v.shade = false;
    frame = render::HStack(frame, View(ext, v));
  }
  r.rec->Add(frame);
  return 0;
}

IWM_LUA_FN(l_rec_frames) {
  lua_pushinteger(L, CheckShared<LuaRecorder>(L, 1, kRecorder, "iwm.render.Recorder:frames")->rec->frames());
  return 1;
}

IWM_LUA_FN(l_rec_close) {
  auto* box = static_cast<Box<LuaRecorder>*>(luaL_checkudata(L, 1, kRecorder));
  if (!box->ptr) return 0;
  const int n = box->ptr->rec->Close();
  box->ptr.reset();
  lua_pushinteger(L, n);
  return 1;
}

IWM_LUA_FN(l_warm_up) {
  const char* fn = "iwm.render.warm_up";
  CheckArgCount(L, 0, 2, fn);
  const int64_t w = lua_isnoneornil(L, 1) ? 96 : CheckInteger(L, 1, fn, "width");
  const int64_t h = lua_isnoneornil(L, 2) ? w : CheckInteger(L, 2, fn, "height");
  IWM_CHECK(w >= 1 && w <= 4096 && h >= 1 && h <= 4096, fn,
            ": width and height must be in 1..4096 (got ", w, "x", h, ")");
  render::WarmUpContexts(GlobalPool(), static_cast<int>(w), static_cast<int>(h));
  return 0;
}

const luaL_Reg kCameraMethods[] = {
    {"render", l_cam_render},         {"render_from", l_cam_render_from},
    {"intrinsics", l_cam_intrinsics}, {"info", l_cam_info},
    {"project", l_cam_project},       {"width", l_cam_width},
    {"height", l_cam_height},         {"seed", l_cam_seed},
    {nullptr, nullptr}};
const luaL_Reg kSceneMethods[] = {
    {"add", l_scene_add},         {"set_pose", l_scene_set_pose},   {"pose", l_scene_pose},
    {"set_visible", l_scene_set_visible}, {"size", l_scene_size},   {"triangles", l_scene_triangles},
    {"name", l_scene_name},       {nullptr, nullptr}};
const luaL_Reg kSceneMeta[] = {{"__len", l_scene_size}, {nullptr, nullptr}};
const luaL_Reg kMeshMethods[] = {{"triangles", l_mesh_triangles},
                                 {"source_triangles", l_mesh_source_triangles},
                                 {"name", l_mesh_name},
                                 {nullptr, nullptr}};
const luaL_Reg kImageMethods[] = {
    {"width", l_img_width}, {"height", l_img_height},     {"at", l_img_at},
    {"stats", l_img_stats}, {"to_table", l_img_to_table}, {"bytes", l_img_bytes},
    {nullptr, nullptr}};
const luaL_Reg kImageMeta[] = {{"__len", l_img_len}, {nullptr, nullptr}};
const luaL_Reg kRecorderMethods[] = {{"add", l_rec_add}, {"frames", l_rec_frames}, {nullptr, nullptr}};
const luaL_Reg kRecorderMeta[] = {{"__close", l_rec_close}, {nullptr, nullptr}};

const luaL_Reg kRenderFns[] = {
    {"camera", l_camera},
    {"mounts", l_mounts},
    {"scene", l_scene},
    {"mesh", l_mesh},
    {"box", l_box},
    {"plane", l_plane},
    {"cylinder", l_cylinder},
    {"block_with_hole", l_block_with_hole},
    {"look_at", l_look_at},
    {"demo_scene", l_demo_scene},
    {"image", l_image},
    {"save_depth_png", l_save_depth_png},
    {"load_depth_png", l_load_depth_png},
    {"save_color_png", l_save_color_png},
    {"save_grid", l_save_grid},
    {"recorder", l_recorder},
    {"warm_up", l_warm_up},
    {nullptr, nullptr}};

}  // namespace

void OpenRender(lua_State* L, int iwm_table) {
  RegisterType<DepthCamera>(L, {kCamera, "Camera", kCameraMethods, nullptr}, CameraToString);
  RegisterType<Scene>(L, {kScene, "Scene", kSceneMethods, kSceneMeta});
  RegisterType<const RenderMesh>(L, {kMesh, "Mesh", kMeshMethods, nullptr});
  RegisterType<DepthImage>(L, {kImage, "DepthImage", kImageMethods, kImageMeta}, ImageToString);
  RegisterType<LuaRecorder>(L, {kRecorder, "Recorder", kRecorderMethods, kRecorderMeta});
  // The recorder's close() must finish the file and return the frame count.
  luaL_getmetatable(L, kRecorder);
  lua_getfield(L, -1, "__index");
  lua_pushcfunction(L, l_rec_close);
  lua_setfield(L, -2, "close");
  lua_pop(L, 2);
  lua_newtable(L);
  SetFunctions(L, kRenderFns);
  lua_setfield(L, iwm_table, "render");
}

}  // namespace iwm::bind
