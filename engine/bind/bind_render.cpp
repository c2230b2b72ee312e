// Lua module iwm.render: depth cameras, scenes of meshes, depth images and their writers.
// Exports:
//   iwm.render.camera{mount=, width=, height=, noise=, near_m=, far_m=, invalid_depth=, seed=,
//                     hfov_deg=, vfov_deg=, max_triangles=, scene_file=}
//                                    a Camera; mount = "default" | "alt" | "external" (names
//                                    from scenes/cameras.lua) or a table {position=, look_at=,
//                                    up=} / {position=, quat_xyzw=}; noise = false | true |
//                                    {param = value} (overrides of the scene file's noise)
//   iwm.render.mounts([scene_file])  sorted list of the mount names in scenes/cameras.lua
//   iwm.render.warm_up([width, height])  creates and warms the GL context of every worker
//   cam:render(scene [, hand_pose])  -> DepthImage seen from the mount on a hand at hand_pose
//                                    (identity if absent; for "external", the world pose).
//                                    cam:render(x, ...) with any other x calls
//                                    x:render_camera(cam, ...) (the sim layer's env hook)
//   cam:render_from(scene, camera_pose)  -> DepthImage from a camera pose in the world
//   cam:intrinsics()                 {width=, height=, fx=, fy=, cx=, cy=, hfov_deg=, vfov_deg=}
//   cam:info()                       {mount=, near_m=, far_m=, invalid_depth=, noise=, mount_pose=}
//   cam:project(p)                   u, v, z of a camera-frame point (pixel units)
//   cam:width(), cam:height()        the image size in pixels
//   cam:seed(n)                      (re)seeds the camera's noise stream
// Poses are {p = {x, y, z}, q = {x, y, z, w}} (q optional), or {x, y, z [, qx, qy, qz, qw]}.
// Other layers' bindings take a camera with CheckShared<render::DepthCamera>(L, i,
// "iwm.render.Camera", fname).
#include <algorithm>
#include <cstring>
#include <string>
#include <vector>

#include "bind/bind_render_internal.h"
#include "bind/modules.h"
#include "bind/runtime.h"
#include "core/error.h"
#include "core/rng.h"
#include "core/thread_pool.h"
#include "render/camera.h"
#include "render/camera_spec.h"

namespace iwm::bind {
namespace render_bind {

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
      IWM_CHECK(qv->size() == 4, fname, ": pose.q must have 4 numbers x, y, z, w (got ", qv->size(),
                ")");
      q = Eigen::Quaterniond((*qv)[3], (*qv)[0], (*qv)[1], (*qv)[2]);
    }
    o.Finish();
  } else {
    const std::vector<double> v = CheckNumberArray(L, idx, fname, "pose");
    IWM_CHECK(v.size() == 3 || v.size() == 7, fname,
              ": pose must have 3 (x, y, z) or 7 (x, y, z, qx, qy, qz, qw) numbers (got ", v.size(),
              ")");
    p = {v[0], v[1], v[2]};
    if (v.size() == 7) q = Eigen::Quaterniond(v[6], v[3], v[4], v[5]);
  }
  IWM_CHECK(q.norm() > 1e-9, fname, ": pose quaternion has zero length");
  return Pose(p, q.normalized());
}

}  // namespace render_bind

namespace {

using namespace render_bind;
using render::DepthCamera;
using render::DepthImage;
using render::Scene;

constexpr uint64_t kNoiseStream = 0x72656e646572ull;  // "render"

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
  IWM_CHECK(lua_istable(L, -1), "iwm.render.camera: '", path, "' must return a table (got ",
            TypeName(L, -1), ")");
  return path;
}

render::NoiseOverrides ReadNoise(lua_State* L, int idx, const std::string& fname) {
  Options o(L, lua_absindex(L, idx), fname.c_str());
  render::NoiseOverrides n;
  n.sigma_abs_m = o.Number("sigma_abs_m");
  n.sigma_rel = o.Number("sigma_rel");
  n.edge_threshold_m = o.Number("edge_threshold_m");
  n.edge_dropout = o.Number("edge_dropout");
  n.grazing_angle_deg = o.Number("grazing_angle_deg");
  n.grazing_dropout = o.Number("grazing_dropout");
  n.random_dropout = o.Number("random_dropout");
  n.quantum_m = o.Number("quantum_m");
  n.enabled = o.Boolean("enabled");
  o.Finish();
  return n;
}

// A mount table {position=, look_at= [, up=]} or {position=, quat_xyzw=}; the caller reads
// any further keys (the external view's intrinsics) before o.Finish().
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

// Reads the scene file's table at idx into a render::CameraFile (render/camera_spec.h has
// the rules that use it).
render::CameraFile ReadSceneFile(lua_State* L, int idx, const std::string& path) {
  render::CameraFile f;
  f.path = path;
  Options o(L, idx, path.c_str());
  o.PushRaw("sensor");
  if (!lua_isnil(L, -1)) {
    Options s(L, lua_gettop(L), (path + ": sensor").c_str());
    s.String("name");
    if (auto v = s.Number("hfov_deg")) f.hfov_deg = *v;
    if (auto v = s.Number("vfov_deg")) f.vfov_deg = *v;
    if (auto v = s.String("fit")) f.fit = *v;
    s.Finish();
  }
  lua_pop(L, 1);
  f.width = static_cast<int>(o.Integer("width").value_or(96));
  f.height = static_cast<int>(o.Integer("height").value_or(96));
  f.near_m = o.Number("near_m");
  f.far_m = o.Number("far_m");
  f.invalid_depth = o.Number("invalid_depth");
  f.max_triangles_per_mesh = o.Integer("max_triangles_per_mesh");
  o.PushRaw("noise");
  if (!lua_isnil(L, -1)) f.noise = ReadNoise(L, -1, path + ": noise");
  lua_pop(L, 1);
  o.PushRaw("mounts");
  if (lua_istable(L, -1)) {
    const int mounts = lua_gettop(L);
    lua_pushnil(L);
    while (lua_next(L, mounts) != 0) {
      if (lua_type(L, -2) == LUA_TSTRING) {
        const std::string name = lua_tostring(L, -2);
        const std::string mn = path + ": mounts." + name;
        IWM_CHECK(lua_istable(L, -1), mn, " must be a table (got ", TypeName(L, -1), ")");
        Options m(L, lua_gettop(L), mn.c_str());
        f.mounts[name] = ReadMount(m, mn);
        m.Finish();
      }
      lua_pop(L, 1);
    }
  }
  lua_pop(L, 1);
  o.PushRaw("external");
  if (lua_istable(L, -1)) {
    const std::string en = path + ": external";
    Options m(L, lua_gettop(L), en.c_str());
    render::ExternalView e;
    e.pose = ReadMount(m, en);
    e.hfov_deg = m.Number("hfov_deg").value_or(e.hfov_deg);
    e.vfov_deg = m.Number("vfov_deg").value_or(e.vfov_deg);
    e.width = static_cast<int>(m.Integer("width").value_or(e.width));
    e.height = static_cast<int>(m.Integer("height").value_or(e.height));
    e.near_m = m.Number("near_m");
    e.far_m = m.Number("far_m");
    m.Finish();
    f.external = e;
  }
  lua_pop(L, 1);
  o.Finish();
  return f;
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

const OptionKeys kCameraKeys{
    "iwm.render.camera",
    {"mount", "width", "height", "noise", "near_m", "far_m", "invalid_depth", "seed", "hfov_deg",
     "vfov_deg", "max_triangles", "scene_file"}};
IWM_LUA_FN(l_camera) {
  const char* fn = "iwm.render.camera";
  CheckArgCount(L, 0, 1, fn);
  Options o(L, 1, fn, kCameraKeys, true);
  const auto scene_file = o.String("scene_file");
  const std::string path = PushSceneFile(L, scene_file);
  const render::CameraFile file = ReadSceneFile(L, lua_gettop(L), path);
  lua_pop(L, 1);  // scene file table
  render::CameraRequest r;
  o.PushRaw("mount");
  if (lua_isstring(L, -1)) {
    r.mount = lua_tostring(L, -1);
  } else if (lua_istable(L, -1)) {
    Options m(L, lua_gettop(L), "iwm.render.camera: mount");
    r.pose = ReadMount(m, "iwm.render.camera: mount");
    m.Finish();
  } else if (!lua_isnil(L, -1)) {
    Fail(fn, ": option 'mount' must be a mount name or a table (got ", TypeName(L, -1), ")");
  }
  lua_pop(L, 1);
  r.width = o.Integer("width");
  r.height = o.Integer("height");
  r.hfov_deg = o.Number("hfov_deg");
  r.vfov_deg = o.Number("vfov_deg");
  r.near_m = o.Number("near_m");
  r.far_m = o.Number("far_m");
  r.invalid_depth = o.Number("invalid_depth");
  r.max_triangles = o.Integer("max_triangles");
  o.PushRaw("noise");
  if (lua_isboolean(L, -1)) {
    r.noise = lua_toboolean(L, -1) ? render::CameraRequest::Noise::kOn
                                   : render::CameraRequest::Noise::kOff;
  } else if (lua_istable(L, -1)) {
    r.noise = render::CameraRequest::Noise::kOverrides;
    r.noise_overrides = ReadNoise(L, -1, "iwm.render.camera: noise");
  } else if (!lua_isnil(L, -1)) {
    Fail(fn, ": option 'noise' must be a boolean or a table of parameters (got ", TypeName(L, -1),
         ")");
  }
  lua_pop(L, 1);
  const int64_t seed = o.Integer("seed").value_or(static_cast<int64_t>(GlobalSeed()));
  IWM_CHECK(seed >= 0, fn, ": seed must be >= 0 (got ", seed, ")");
  o.Finish();
  auto cam = std::make_shared<DepthCamera>(render::ResolveCamera(file, r, fn));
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
    Fail(fn,
         ": argument 2 must be an iwm.render.Scene or an object with a render_camera "
         "method such as a sim env (got ",
         TypeName(L, 2), ")");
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
  const std::pair<const char*, double> kv[] = {{"fx", k.fx},
                                               {"fy", k.fy},
                                               {"cx", k.cx},
                                               {"cy", k.cy},
                                               {"hfov_deg", k.HfovDeg()},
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
  const std::pair<const char*, double> kv[] = {{"sigma_abs_m", c.noise.sigma_abs_m},
                                               {"sigma_rel", c.noise.sigma_rel},
                                               {"edge_threshold_m", c.noise.edge_threshold_m},
                                               {"edge_dropout", c.noise.edge_dropout},
                                               {"grazing_angle_deg", c.noise.grazing_angle_deg},
                                               {"grazing_dropout", c.noise.grazing_dropout},
                                               {"random_dropout", c.noise.random_dropout},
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

const luaL_Reg kCameraMethods[] = {{"render", l_cam_render},
                                   {"render_from", l_cam_render_from},
                                   {"intrinsics", l_cam_intrinsics},
                                   {"info", l_cam_info},
                                   {"project", l_cam_project},
                                   {"width", l_cam_width},
                                   {"height", l_cam_height},
                                   {"seed", l_cam_seed},
                                   {nullptr, nullptr}};

const luaL_Reg kCameraFns[] = {
    {"camera", l_camera}, {"mounts", l_mounts}, {"warm_up", l_warm_up}, {nullptr, nullptr}};

}  // namespace

void OpenRender(lua_State* L, int iwm_table) {
  RegisterType<DepthCamera>(L, {kCamera, "Camera", kCameraMethods, nullptr}, CameraToString);
  lua_newtable(L);
  const int module_idx = lua_gettop(L);
  SetFunctions(L, kCameraFns);
  render_bind::OpenRenderScene(L, module_idx);
  render_bind::OpenRenderImages(L, module_idx);
  lua_setfield(L, iwm_table, "render");
}

}  // namespace iwm::bind
