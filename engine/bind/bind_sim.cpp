// Lua module iwm.sim: the insertion scene, environments and their pool. Exports:
//   iwm.sim.scene([file | table] [, overrides])  a Scene: AutoMate's defaults, overridden by a
//                                    scene file (a Lua chunk returning a table, see
//                                    scenes/automate.lua) or table, then by overrides
//   scene:get()                      the full scene as a nested table (every value)
//   iwm.sim.round_peg{hole_radius=, clearance=, hole_depth=, socket_height=, plug_length=,
//                     point_pitch=, id=}   an analytic round-peg Assembly (exact SDFs)
//   iwm.sim.assembly(assets_assembly [, {points=, edge_spacing=}])  the simulator's view of an
//                                    iwm.assets Assembly (plug samples, SDFs, mass, grasp)
//   iwm.sim.pool{assemblies=, scene=, seed=, demos=}   a Pool of #assemblies envs (demos: a
//                                    Demos or a list of them, one per env)
//   pool:size()                      number of envs
//   pool:reset()                     resets every env -> obs (flat, size*24)
//   pool:step(actions)               actions: flat size*6 or {{6}, ...} in [-1, 1]
//                                    -> obs (flat size*24), terms (table of per-env arrays:
//                                    sdf_dist, max_penetration, imitation, keypoint_dist,
//                                    height, success, success_any, engaged, done, time_limit,
//                                    diverged, reason)
//   pool:step_targets(targets)       absolute fingertip targets, flat size*7 (p, quat xyzw)
//   pool:obs()                       the last observations (flat size*24)
//   pool:final_obs([envs])           each env's observation at its last episode end (before
//                                    the auto-reset; zeros after a divergence), flat; envs:
//                                    a list of 1-based indices (default all)
//   pool:divergences()               per-env count of diverged (reset) episodes
//   pool:env(i)                      the Env i (1-based)
//   pool:set_camera(cam)             renders every env's wrist depth image (an
//                                    iwm.render.Camera) at each reset and step; nil removes it
//   pool:depth()                     all depth images: an iwm.Array {size, h*w}, metres
//   pool:depth_image(i)              env i's last depth image (an iwm.render.DepthImage)
//   pool:final_depth([envs])         the depth images at each env's last episode end: an
//                                    iwm.Array {#envs, h*w} (invalid depth after a divergence)
//   env:set_reset{disp_min=, disp_max=, xy_noise=, socket_random=}  reset distribution
//   env:reset_spec()                 the current reset distribution (table)
//   env:state()                      true poses and counters: {fingertip=, plug=, socket=,
//                                    goal_plug=, goal_fingertip=, hand= (each {p={3}, q={4}}),
//                                    q={7}, step=, height=, disassembly_dist=, terms=}
//   env:set_demos(demos)             demonstrations for this env's imitation term
//   env:render_camera(cam)           -> DepthImage of this env now (cam:render(env) calls it)
//   iwm.sim.generate_demos(assembly, n [, {seed=, scene=, max_attempts=, progress=}])
//                                    -> Demos (AutoMate disassembly paths, reversed)
//   iwm.sim.load_demos(path)         -> Demos
//   demos:save(path)                 writes safetensors (disassembly order)
//   demos:count(), demos:length(), demos:attempts(), demos:path(i) -> flat T*3
//   iwm.sim.obs_dim, iwm.sim.action_dim   24 and 6
#include <cmath>
#include <cstring>
#include <filesystem>
#include <functional>
#include <map>

#include "bind/modules.h"
#include "bind/runtime.h"
#include "core/error.h"
#include "core/rng.h"
#include "sim/analytic_shapes.h"
#include "sim/demo_generator.h"
#include "sim/env_pool.h"
#ifdef IWM_HAVE_RENDER
#include "render/camera.h"
#include "render/image_io.h"
#endif
#ifdef IWM_HAVE_ASSETS
#include "assets/assembly.h"
#include "sim/asset_adapter.h"
#endif

namespace iwm::bind {
namespace {

using sim::SceneConfig;

constexpr const char* kScene = "iwm.sim.Scene";
constexpr const char* kAssembly = "iwm.sim.Assembly";
constexpr const char* kPool = "iwm.sim.Pool";
constexpr const char* kEnv = "iwm.sim.Env";
constexpr const char* kDemos = "iwm.sim.Demos";
#ifdef IWM_HAVE_RENDER
constexpr const char* kCamera = "iwm.render.Camera";      // bind_render.cpp's types
constexpr const char* kDepthImage = "iwm.render.DepthImage";
#endif
#ifdef IWM_HAVE_ASSETS
constexpr const char* kAssetsAssembly = "iwm.assets.Assembly";
#endif

struct SceneBox {
  std::shared_ptr<SceneConfig> cfg;
  std::shared_ptr<const sim::RobotSpec> robot;  // loaded once per scene
};

struct EnvRef {
  std::shared_ptr<sim::EnvPool> pool;
  int index;
};

// ---- the scene schema: one place that names every scene value ----
struct Field {
  const char* key;
  enum Kind { kNum, kInt, kBool, kStr, kVec6, kVec7 } kind;
  void* ptr;
};
struct Section {
  const char* name;
  std::vector<Field> fields;
};

std::vector<Section> Schema(SceneConfig& c) {
  using F = Field;
  return {
      {"timing", {F{"control_dt", F::kNum, &c.control_dt}, F{"episode_steps", F::kInt, &c.episode_steps}}},
      {"integrator", {F{"kind", F::kStr, &c.integrator}, F{"accuracy", F::kNum, &c.accuracy},
                      F{"max_step", F::kNum, &c.max_step},
                      F{"restart", F::kBool, &c.integrator_restart}}},
      {"robot", {F{"urdf", F::kStr, &c.urdf}, F{"ee_link", F::kStr, &c.ee_link},
                 F{"hand_link", F::kStr, &c.hand_link}, F{"q_reset", F::kVec7, c.q_reset.data()},
                 F{"joint_stop_stiffness", F::kNum, &c.joint_stop_stiffness},
                 F{"joint_stop_dissipation", F::kNum, &c.joint_stop_dissipation}}},
      {"controller", {F{"kp", F::kVec6, c.kp.data()}, F{"kd", F::kVec6, c.kd.data()},
                      F{"torque_limit", F::kNum, &c.torque_limit},
                      F{"use_effort_limits", F::kBool, &c.use_effort_limits},
                      F{"null_space", F::kBool, &c.null_space}, F{"kp_null", F::kNum, &c.kp_null},
                      F{"kd_null", F::kNum, &c.kd_null}, F{"q_null", F::kVec7, c.q_null.data()},
                      F{"plug_weight_feedforward", F::kBool, &c.plug_weight_feedforward}}},
      {"actions", {F{"pos_scale", F::kNum, &c.pos_action_scale},
                   F{"rot_scale", F::kNum, &c.rot_action_scale}}},
      {"table", {F{"z", F::kNum, &c.table_z}}},
      {"socket", {F{"x", F::kNum, &c.socket_x}, F{"y", F::kNum, &c.socket_y},
                  F{"xy_range", F::kNum, &c.socket_xy_range}, F{"z_offset", F::kNum, &c.socket_z_offset},
                  F{"yaw_range", F::kNum, &c.socket_yaw_range}}},
      {"reset", {F{"plug_xy_noise", F::kNum, &c.plug_xy_noise},
                 F{"extra_height", F::kNum, &c.reset_extra_height},
                 F{"settle_steps", F::kInt, &c.settle_steps}, F{"ik_damping", F::kNum, &c.ik_damping},
                 F{"ik_iterations", F::kInt, &c.ik_iterations}}},
      {"plug", {F{"density", F::kNum, &c.plug_density},
                F{"linear_damping", F::kNum, &c.plug_linear_damping},
                F{"angular_damping", F::kNum, &c.plug_angular_damping}}},
      {"grasp", {F{"enabled", F::kBool, &c.grasp}, F{"stiffness", F::kVec6, c.bushing_stiffness.data()},
                 F{"damping", F::kVec6, c.bushing_damping.data()}}},
      {"contact", {F{"stiffness", F::kNum, &c.contact_stiffness},
                   F{"dissipation", F::kNum, &c.contact_dissipation},
                   F{"socket_friction", F::kNum, &c.socket_friction},
                   F{"table_friction", F::kNum, &c.table_friction},
                   F{"friction_v_eps", F::kNum, &c.friction_v_eps}}},
      {"noise", {F{"socket_pos", F::kNum, &c.obs_pos_noise}, F{"socket_rot", F::kNum, &c.obs_rot_noise}}},
      {"success", {F{"keypoint_scale", F::kNum, &c.keypoint_scale},
                   F{"keypoint_thresh", F::kNum, &c.success_keypoint_thresh},
                   F{"height_fraction", F::kNum, &c.success_height_fraction}}},
      {"engage", {F{"keypoint_thresh", F::kNum, &c.engage_keypoint_thresh},
                  F{"height_fraction", F::kNum, &c.engage_height_fraction}}},
      {"imitation", {F{"window", F::kInt, &c.imitation_window}, F{"gamma", F::kNum, &c.soft_dtw_gamma}}},
      {"divergence", {F{"max_speed", F::kNum, &c.max_speed},
                      F{"max_penetration", F::kNum, &c.max_penetration}}},
      {"demos", {F{"kp", F::kVec6, c.demo_kp.data()}, F{"kd", F::kVec6, c.demo_kd.data()},
                 F{"lift_factor", F::kNum, &c.demo_lift_factor},
                 F{"lift_time", F::kNum, &c.demo_lift_time},
                 F{"random_pos", F::kNum, &c.demo_random_pos},
                 F{"random_rot", F::kNum, &c.demo_random_rot},
                 F{"random_time", F::kNum, &c.demo_random_time}}},
  };
}

void ReadScene(lua_State* L, int idx, SceneConfig& c, const std::string& where) {
  const std::string top = "iwm.sim.scene: " + where;
  Options o(L, idx, top.c_str());
  if (auto v = o.String("name")) c.name = *v;
  for (Section& s : Schema(c)) {
    o.PushRaw(s.name);
    if (lua_isnil(L, -1)) {
      lua_pop(L, 1);
      continue;
    }
    const std::string fname = top + " section '" + s.name + "'";
    Options so(L, -1, fname.c_str());
    for (Field& f : s.fields) {
      switch (f.kind) {
        case Field::kNum:
          if (auto v = so.Number(f.key)) *static_cast<double*>(f.ptr) = *v;
          break;
        case Field::kInt:
          if (auto v = so.Integer(f.key)) *static_cast<int*>(f.ptr) = static_cast<int>(*v);
          break;
        case Field::kBool:
          if (auto v = so.Boolean(f.key)) *static_cast<bool*>(f.ptr) = *v;
          break;
        case Field::kStr:
          if (auto v = so.String(f.key)) *static_cast<std::string*>(f.ptr) = *v;
          break;
        case Field::kVec6:
        case Field::kVec7: {
          const size_t n = f.kind == Field::kVec6 ? 6 : 7;
          if (auto v = so.NumberArray(f.key)) {
            IWM_CHECK(v->size() == n, fname, ": '", f.key, "' must have ", n, " numbers (got ",
                      v->size(), ")");
            std::memcpy(f.ptr, v->data(), n * sizeof(double));
          }
          break;
        }
      }
    }
    so.Finish();
    lua_pop(L, 1);
  }
  o.Finish();
}

void PushScene(lua_State* L, SceneConfig c) {
  lua_newtable(L);
  lua_pushstring(L, c.name.c_str());
  lua_setfield(L, -2, "name");
  for (const Section& s : Schema(c)) {
    lua_newtable(L);
    for (const Field& f : s.fields) {
      switch (f.kind) {
        case Field::kNum: lua_pushnumber(L, *static_cast<double*>(f.ptr)); break;
        case Field::kInt: lua_pushinteger(L, *static_cast<int*>(f.ptr)); break;
        case Field::kBool: lua_pushboolean(L, *static_cast<bool*>(f.ptr)); break;
        case Field::kStr: lua_pushstring(L, static_cast<std::string*>(f.ptr)->c_str()); break;
        case Field::kVec6: PushNumberArray(L, static_cast<double*>(f.ptr), 6); break;
        case Field::kVec7: PushNumberArray(L, static_cast<double*>(f.ptr), 7); break;
      }
      lua_setfield(L, -2, f.key);
    }
    lua_setfield(L, -2, s.name);
  }
}

std::string ResolvePath(const std::string& p) {
  namespace fs = std::filesystem;
  if (p.empty() || fs::path(p).is_absolute() || fs::exists(p)) return p;
  const fs::path in_tree = fs::path(IWM_SOURCE_DIR_SIM) / p;
  return fs::exists(in_tree) ? in_tree.string() : p;
}

std::shared_ptr<SceneBox> MakeScene(lua_State* L, int first) {
  auto box = std::make_shared<SceneBox>();
  box->cfg = std::make_shared<SceneConfig>();
  for (int i = first; i <= first + 1; ++i) {
    const int t = lua_type(L, i);
    if (t == LUA_TNONE || t == LUA_TNIL) continue;
    if (t == LUA_TSTRING) {
      IWM_CHECK(i == first, "iwm.sim.scene: overrides must be a table (got string)");
      const std::string path = ResolvePath(lua_tostring(L, i));
      if (luaL_loadfile(L, path.c_str()) != LUA_OK) {
        std::string msg = lua_tostring(L, -1);
        lua_pop(L, 1);
        Fail("iwm.sim.scene: cannot load scene file '", path, "' (", msg, ")");
      }
      lua_call(L, 0, 1);
      IWM_CHECK(lua_type(L, -1) == LUA_TTABLE, "iwm.sim.scene: scene file '", path,
                "' must return a table (got ", TypeName(L, -1), ")");
      ReadScene(L, lua_gettop(L), *box->cfg, "'" + path + "'");
      lua_pop(L, 1);
    } else if (t == LUA_TTABLE) {
      ReadScene(L, i, *box->cfg, i == first ? "table" : "overrides");
    } else {
      Fail("iwm.sim.scene: argument ", i - first + 1, " must be a file name or a table (got ",
           TypeName(L, i), ")");
    }
  }
  box->cfg->Validate();
  box->cfg->urdf = ResolvePath(box->cfg->urdf);
  box->robot = std::make_shared<const sim::RobotSpec>(sim::LoadUrdf(box->cfg->urdf));
  return box;
}

std::shared_ptr<SceneBox> DefaultScene(lua_State*) {
  auto box = std::make_shared<SceneBox>();
  box->cfg = std::make_shared<SceneConfig>();
  box->cfg->urdf = ResolvePath(box->cfg->urdf);
  box->robot = std::make_shared<const sim::RobotSpec>(sim::LoadUrdf(box->cfg->urdf));
  return box;
}

IWM_LUA_FN(l_scene) {
  CheckArgCount(L, 0, 2, "iwm.sim.scene");
  PushShared(L, MakeScene(L, 1), kScene);
  return 1;
}

IWM_LUA_FN(l_scene_get) {
  const auto& s = CheckShared<SceneBox>(L, 1, kScene, "scene:get");
  PushScene(L, *s->cfg);
  return 1;
}

IWM_LUA_FN(l_round_peg) {
  Options o(L, 1, "iwm.sim.round_peg", true);
  sim::RoundPegSpec s;
  if (auto v = o.Number("hole_radius")) s.hole_radius = *v;
  if (auto v = o.Number("clearance")) s.clearance = *v;
  if (auto v = o.Number("hole_depth")) s.hole_depth = *v;
  if (auto v = o.Number("socket_height")) s.socket_height = *v;
  if (auto v = o.Number("plug_length")) s.plug_length = *v;
  if (auto v = o.Number("point_pitch")) s.point_pitch = *v;
  if (auto v = o.Number("grasp_depth")) s.grasp_depth = *v;
  std::string id = o.String("id").value_or("round_peg");
  o.Finish();
  std::shared_ptr<const sim::ContactAssembly> a = sim::MakeAnalyticRoundPeg(s, id);
  PushShared(L, a, kAssembly);
  return 1;
}

std::shared_ptr<const sim::ContactAssembly> CheckAssembly(lua_State* L, int idx,
                                                          const char* fname) {
  if (IsType(L, idx, kAssembly)) return CheckShared<const sim::ContactAssembly>(L, idx, kAssembly, fname);
#ifdef IWM_HAVE_ASSETS
  if (IsType(L, idx, kAssetsAssembly)) {
    const auto& a = CheckShared<assets::Assembly>(L, idx, kAssetsAssembly, fname);
    return sim::FromAssetsAssembly(*a, sim::AdapterOptions{});  // builds SDFs if missing
  }
#endif
  Fail(fname, ": expected an iwm.sim Assembly or an iwm.assets Assembly (got ", TypeName(L, idx),
       ")");
}

#ifdef IWM_HAVE_ASSETS
IWM_LUA_FN(l_assembly) {
  CheckArgCount(L, 1, 2, "iwm.sim.assembly");
  const auto& a = CheckShared<assets::Assembly>(L, 1, kAssetsAssembly, "iwm.sim.assembly");
  Options o(L, 2, "iwm.sim.assembly", true);
  sim::AdapterOptions opt;
  if (auto v = o.Integer("points")) opt.surface_points = static_cast<int>(*v);
  if (auto v = o.Number("edge_spacing")) opt.edge_spacing = *v;
  o.Finish();
  std::shared_ptr<const sim::ContactAssembly> s = sim::FromAssetsAssembly(*a, opt);
  PushShared(L, s, kAssembly);
  return 1;
}
#endif

IWM_LUA_FN(l_assembly_tostring) {
  const auto& a = CheckShared<const sim::ContactAssembly>(L, 1, kAssembly, "tostring");
  lua_pushfstring(L, "sim.Assembly %s (%d points, disassembly %f mm)", a->id.c_str(),
                  static_cast<int>(a->plug_points.rows()), a->disassembly_dist * 1e3);
  return 1;
}

IWM_LUA_FN(l_assembly_info) {
  const auto& a = CheckShared<const sim::ContactAssembly>(L, 1, kAssembly, "assembly:info");
  lua_newtable(L);
  lua_pushstring(L, a->id.c_str());
  lua_setfield(L, -2, "id");
  lua_pushinteger(L, a->plug_points.rows());
  lua_setfield(L, -2, "points");
  lua_pushnumber(L, a->disassembly_dist);
  lua_setfield(L, -2, "disassembly_dist");
  lua_pushnumber(L, a->plug_mass);
  lua_setfield(L, -2, "plug_mass");
  lua_pushnumber(L, a->plug_width);
  lua_setfield(L, -2, "plug_width");
  return 1;
}

// ---- demos ----
IWM_LUA_FN(l_generate_demos) {
  CheckArgCount(L, 2, 3, "iwm.sim.generate_demos");
  auto a = CheckAssembly(L, 1, "iwm.sim.generate_demos");
  const int64_t n = CheckInteger(L, 2, "iwm.sim.generate_demos", "n");
  IWM_CHECK(n >= 1 && n <= 100000, "iwm.sim.generate_demos: n must be in 1..100000 (got ", n, ")");
  Options o(L, 3, "iwm.sim.generate_demos", true);
  sim::DemoOptions d;
  d.count = static_cast<int>(n);
  d.seed = static_cast<uint64_t>(o.Integer("seed").value_or(static_cast<int64_t>(GlobalSeed())));
  d.max_attempts = static_cast<int>(o.Integer("max_attempts").value_or(0));
  d.progress = o.Boolean("progress").value_or(true);
  o.PushRaw("scene");
  std::shared_ptr<SceneBox> scene =
      lua_isnil(L, -1) ? DefaultScene(L) : CheckShared<SceneBox>(L, -1, kScene, "iwm.sim.generate_demos");
  lua_pop(L, 1);
  o.Finish();
  std::shared_ptr<const sim::DemoSet> demos = sim::GenerateDemos(scene->cfg, scene->robot, a, d);
  PushShared(L, demos, kDemos);
  return 1;
}

IWM_LUA_FN(l_load_demos) {
  CheckArgCount(L, 1, 1, "iwm.sim.load_demos");
  std::shared_ptr<const sim::DemoSet> d = sim::LoadDemos(CheckString(L, 1, "iwm.sim.load_demos", "path"));
  PushShared(L, d, kDemos);
  return 1;
}

IWM_LUA_FN(l_demos_save) {
  const auto& d = CheckShared<const sim::DemoSet>(L, 1, kDemos, "demos:save");
  sim::SaveDemos(*d, CheckString(L, 2, "demos:save", "path"));
  return 0;
}

IWM_LUA_FN(l_demos_count) {
  lua_pushinteger(L, CheckShared<const sim::DemoSet>(L, 1, kDemos, "demos:count")->paths.size());
  return 1;
}

IWM_LUA_FN(l_demos_length) {
  lua_pushinteger(L, CheckShared<const sim::DemoSet>(L, 1, kDemos, "demos:length")->length);
  return 1;
}

IWM_LUA_FN(l_demos_attempts) {
  lua_pushinteger(L, CheckShared<const sim::DemoSet>(L, 1, kDemos, "demos:attempts")->attempts);
  return 1;
}

IWM_LUA_FN(l_demos_path) {
  const auto& d = CheckShared<const sim::DemoSet>(L, 1, kDemos, "demos:path");
  const int64_t i = CheckInteger(L, 2, "demos:path", "index");
  IWM_CHECK(i >= 1 && i <= static_cast<int64_t>(d->paths.size()), "demos:path: index out of range (got ",
            i, ", expected 1..", d->paths.size(), ")");
  const auto& p = d->paths[i - 1];
  PushNumberArray(L, p.data(), static_cast<size_t>(p.size()));
  return 1;
}

// ---- pool ----
IWM_LUA_FN(l_pool) {
  Options o(L, 1, "iwm.sim.pool");
  std::vector<std::shared_ptr<const sim::ContactAssembly>> assemblies;
  o.PushRaw("assemblies");
  IWM_CHECK(lua_type(L, -1) == LUA_TTABLE, "iwm.sim.pool: option 'assemblies' must be a list of ",
            "assemblies (got ", TypeName(L, -1), ")");
  const int list = lua_gettop(L);
  const lua_Integer n = luaL_len(L, list);
  IWM_CHECK(n >= 1 && n <= 4096, "iwm.sim.pool: 'assemblies' must hold 1..4096 assemblies (got ", n,
            ")");
  // One conversion per distinct assets Assembly (they share SDFs and samples).
  std::map<const void*, std::shared_ptr<const sim::ContactAssembly>> seen;
  for (lua_Integer i = 1; i <= n; ++i) {
    lua_rawgeti(L, list, i);
    const void* key = lua_touserdata(L, -1);
    auto it = seen.find(key);
    if (it == seen.end() || key == nullptr) {
      auto a = CheckAssembly(L, -1, "iwm.sim.pool: assemblies");
      it = seen.emplace(key, a).first;
    }
    assemblies.push_back(it->second);
    lua_pop(L, 1);
  }
  lua_pop(L, 1);
  o.PushRaw("scene");
  std::shared_ptr<SceneBox> scene =
      lua_isnil(L, -1) ? DefaultScene(L) : CheckShared<SceneBox>(L, -1, kScene, "iwm.sim.pool");
  lua_pop(L, 1);
  const int64_t seed = o.Integer("seed").value_or(static_cast<int64_t>(GlobalSeed()));
  IWM_CHECK(seed >= 0, "iwm.sim.pool: seed must be >= 0 (got ", seed, ")");
  o.PushRaw("demos");
  std::vector<std::shared_ptr<const sim::DemoSet>> demos;
  if (!lua_isnil(L, -1)) {
    if (IsType(L, -1, kDemos)) {
      demos.assign(assemblies.size(), CheckShared<const sim::DemoSet>(L, -1, kDemos, "iwm.sim.pool"));
    } else {
      IWM_CHECK(lua_type(L, -1) == LUA_TTABLE && luaL_len(L, -1) == n, "iwm.sim.pool: 'demos' must ",
                "be a Demos or a list of ", n, " of them");
      for (lua_Integer i = 1; i <= n; ++i) {
        lua_rawgeti(L, -1, i);
        demos.push_back(CheckShared<const sim::DemoSet>(L, -1, kDemos, "iwm.sim.pool: demos"));
        lua_pop(L, 1);
      }
    }
  }
  lua_pop(L, 1);
  o.Finish();
  auto pool = std::make_shared<sim::EnvPool>(scene->cfg, scene->robot, assemblies,
                                             static_cast<uint64_t>(seed));
  for (size_t i = 0; i < demos.size(); ++i) pool->env(static_cast<int>(i)).SetDemos(demos[i]);
  PushShared(L, pool, kPool);
  return 1;
}

const std::shared_ptr<sim::EnvPool>& CheckPool(lua_State* L, const char* fname) {
  return CheckShared<sim::EnvPool>(L, 1, kPool, fname);
}

void PushTerms(lua_State* L, const sim::EnvPool& p) {
  const sim::BatchTerms& t = p.terms();
  const size_t n = static_cast<size_t>(p.size());
  lua_createtable(L, 0, 12);
  auto put = [&](const char* k, const std::vector<double>& v) {
    PushNumberArray(L, v.data(), n);
    lua_setfield(L, -2, k);
  };
  auto put_b = [&](const char* k, const std::vector<uint8_t>& v) {
    lua_createtable(L, static_cast<int>(n), 0);
    for (size_t i = 0; i < n; ++i) {
      lua_pushboolean(L, v[i]);
      lua_rawseti(L, -2, static_cast<lua_Integer>(i + 1));
    }
    lua_setfield(L, -2, k);
  };
  put("sdf_dist", t.sdf_dist);
  put("max_penetration", t.max_penetration);
  put("imitation", t.imitation);
  put("keypoint_dist", t.keypoint_dist);
  put("height", t.height);
  put_b("success", t.success);
  put_b("success_any", t.success_any);
  put_b("engaged", t.engaged);
  put_b("done", t.done);
  put_b("time_limit", t.time_limit);
  put_b("diverged", t.diverged);
  lua_createtable(L, static_cast<int>(n), 0);
  for (size_t i = 0; i < n; ++i) {
    lua_pushstring(L, t.done[i] ? p.reasons()[i].c_str() : "");
    lua_rawseti(L, -2, static_cast<lua_Integer>(i + 1));
  }
  lua_setfield(L, -2, "reason");
}

IWM_LUA_FN(l_pool_size) {
  lua_pushinteger(L, CheckPool(L, "pool:size")->size());
  return 1;
}

IWM_LUA_FN(l_pool_reset) {
  const auto& p = CheckPool(L, "pool:reset");
  p->Reset();
  PushNumberArray(L, p->obs().data(), p->obs().size());
  return 1;
}

// Reads a flat list of numbers or a list of per-env lists (each of width w).
std::vector<double> ReadBatch(lua_State* L, int idx, int n, int w, const char* fname,
                              const char* what) {
  IWM_CHECK(lua_type(L, idx) == LUA_TTABLE, fname, ": ", what, " must be a table (got ",
            TypeName(L, idx), ")");
  lua_rawgeti(L, idx, 1);
  const bool nested = lua_type(L, -1) == LUA_TTABLE;
  lua_pop(L, 1);
  if (!nested) {
    std::vector<double> v = CheckNumberArray(L, idx, fname, what, true);
    IWM_CHECK(v.size() == static_cast<size_t>(n) * w, fname, ": ", what, " must have ", n * w,
              " values (", n, " envs x ", w, ") (got ", v.size(), ")");
    return v;
  }
  const lua_Integer rows = luaL_len(L, idx);
  IWM_CHECK(rows == n, fname, ": ", what, " must have one row per env (got ", rows, ", expected ", n,
            ")");
  std::vector<double> v;
  v.reserve(static_cast<size_t>(n) * w);
  for (int i = 1; i <= n; ++i) {
    lua_rawgeti(L, idx, i);
    std::vector<double> row = CheckNumberArray(L, -1, fname, what, true);
    lua_pop(L, 1);
    IWM_CHECK(row.size() == static_cast<size_t>(w), fname, ": ", what, " of env ", i, " must have ",
              w, " values (got ", row.size(), ")");
    v.insert(v.end(), row.begin(), row.end());
  }
  return v;
}

IWM_LUA_FN(l_pool_step) {
  CheckArgCount(L, 2, 2, "pool:step");
  const auto& p = CheckPool(L, "pool:step");
  const std::vector<double> a = ReadBatch(L, 2, p->size(), sim::kActionDim, "pool:step", "actions");
  p->Step(a.data(), a.size());
  PushNumberArray(L, p->obs().data(), p->obs().size());
  PushTerms(L, *p);
  return 2;
}

IWM_LUA_FN(l_pool_step_targets) {
  CheckArgCount(L, 2, 2, "pool:step_targets");
  const auto& p = CheckPool(L, "pool:step_targets");
  const std::vector<double> t = ReadBatch(L, 2, p->size(), 7, "pool:step_targets", "targets");
  p->StepTargets(t.data(), t.size());
  PushNumberArray(L, p->obs().data(), p->obs().size());
  PushTerms(L, *p);
  return 2;
}

IWM_LUA_FN(l_pool_obs) {
  const auto& p = CheckPool(L, "pool:obs");
  PushNumberArray(L, p->obs().data(), p->obs().size());
  return 1;
}

// Optional env list at idx (1-based indices) -> 0-based; nil: every env.
std::vector<int> ReadEnvList(lua_State* L, int idx, int size, const char* fn) {
  std::vector<int> out;
  if (lua_isnoneornil(L, idx)) {
    for (int i = 0; i < size; ++i) out.push_back(i);
    return out;
  }
  const std::vector<double> v = CheckNumberArray(L, idx, fn, "envs");
  for (double x : v) {
    IWM_CHECK(x == std::floor(x) && x >= 1 && x <= size, fn, ": env index out of range (got ", x,
              ", expected an integer in 1..", size, ")");
    out.push_back(static_cast<int>(x) - 1);
  }
  return out;
}

IWM_LUA_FN(l_pool_final_obs) {
  CheckArgCount(L, 1, 2, "pool:final_obs");
  const auto& p = CheckPool(L, "pool:final_obs");
  const std::vector<int> envs = ReadEnvList(L, 2, p->size(), "pool:final_obs");
  std::vector<double> rows;
  rows.reserve(envs.size() * sim::kObsDim);
  for (int i : envs)
    rows.insert(rows.end(), p->final_obs().begin() + size_t(i) * sim::kObsDim,
                p->final_obs().begin() + size_t(i + 1) * sim::kObsDim);
  PushNumberArray(L, rows.data(), rows.size());
  return 1;
}

IWM_LUA_FN(l_pool_divergences) {
  const auto& p = CheckPool(L, "pool:divergences");
  lua_createtable(L, p->size(), 0);
  for (int i = 0; i < p->size(); ++i) {
    lua_pushinteger(L, p->divergences()[i]);
    lua_rawseti(L, -2, i + 1);
  }
  return 1;
}

IWM_LUA_FN(l_pool_env) {
  const auto& p = CheckPool(L, "pool:env");
  const int64_t i = CheckInteger(L, 2, "pool:env", "index");
  IWM_CHECK(i >= 1 && i <= p->size(), "pool:env: index out of range (got ", i, ", expected 1..",
            p->size(), ")");
  PushShared(L, std::make_shared<EnvRef>(EnvRef{p, static_cast<int>(i - 1)}), kEnv);
  return 1;
}

sim::InsertionEnv& CheckEnv(lua_State* L, const char* fname) {
  const auto& e = CheckShared<EnvRef>(L, 1, kEnv, fname);
  return e->pool->env(e->index);
}

IWM_LUA_FN(l_env_set_reset) {
  sim::InsertionEnv& env = CheckEnv(L, "env:set_reset");
  Options o(L, 2, "env:set_reset");
  sim::ResetSpec r = env.reset_spec();
  if (auto v = o.Number("disp_min")) r.disp_min = *v;
  if (auto v = o.Number("disp_max")) r.disp_max = *v;
  if (auto v = o.Number("xy_noise")) r.xy_noise = *v;
  if (auto v = o.Boolean("socket_random")) r.socket_random = *v;
  o.Finish();
  IWM_CHECK(std::isfinite(r.disp_min) && std::isfinite(r.disp_max) && std::isfinite(r.xy_noise),
            "env:set_reset: values must be finite");
  env.SetReset(r);
  return 0;
}

IWM_LUA_FN(l_env_reset_spec) {
  sim::InsertionEnv& env = CheckEnv(L, "env:reset_spec");
  const sim::ResetSpec& r = env.reset_spec();
  const double hardest = env.assembly().disassembly_dist + env.config().reset_extra_height;
  const double dmax = r.disp_max < 0 ? hardest : r.disp_max;
  lua_newtable(L);
  lua_pushnumber(L, r.disp_min < 0 ? dmax : r.disp_min);
  lua_setfield(L, -2, "disp_min");
  lua_pushnumber(L, dmax);
  lua_setfield(L, -2, "disp_max");
  lua_pushnumber(L, r.xy_noise < 0 ? env.config().plug_xy_noise : r.xy_noise);
  lua_setfield(L, -2, "xy_noise");
  lua_pushboolean(L, r.socket_random);
  lua_setfield(L, -2, "socket_random");
  lua_pushnumber(L, hardest);
  lua_setfield(L, -2, "hardest");
  return 1;
}

// Sets field `name` of the table on top of the stack to the pose, quaternion with w >= 0.
void PushPose(lua_State* L, const Pose& X, const char* name) {
  Pose c = X;
  c.q = X.q.normalized();
  if (c.q.w() < 0) c.q.coeffs() = -c.q.coeffs();
  bind::PushPose(L, c);
  lua_setfield(L, -2, name);
}

IWM_LUA_FN(l_env_state) {
  sim::InsertionEnv& env = CheckEnv(L, "env:state");
  const sim::TruePoses t = env.Poses();
  lua_newtable(L);
  PushPose(L, t.fingertip, "fingertip");
  PushPose(L, t.plug, "plug");
  PushPose(L, t.socket, "socket");
  PushPose(L, t.goal_plug, "goal_plug");
  PushPose(L, t.goal_fingertip, "goal_fingertip");
  PushPose(L, t.hand, "hand");
  const Eigen::Matrix<double, 7, 1> q = env.ArmQ();
  PushNumberArray(L, q.data(), 7);
  lua_setfield(L, -2, "q");
  lua_pushinteger(L, env.step_count());
  lua_setfield(L, -2, "step");
  lua_pushnumber(L, env.terms().height);
  lua_setfield(L, -2, "height");
  lua_pushnumber(L, env.assembly().disassembly_dist);
  lua_setfield(L, -2, "disassembly_dist");
  lua_pushnumber(L, env.initial_displacement());
  lua_setfield(L, -2, "initial_disp");
  lua_pushstring(L, env.assembly().id.c_str());
  lua_setfield(L, -2, "assembly");
  return 1;
}

IWM_LUA_FN(l_env_set_demos) {
  sim::InsertionEnv& env = CheckEnv(L, "env:set_demos");
  env.SetDemos(CheckShared<const sim::DemoSet>(L, 2, kDemos, "env:set_demos"));
  return 0;
}

#ifdef IWM_HAVE_RENDER
IWM_LUA_FN(l_pool_set_camera) {
  const auto& p = CheckPool(L, "pool:set_camera");
  if (lua_isnoneornil(L, 2)) {
    p->SetCamera(nullptr);
    return 0;
  }
  p->SetCamera(CheckShared<render::DepthCamera>(L, 2, kCamera, "pool:set_camera"));
  return 0;
}

IWM_LUA_FN(l_pool_depth) {
  const auto& p = CheckPool(L, "pool:depth");
  IWM_CHECK(p->camera() != nullptr, "pool:depth: no camera (call pool:set_camera(cam) first)");
  const auto& d = p->camera()->depth();
  auto arr = std::make_shared<FloatArray>();
  arr->shape = {p->size(), static_cast<int64_t>(d.size()) / std::max<int64_t>(p->size(), 1)};
  arr->data.assign(d.begin(), d.end());
  PushArray(L, std::move(arr));
  return 1;
}

IWM_LUA_FN(l_pool_final_depth) {
  CheckArgCount(L, 1, 2, "pool:final_depth");
  const auto& p = CheckPool(L, "pool:final_depth");
  IWM_CHECK(p->camera() != nullptr, "pool:final_depth: no camera (call pool:set_camera(cam) first)");
  const std::vector<int> envs = ReadEnvList(L, 2, p->size(), "pool:final_depth");
  const auto& d = p->camera()->final_depth();
  const size_t px = d.size() / std::max<size_t>(p->size(), 1);
  auto arr = std::make_shared<FloatArray>();
  arr->shape = {static_cast<int64_t>(envs.size()), static_cast<int64_t>(px)};
  arr->data.resize(envs.size() * px);
  for (size_t k = 0; k < envs.size(); ++k)
    std::copy_n(d.data() + size_t(envs[k]) * px, px, arr->data.data() + k * px);
  PushArray(L, std::move(arr));
  return 1;
}

IWM_LUA_FN(l_pool_depth_image) {
  const auto& p = CheckPool(L, "pool:depth_image");
  IWM_CHECK(p->camera() != nullptr, "pool:depth_image: no camera (call pool:set_camera(cam) first)");
  const int64_t i = CheckInteger(L, 2, "pool:depth_image", "index");
  IWM_CHECK(i >= 1 && i <= p->size(), "pool:depth_image: index out of range (got ", i,
            ", expected 1..", p->size(), ")");
  const sim::PoolCamera& c = *p->camera();
  auto img = std::make_shared<render::DepthImage>(c.width(), c.height(),
                                                  c.camera().config().invalid_depth);
  const size_t n = static_cast<size_t>(c.width()) * c.height();
  std::copy_n(c.depth().data() + (i - 1) * n, n, img->data.data());
  PushShared(L, img, kDepthImage);
  return 1;
}

IWM_LUA_FN(l_env_render_camera) {
  sim::InsertionEnv& env = CheckEnv(L, "env:render_camera");
  const auto& cam = CheckShared<render::DepthCamera>(L, 2, kCamera, "env:render_camera");
  auto img = std::make_shared<render::DepthImage>(cam->width(), cam->height(),
                                                  cam->config().invalid_depth);
  sim::RenderEnvView(*cam, env, img->data.data(), nullptr);
  PushShared(L, img, kDepthImage);
  return 1;
}
#endif

}  // namespace

void OpenSim(lua_State* L, int iwm_table) {
  static const luaL_Reg scene_methods[] = {{"get", l_scene_get}, {nullptr, nullptr}};
  static const luaL_Reg asm_methods[] = {{"info", l_assembly_info}, {nullptr, nullptr}};
  static const luaL_Reg demo_methods[] = {{"save", l_demos_save},         {"count", l_demos_count},
                                          {"length", l_demos_length},     {"attempts", l_demos_attempts},
                                          {"path", l_demos_path},         {nullptr, nullptr}};
  static const luaL_Reg pool_methods[] = {
      {"size", l_pool_size},   {"reset", l_pool_reset},         {"step", l_pool_step},
      {"step_targets", l_pool_step_targets}, {"obs", l_pool_obs}, {"final_obs", l_pool_final_obs},
      {"divergences", l_pool_divergences},   {"env", l_pool_env},
#ifdef IWM_HAVE_RENDER
      {"set_camera", l_pool_set_camera},     {"depth", l_pool_depth},
      {"depth_image", l_pool_depth_image},   {"final_depth", l_pool_final_depth},
#endif
      {nullptr, nullptr}};
  static const luaL_Reg env_methods[] = {{"set_reset", l_env_set_reset},
                                         {"reset_spec", l_env_reset_spec},
                                         {"state", l_env_state},
                                         {"set_demos", l_env_set_demos},
#ifdef IWM_HAVE_RENDER
                                         {"render_camera", l_env_render_camera},
#endif
                                         {nullptr, nullptr}};
  RegisterType<SceneBox>(L, {kScene, "sim.Scene", scene_methods, nullptr});
  RegisterType<const sim::ContactAssembly>(L, {kAssembly, "sim.Assembly", asm_methods, nullptr},
                                           l_assembly_tostring);
  RegisterType<const sim::DemoSet>(L, {kDemos, "sim.Demos", demo_methods, nullptr});
  RegisterType<sim::EnvPool>(L, {kPool, "sim.Pool", pool_methods, nullptr});
  RegisterType<EnvRef>(L, {kEnv, "sim.Env", env_methods, nullptr});
  static const luaL_Reg fns[] = {{"scene", l_scene},
                                 {"round_peg", l_round_peg},
#ifdef IWM_HAVE_ASSETS
                                 {"assembly", l_assembly},
#endif
                                 {"pool", l_pool},
                                 {"generate_demos", l_generate_demos},
                                 {"load_demos", l_load_demos},
                                 {nullptr, nullptr}};
  lua_newtable(L);
  SetFunctions(L, fns);
  lua_pushinteger(L, sim::kObsDim);
  lua_setfield(L, -2, "obs_dim");
  lua_pushinteger(L, sim::kActionDim);
  lua_setfield(L, -2, "action_dim");
  lua_setfield(L, iwm_table, "sim");
}

}  // namespace iwm::bind
