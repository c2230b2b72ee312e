// Lua module iwm.sim: environments, their pool and cameras. Exports:
// (the scene and the assemblies: bind_sim_scene.cpp; demonstrations: bind_sim_demos.cpp)
//   iwm.sim.pool{assemblies=, scene=, seed=, demos=}   a Pool of #assemblies envs (demos: a
//                                    Demos or a list of them, one per env)
//   pool:size()                      number of envs
//   pool:reset()                     resets every env -> obs (flat, size*24)
//   (pool:reset_records and pool:replay_resets: bind_sim_records.cpp)
//   pool:step(actions)               actions: flat size*6 or {{6}, ...} in [-1, 1]
//                                    -> obs (flat size*24), terms (table of per-env arrays:
//                                    sdf_dist, max_penetration, imitation, keypoint_dist,
//                                    height, step_limit_steps, success, success_any, engaged,
//                                    done, time_limit, diverged, reason: iwm.sim.terms)
//   pool:step_targets(targets)       absolute fingertip targets, flat size*7 (p, quat xyzw)
//   pool:obs()                       the last observations (flat size*24)
//   pool:final_obs([envs])           each env's observation at its last episode end (before
//                                    the auto-reset; zeros after a divergence), flat; envs:
//                                    a list of 1-based indices (default all)
//   pool:divergences()               per-env count of diverged (reset) episodes
//   pool:timings()                   {physics_s=, render_s=}: seconds spent stepping and
//                                    rendering, summed over envs (worker-thread time)
//   pool:env(i)                      the Env i (1-based)
//   pool:set_camera(cam)             renders every env's wrist depth image (an
//                                    iwm.render.Camera) at each reset and step; nil removes it
//   pool:depth()                     all depth images: an iwm.Array {size, h*w}, metres
//   pool:depth_image(i)              env i's last depth image (an iwm.render.DepthImage)
//   pool:final_depth([envs])         the depth images at each env's last episode end: an
//                                    iwm.Array {#envs, h*w} (invalid depth after a divergence)
//   env:set_reset{disp_min=, disp_max=, xy_noise=, socket_random=}  reset distribution
//   env:reset_spec()                 the current reset distribution (table)
//   env:set_seed(seed [, stream])    restarts the env's random streams (resets, observation
//                                    noise, camera noise) at Rng(seed, stream): an episode
//                                    seeded by its own indices is the same whichever pool
//                                    runs it
//   env:state()                      true poses and counters: {fingertip=, plug=, socket=,
//                                    goal_plug=, goal_fingertip=, hand= (each {p={3}, q={4}}),
//                                    q={7}, step=, height=, disassembly_dist=, initial_disp=,
//                                    assembly=}
//   env:set_demos(demos)             demonstrations for this env's imitation term
//   env:render_camera(cam)           -> DepthImage of this env now (cam:render(env) calls it)
//   env:render_external(cam)         -> DepthImage from cam's mount read as a pose in the
//                                    socket frame (the "external" view: a fixed camera that
//                                    follows the socket, for videos)
//   iwm.sim.obs_dim, iwm.sim.action_dim   24 and 6
//   iwm.sim.terms                    the per-step terms of pool:step, declared once in
//                                    sim/step_terms.h: a list of {name=, kind= "number" or
//                                    "flag", doc=} (besides them: reason)
#include <cmath>
#include <cstring>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <utility>

#include "bind/bind_sim_scene.h"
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

constexpr const char* kEnv = "iwm.sim.Env";
#ifdef IWM_HAVE_RENDER
constexpr const char* kCamera = "iwm.render.Camera";  // bind_render.cpp's types
constexpr const char* kDepthImage = "iwm.render.DepthImage";
#endif

// An env view does not own its pool: pool:close() ends it too (a named error after, not a
// pool kept alive behind the user's back). The view's Lua user value holds the pool's
// userdata, so the garbage collector keeps an open pool while a view of it lives.
struct EnvRef {
  std::weak_ptr<sim::EnvPool> pool;
  int index;
};

// ---- pool ----
const OptionKeys kPoolKeys{"iwm.sim.pool", {"assemblies", "scene", "seed", "demos"}};
IWM_LUA_FN(l_pool) {
  Options o(L, 1, kPoolKeys);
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
      demos.assign(assemblies.size(),
                   CheckShared<const sim::DemoSet>(L, -1, kDemos, "iwm.sim.pool"));
    } else {
      IWM_CHECK(lua_type(L, -1) == LUA_TTABLE && luaL_len(L, -1) == n,
                "iwm.sim.pool: 'demos' must ", "be a Demos or a list of ", n, " of them");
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
  lua_createtable(L, 0, sim::kNumStepTerms + sim::kNumStepFlags + 1);
  for (int k = 0; k < sim::kNumStepTerms; ++k) {
    PushNumberArray(L, t.values[k].data(), n);
    lua_setfield(L, -2, sim::kStepTerms[k].name);
  }
  for (int k = 0; k < sim::kNumStepFlags; ++k) {
    lua_createtable(L, static_cast<int>(n), 0);
    for (size_t i = 0; i < n; ++i) {
      lua_pushboolean(L, t.flags[k][i]);
      lua_rawseti(L, -2, static_cast<lua_Integer>(i + 1));
    }
    lua_setfield(L, -2, sim::kStepFlags[k].name);
  }
  const std::vector<uint8_t>& done = t.flags[sim::kDoneFlag];
  lua_createtable(L, static_cast<int>(n), 0);
  for (size_t i = 0; i < n; ++i) {
    lua_pushstring(L, done[i] ? p.reasons()[i].c_str() : "");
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
  IWM_CHECK(rows == n, fname, ": ", what, " must have one row per env (got ", rows, ", expected ",
            n, ")");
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

IWM_LUA_FN(l_pool_timings) {
  const auto t = CheckPool(L, "pool:timings")->timings();
  lua_createtable(L, 0, 2);
  lua_pushnumber(L, t.physics_s);
  lua_setfield(L, -2, "physics_s");
  lua_pushnumber(L, t.render_s);
  lua_setfield(L, -2, "render_s");
  return 1;
}

IWM_LUA_FN(l_pool_env) {
  const auto& p = CheckPool(L, "pool:env");
  const int64_t i = CheckInteger(L, 2, "pool:env", "index");
  IWM_CHECK(i >= 1 && i <= p->size(), "pool:env: index out of range (got ", i, ", expected 1..",
            p->size(), ")");
  PushShared(L, std::make_shared<EnvRef>(EnvRef{p, static_cast<int>(i - 1)}), kEnv);
  lua_pushvalue(L, 1);
  lua_setiuservalue(L, -2, 1);
  return 1;
}

// The env at stack index 1 with its (open) pool.
std::pair<std::shared_ptr<sim::EnvPool>, int> CheckEnvInPool(lua_State* L, const char* fname) {
  const auto& e = CheckShared<EnvRef>(L, 1, kEnv, fname);
  std::shared_ptr<sim::EnvPool> pool = e->pool.lock();
  IWM_CHECK(pool != nullptr, fname,
            ": the pool of this env was closed (pool:close(); expected "
            "an env of an open pool)");
  return {std::move(pool), e->index};
}

sim::InsertionEnv& CheckEnv(lua_State* L, const char* fname) {
  const auto [pool, index] = CheckEnvInPool(L, fname);
  return pool->env(index);  // the env lives while its pool's userdata does
}

const OptionKeys kSetResetKeys{"env:set_reset",
                               {"disp_min", "disp_max", "xy_noise", "socket_random"}};
IWM_LUA_FN(l_env_set_reset) {
  sim::InsertionEnv& env = CheckEnv(L, "env:set_reset");
  Options o(L, 2, kSetResetKeys);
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

IWM_LUA_FN(l_env_set_seed) {
  const char* fn = "env:set_seed";
  CheckArgCount(L, 2, 3, fn);
  const auto [pool, index] = CheckEnvInPool(L, fn);
  const int64_t seed = CheckInteger(L, 2, fn, "seed");
  const int64_t stream = lua_isnoneornil(L, 3) ? 0 : CheckInteger(L, 3, fn, "stream");
  IWM_CHECK(seed >= 0 && stream >= 0, fn, ": seed and stream must be >= 0 (got ", seed, ", ",
            stream, ")");
  pool->SeedEnv(index, static_cast<uint64_t>(seed), static_cast<uint64_t>(stream));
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
  IWM_CHECK(p->camera() != nullptr,
            "pool:final_depth: no camera (call pool:set_camera(cam) first)");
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
  IWM_CHECK(p->camera() != nullptr,
            "pool:depth_image: no camera (call pool:set_camera(cam) first)");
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

IWM_LUA_FN(l_env_render_external) {
  sim::InsertionEnv& env = CheckEnv(L, "env:render_external");
  const auto& cam = CheckShared<render::DepthCamera>(L, 2, kCamera, "env:render_external");
  auto img = std::make_shared<render::DepthImage>(cam->width(), cam->height(),
                                                  cam->config().invalid_depth);
  sim::RenderEnvExternal(*cam, env, img->data.data());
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
  static const luaL_Reg pool_methods[] = {{"size", l_pool_size},
                                          {"reset", l_pool_reset},
                                          {"reset_records", PoolResetRecords},
                                          {"replay_resets", PoolReplayResets},
                                          {"step", l_pool_step},
                                          {"step_targets", l_pool_step_targets},
                                          {"obs", l_pool_obs},
                                          {"final_obs", l_pool_final_obs},
                                          {"divergences", l_pool_divergences},
                                          {"env", l_pool_env},
                                          {"timings", l_pool_timings},
#ifdef IWM_HAVE_RENDER
                                          {"set_camera", l_pool_set_camera},
                                          {"depth", l_pool_depth},
                                          {"depth_image", l_pool_depth_image},
                                          {"final_depth", l_pool_final_depth},
#endif
                                          {nullptr, nullptr}};
  static const luaL_Reg env_methods[] = {{"set_reset", l_env_set_reset},
                                         {"reset_spec", l_env_reset_spec},
                                         {"set_seed", l_env_set_seed},
                                         {"state", l_env_state},
                                         {"set_demos", l_env_set_demos},
#ifdef IWM_HAVE_RENDER
                                         {"render_camera", l_env_render_camera},
                                         {"render_external", l_env_render_external},
#endif
                                         {nullptr, nullptr}};
  RegisterType<sim::EnvPool>(L, {kPool, "sim.Pool", pool_methods, nullptr});
  RegisterType<EnvRef>(L, {kEnv, "sim.Env", env_methods, nullptr});
  static const luaL_Reg fns[] = {{"pool", l_pool}, {nullptr, nullptr}};
  lua_newtable(L);
  SetFunctions(L, fns);
  OpenSimScene(L, lua_gettop(L));
  OpenSimDemos(L, lua_gettop(L));
  lua_pushinteger(L, sim::kObsDim);
  lua_setfield(L, -2, "obs_dim");
  lua_pushinteger(L, sim::kActionDim);
  lua_setfield(L, -2, "action_dim");
  // The per-step terms pool:step returns (sim/step_terms.h), in their table's order.
  lua_createtable(L, sim::kNumStepTerms + sim::kNumStepFlags, 0);
  int k = 0;
  auto add = [&](const char* name, const char* kind, const char* doc) {
    lua_createtable(L, 0, 3);
    lua_pushstring(L, name);
    lua_setfield(L, -2, "name");
    lua_pushstring(L, kind);
    lua_setfield(L, -2, "kind");
    lua_pushstring(L, doc);
    lua_setfield(L, -2, "doc");
    lua_rawseti(L, -2, ++k);
  };
  for (const auto& t : sim::kStepTerms) add(t.name, "number", t.doc);
  for (const auto& f : sim::kStepFlags) add(f.name, "flag", f.doc);
  lua_setfield(L, -2, "terms");
  lua_setfield(L, iwm_table, "sim");
}

}  // namespace iwm::bind
