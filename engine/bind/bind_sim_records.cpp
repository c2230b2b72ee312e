// Pool methods of iwm.sim (bind_sim.cpp registers them with the Pool type). Exports:
//   pool:reset_records()             what each env's last reset drew from: a list of
//                                    {rng=, camera_rng= (with a camera), disp_min=, disp_max=,
//                                    xy_noise=, socket_random=} (streams as state strings,
//                                    the distribution as the env held it; plain values, so a
//                                    checkpoint can keep them as JSON)
//   pool:replay_resets(records)      puts every env back at the start of the episode its
//                                    record began, bit for bit (observations, images, the
//                                    streams after it) -> obs; sets each env's reset
//                                    distribution to its record's
#include <cmath>
#include <string>
#include <vector>

#include "bind/bind_sim_scene.h"
#include "bind/runtime.h"
#include "core/error.h"
#include "core/rng.h"
#include "sim/env_pool.h"

namespace iwm::bind {
namespace {

IWM_LUA_FN(l_pool_reset_records) {
  const auto& p = CheckShared<sim::EnvPool>(L, 1, kPool, "pool:reset_records");
  const auto& recs = p->reset_records();
  lua_createtable(L, static_cast<int>(recs.size()), 0);
  for (size_t i = 0; i < recs.size(); ++i) {
    const auto& r = recs[i];
    lua_createtable(L, 0, 6);
    lua_pushstring(L, r.env_rng.StateString().c_str());
    lua_setfield(L, -2, "rng");
    if (r.has_camera_rng) {
      lua_pushstring(L, r.camera_rng.StateString().c_str());
      lua_setfield(L, -2, "camera_rng");
    }
    // The distribution as the env holds it (< 0: the scene's or the hardest default).
    lua_pushnumber(L, r.spec.disp_min);
    lua_setfield(L, -2, "disp_min");
    lua_pushnumber(L, r.spec.disp_max);
    lua_setfield(L, -2, "disp_max");
    lua_pushnumber(L, r.spec.xy_noise);
    lua_setfield(L, -2, "xy_noise");
    lua_pushboolean(L, r.spec.socket_random);
    lua_setfield(L, -2, "socket_random");
    lua_rawseti(L, -2, static_cast<lua_Integer>(i + 1));
  }
  return 1;
}

IWM_LUA_FN(l_pool_replay_resets) {
  const char* fn = "pool:replay_resets";
  CheckArgCount(L, 2, 2, fn);
  const auto& p = CheckShared<sim::EnvPool>(L, 1, kPool, fn);
  IWM_CHECK(lua_type(L, 2) == LUA_TTABLE, fn,
            ": records must be a table (pool:reset_records()'s "
            "list) (got ",
            TypeName(L, 2), ")");
  std::vector<sim::EnvPool::ResetRecord> recs(lua_rawlen(L, 2));
  for (size_t i = 0; i < recs.size(); ++i) {
    lua_rawgeti(L, 2, static_cast<lua_Integer>(i + 1));
    const int top = lua_gettop(L);
    IWM_CHECK(lua_type(L, top) == LUA_TTABLE, fn, ": record ", i + 1, " must be a table (got ",
              TypeName(L, top), ")");
    // Plain fields of pool:reset_records()'s tables (no OptionKeys: not an options table of
    // the API); a key that is not read here is an error naming the record.
    const std::string what = std::string(fn) + ": record " + std::to_string(i + 1);
    Options o(L, top, what.c_str());
    auto& r = recs[i];
    r.env_rng = Rng::FromStateString(*o.String("rng", true));
    if (auto c = o.String("camera_rng")) {
      r.camera_rng = Rng::FromStateString(*c);
      r.has_camera_rng = true;
    }
    r.spec.disp_min = *o.Number("disp_min", true);
    r.spec.disp_max = *o.Number("disp_max", true);
    r.spec.xy_noise = *o.Number("xy_noise", true);
    r.spec.socket_random = *o.Boolean("socket_random", true);
    o.Finish();
    IWM_CHECK(std::isfinite(r.spec.disp_min) && std::isfinite(r.spec.disp_max) &&
                  std::isfinite(r.spec.xy_noise),
              fn, ": record ", i + 1, ": values must be finite");
    lua_settop(L, top - 1);
  }
  p->ReplayResets(recs);
  PushNumberArray(L, p->obs().data(), p->obs().size());
  return 1;
}

}  // namespace

int PoolResetRecords(lua_State* L) { return l_pool_reset_records(L); }
int PoolReplayResets(lua_State* L) { return l_pool_replay_resets(L); }

}  // namespace iwm::bind
