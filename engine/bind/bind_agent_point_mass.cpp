// Lua module iwm.agent, part 3: the built-in point-mass test environment. Exports:
// (a batch of point masses on a plane with depth images and a 4-D proprioception, small
// enough to learn in seconds: agent/point_mass_env.h)
//   iwm.agent.point_mass{num_envs=, image_size=, episode_steps=, seed=}
//                                    the built-in point-mass test environment (PointMass)
//   env:observation()                {depth = float32 byte string, prop = n tables}
//   env:step(actions)                {reward=, done=, next_obs=, finished=, succeeded=}:
//                                    next_obs ends each step (the final one where done)
#include <algorithm>
#include <memory>
#include <vector>

#include "agent/point_mass_env.h"
#include "bind/bind_agent_internal.h"
#include "bind/runtime.h"
#include "core/error.h"

namespace iwm::bind::agent_bind {
namespace {

constexpr const char* kEnv = "iwm.agent.PointMass";

const OptionKeys kPointMassKeys{"iwm.agent.point_mass",
                                {"num_envs", "image_size", "episode_steps", "seed"}};
IWM_LUA_FN(l_point_mass) {
  const char* fn = "iwm.agent.point_mass";
  CheckArgCount(L, 0, 1, fn);
  agent::PointMassConfig c;
  Options opt(L, 1, fn, kPointMassKeys, true);
  // Bounded before the env allocates its images (image_size = 100000 ran without end).
  const auto bounded = [&](const char* key, int def, int64_t lo, int64_t hi) {
    const int64_t v = opt.Integer(key).value_or(def);
    IWM_CHECK(v >= lo && v <= hi, fn, ": ", key, " must be in ", lo, "..", hi, " (got ", v, ")");
    return static_cast<int>(v);
  };
  c.num_envs = bounded("num_envs", c.num_envs, 1, 1024);
  c.image_size = bounded("image_size", c.image_size, 1, 512);
  c.episode_steps = bounded("episode_steps", c.episode_steps, 1, 1000000);
  c.seed = uint64_t(opt.Integer("seed").value_or(int64_t(c.seed)));
  opt.Finish();
  PushShared(L, std::make_shared<agent::PointMassEnv>(c), kEnv);
  return 1;
}

void PushEnvObs(lua_State* L, const agent::PointMassEnv& e, const std::vector<float>& depth,
                const std::vector<float>& prop) {
  lua_newtable(L);
  lua_pushlstring(L, reinterpret_cast<const char*>(depth.data()), depth.size() * 4);
  lua_setfield(L, -2, "depth");
  PushRows(L, prop.data(), e.num_envs(), agent::PointMassEnv::kPropDim, false);
  lua_setfield(L, -2, "prop");
}

IWM_LUA_FN(l_env_observation) {
  auto& e = CheckShared<agent::PointMassEnv>(L, 1, kEnv, "env:observation");
  PushEnvObs(L, *e, e->depth(), e->prop());
  return 1;
}

IWM_LUA_FN(l_env_step) {
  CheckArgCount(L, 2, 2, "env:step");
  auto& e = CheckShared<agent::PointMassEnv>(L, 1, kEnv, "env:step");
  std::vector<float> a;
  const int n = ReadRows(L, 2, "env:step", "actions", agent::PointMassEnv::kActionDim, &a);
  IWM_CHECK(n == e->num_envs(), "env:step: actions has ", n, " rows (expected ", e->num_envs(),
            ")");
  e->Step(a.data());
  lua_newtable(L);
  PushNumberArray(L, e->reward().data(), e->reward().size());
  lua_setfield(L, -2, "reward");
  // The observation that ends each step (the final one for envs that were reset).
  std::vector<float> depth = e->depth(), prop = e->prop();
  const int S2 = e->cfg().image_size * e->cfg().image_size;
  lua_newtable(L);
  for (int i = 0; i < n; ++i) {
    lua_pushboolean(L, e->done()[i]);
    lua_rawseti(L, -2, i + 1);
    if (e->done()[i]) {
      std::copy_n(e->final_depth().data() + size_t(i) * S2, S2, depth.data() + size_t(i) * S2);
      constexpr int P = agent::PointMassEnv::kPropDim;
      std::copy_n(e->final_prop().data() + i * P, P, prop.data() + i * P);
    }
  }
  lua_setfield(L, -2, "done");
  PushEnvObs(L, *e, depth, prop);
  lua_setfield(L, -2, "next_obs");
  lua_pushinteger(L, e->finished());
  lua_setfield(L, -2, "finished");
  lua_pushinteger(L, e->succeeded());
  lua_setfield(L, -2, "succeeded");
  return 1;
}

}  // namespace

void OpenPointMass(lua_State* L, int agent_table) {
  static const luaL_Reg env_methods[] = {
      {"observation", l_env_observation}, {"step", l_env_step}, {nullptr, nullptr}};
  RegisterType<agent::PointMassEnv>(L, {kEnv, "PointMass", env_methods, nullptr});
  static const luaL_Reg fns[] = {{"point_mass", l_point_mass}, {nullptr, nullptr}};
  SetFunctions(L, agent_table, fns);
}

}  // namespace iwm::bind::agent_bind
