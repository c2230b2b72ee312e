// Lua module iwm.sim, what is simulated: the scene and the assemblies. Exports:
// (the scene holds every number of the insertion scene, from AutoMate's defaults, a scene
// file or a table; the schema below names each value once; assemblies are analytic or built
// from iwm.assets)
//   iwm.sim.scene([file | table] [, overrides])  a Scene: AutoMate's defaults, overridden by a
//                                    scene file (a Lua chunk returning a table, see
//                                    scenes/automate.lua) or table, then by overrides
//   scene:get()                      the full scene as a nested table (every value)
//   iwm.sim.round_peg{hole_radius=, clearance=, hole_depth=, socket_height=, plug_length=,
//                     point_pitch=, grasp_depth=, id=}   an analytic round-peg Assembly
//                                    (exact SDFs)
//   iwm.sim.assembly(assets_assembly [, {points=, edge_spacing=}])  the simulator's view of an
//                                    iwm.assets Assembly (plug samples, SDFs, mass, grasp)
//   assembly:info()                  {id=, points=, disassembly_dist=, plug_mass=, plug_width=}
#include "bind/bind_sim_scene.h"

#include <filesystem>
#include <string>
#include <vector>

#include "bind/runtime.h"
#include "core/error.h"
#include "sim/analytic_shapes.h"
#ifdef IWM_HAVE_ASSETS
#include "assets/assembly.h"
#include "sim/asset_adapter.h"
#endif

namespace iwm::bind {
namespace {

using sim::SceneConfig;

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
      {"timing",
       {F{"control_dt", F::kNum, &c.control_dt}, F{"episode_steps", F::kInt, &c.episode_steps}}},
      {"integrator",
       {F{"kind", F::kStr, &c.integrator}, F{"accuracy", F::kNum, &c.accuracy},
        F{"max_step", F::kNum, &c.max_step}, F{"restart", F::kBool, &c.integrator_restart},
        F{"max_steps_per_control", F::kInt, &c.max_steps_per_control},
        F{"step_limit_diverges", F::kBool, &c.step_limit_diverges}}},
      {"robot",
       {F{"urdf", F::kStr, &c.urdf}, F{"ee_link", F::kStr, &c.ee_link},
        F{"hand_link", F::kStr, &c.hand_link}, F{"q_reset", F::kVec7, c.q_reset.data()},
        F{"joint_stop_stiffness", F::kNum, &c.joint_stop_stiffness},
        F{"joint_stop_dissipation", F::kNum, &c.joint_stop_dissipation}}},
      {"controller",
       {F{"kp", F::kVec6, c.kp.data()}, F{"kd", F::kVec6, c.kd.data()},
        F{"torque_limit", F::kNum, &c.torque_limit},
        F{"use_effort_limits", F::kBool, &c.use_effort_limits},
        F{"null_space", F::kBool, &c.null_space}, F{"kp_null", F::kNum, &c.kp_null},
        F{"kd_null", F::kNum, &c.kd_null}, F{"q_null", F::kVec7, c.q_null.data()},
        F{"plug_weight_feedforward", F::kBool, &c.plug_weight_feedforward}}},
      {"actions",
       {F{"pos_scale", F::kNum, &c.pos_action_scale},
        F{"rot_scale", F::kNum, &c.rot_action_scale}}},
      {"table", {F{"z", F::kNum, &c.table_z}}},
      {"socket",
       {F{"x", F::kNum, &c.socket_x}, F{"y", F::kNum, &c.socket_y},
        F{"xy_range", F::kNum, &c.socket_xy_range}, F{"z_offset", F::kNum, &c.socket_z_offset},
        F{"yaw_range", F::kNum, &c.socket_yaw_range}}},
      {"reset",
       {F{"plug_xy_noise", F::kNum, &c.plug_xy_noise},
        F{"extra_height", F::kNum, &c.reset_extra_height},
        F{"settle_steps", F::kInt, &c.settle_steps}, F{"ik_damping", F::kNum, &c.ik_damping},
        F{"ik_iterations", F::kInt, &c.ik_iterations}}},
      {"plug",
       {F{"density", F::kNum, &c.plug_density},
        F{"linear_damping", F::kNum, &c.plug_linear_damping},
        F{"angular_damping", F::kNum, &c.plug_angular_damping}}},
      {"grasp",
       {F{"enabled", F::kBool, &c.grasp}, F{"stiffness", F::kVec6, c.bushing_stiffness.data()},
        F{"damping", F::kVec6, c.bushing_damping.data()}}},
      {"contact",
       {F{"stiffness", F::kNum, &c.contact_stiffness},
        F{"dissipation", F::kNum, &c.contact_dissipation},
        F{"socket_friction", F::kNum, &c.socket_friction},
        F{"table_friction", F::kNum, &c.table_friction},
        F{"friction_v_eps", F::kNum, &c.friction_v_eps}}},
      {"noise",
       {F{"socket_pos", F::kNum, &c.obs_pos_noise}, F{"socket_rot", F::kNum, &c.obs_rot_noise}}},
      {"observation",
       {F{"rotation", F::kStr, &c.obs_rotation},
        F{"socket_filter", F::kStr, &c.obs_socket_filter}}},
      {"success",
       {F{"keypoint_scale", F::kNum, &c.keypoint_scale},
        F{"keypoint_thresh", F::kNum, &c.success_keypoint_thresh},
        F{"height_fraction", F::kNum, &c.success_height_fraction}}},
      {"engage",
       {F{"keypoint_thresh", F::kNum, &c.engage_keypoint_thresh},
        F{"height_fraction", F::kNum, &c.engage_height_fraction}}},
      {"imitation",
       {F{"window", F::kInt, &c.imitation_window}, F{"gamma", F::kNum, &c.soft_dtw_gamma}}},
      {"divergence",
       {F{"max_speed", F::kNum, &c.max_speed}, F{"max_penetration", F::kNum, &c.max_penetration}}},
      {"demos",
       {F{"kp", F::kVec6, c.demo_kp.data()}, F{"kd", F::kVec6, c.demo_kd.data()},
        F{"lift_factor", F::kNum, &c.demo_lift_factor}, F{"lift_time", F::kNum, &c.demo_lift_time},
        F{"random_pos", F::kNum, &c.demo_random_pos}, F{"random_rot", F::kNum, &c.demo_random_rot},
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
        case Field::kNum:
          lua_pushnumber(L, *static_cast<double*>(f.ptr));
          break;
        case Field::kInt:
          lua_pushinteger(L, *static_cast<int*>(f.ptr));
          break;
        case Field::kBool:
          lua_pushboolean(L, *static_cast<bool*>(f.ptr));
          break;
        case Field::kStr:
          lua_pushstring(L, static_cast<std::string*>(f.ptr)->c_str());
          break;
        case Field::kVec6:
          PushNumberArray(L, static_cast<double*>(f.ptr), 6);
          break;
        case Field::kVec7:
          PushNumberArray(L, static_cast<double*>(f.ptr), 7);
          break;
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

}  // namespace

std::shared_ptr<SceneBox> DefaultScene(lua_State*) {
  auto box = std::make_shared<SceneBox>();
  box->cfg = std::make_shared<SceneConfig>();
  box->cfg->urdf = ResolvePath(box->cfg->urdf);
  box->robot = std::make_shared<const sim::RobotSpec>(sim::LoadUrdf(box->cfg->urdf));
  return box;
}

namespace {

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

const OptionKeys kRoundPegKeys{"iwm.sim.round_peg",
                               {"hole_radius", "clearance", "hole_depth", "socket_height",
                                "plug_length", "point_pitch", "grasp_depth", "id"}};
IWM_LUA_FN(l_round_peg) {
  Options o(L, 1, kRoundPegKeys, true);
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

}  // namespace

std::shared_ptr<const sim::ContactAssembly> CheckAssembly(lua_State* L, int idx,
                                                          const char* fname) {
  if (IsType(L, idx, kAssembly))
    return CheckShared<const sim::ContactAssembly>(L, idx, kAssembly, fname);
#ifdef IWM_HAVE_ASSETS
  if (IsType(L, idx, kAssetsAssembly)) {
    const auto& a = CheckShared<assets::Assembly>(L, idx, kAssetsAssembly, fname);
    return sim::FromAssetsAssembly(*a, sim::AdapterOptions{});  // builds SDFs if missing
  }
#endif
  Fail(fname, ": expected an iwm.sim Assembly or an iwm.assets Assembly (got ", TypeName(L, idx),
       ")");
}

namespace {

#ifdef IWM_HAVE_ASSETS
const OptionKeys kAssemblyKeys{"iwm.sim.assembly", {"points", "edge_spacing"}};
IWM_LUA_FN(l_assembly) {
  CheckArgCount(L, 1, 2, "iwm.sim.assembly");
  const auto& a = CheckShared<assets::Assembly>(L, 1, kAssetsAssembly, "iwm.sim.assembly");
  Options o(L, 2, kAssemblyKeys, true);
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

}  // namespace

void OpenSimScene(lua_State* L, int sim_table) {
  static const luaL_Reg scene_methods[] = {{"get", l_scene_get}, {nullptr, nullptr}};
  static const luaL_Reg asm_methods[] = {{"info", l_assembly_info}, {nullptr, nullptr}};
  RegisterType<SceneBox>(L, {kScene, "sim.Scene", scene_methods, nullptr});
  RegisterType<const sim::ContactAssembly>(L, {kAssembly, "sim.Assembly", asm_methods, nullptr},
                                           l_assembly_tostring);
  static const luaL_Reg fns[] = {{"scene", l_scene},
                                 {"round_peg", l_round_peg},
#ifdef IWM_HAVE_ASSETS
                                 {"assembly", l_assembly},
#endif
                                 {nullptr, nullptr}};
  SetFunctions(L, sim_table, fns);
}

}  // namespace iwm::bind
