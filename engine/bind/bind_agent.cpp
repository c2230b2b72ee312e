// Lua module iwm.agent: the TD-MPC2 agent. Exports:
// (the point-mass test env: bind_agent_point_mass.cpp)
//   iwm.agent.new{preset=, action_dim=, prop_dim=, use_depth=, ...}  an Agent; every key of
//                                    AgentConfig (docs/agent.md) may be given, unknown keys fail
//   iwm.agent.load(dir)              an Agent restored from a checkpoint directory (full state)
//   iwm.agent.config([preset])       the default configuration table (preset "1M", "5M" or "cpu")
//   agent:act(obs [, {eval=, first=, planner=}])  actions for n observations (the agent's
//                                    planner, MPPI by default; random in seed steps); first
//                                    flags envs starting an unobserved episode; planner =
//                                    function(model, z, info) plans this call in Lua (seed
//                                    steps too): model is agent.model, z the latents,
//                                    info = {eval=, t0=}; it returns the actions
//   agent:observe{obs=, action=, reward=, term=, first=, envs=, prior=}
//                                    appends one entry per env to the replay buffer (prior =
//                                    true: to the prior-data buffer, RLPD-style; no env steps)
//   agent:update(n)                  n gradient steps -> table of mean losses and diagnostics
//   agent:save(dir [, {training_state=, files=}])  writes the complete training state
//                                    (training_state = false: weights and config only, a
//                                    shipped policy); the folder is replaced as a whole, with
//                                    files (name = text) written into the same commit
//   agent:info()                     table: config, parameter count, counters, buffer, scale
//   agent:configure{planner=, mpc=, eval_mpc=, num_samples=, iterations=, ..., bc_coef=, lr=,
//                   threads=}
//                                    changes the planner's and other shape-free knobs of a live
//                                    agent (kept in its checkpoints); other keys are errors
//   agent:act_stream([state])        -> the acting RNG stream's state (a string); with
//                                    state, continues the stream from it instead (a
//                                    caller that acts on the side, such as an evaluation
//                                    during training, puts the stream back after)
//   agent:set_act_seed(seed [, stream])  restarts the acting RNG stream (planner samples)
//                                    at Rng(seed, stream): evaluation seeds each batch of
//                                    episodes by its own indices (lua/iwm/evaluation.lua)
//   agent:close()                    releases the agent (later use is an error)
//   agent.model:encode(obs)          latents (n tables of latent_dim numbers)
//   agent.model:rollout(z, actions)  {latents = {z_0..z_T}, rewards = {r_0..r_{T-1}}}
//   agent.model:policy(z, eps)       the policy prior's actions for latents z and noise eps
//                                    (n tables of action_dim numbers): tanh(mu + sigma eps)
//   agent.model:num_params()         learnable parameter count
//   agent.planner:plan(z [, {eval=, t0=}])  the agent's planner's actions for latents z (one
//                                    call for all)
// Observations: obs = {depth = D, prop = P}; P is n tables of prop_dim numbers (or one flat
// table for a single observation); D is n tables of image_size^2 depths in metres, one flat
// table, an iwm.Array (pool:depth(), the fast path) or a string of n*image_size^2
// little-endian float32.
#include <cstring>
#include <map>
#include <memory>

#include "agent/agent.h"
#include "bind/bind_agent_internal.h"
#include "bind/modules.h"
#include "bind/runtime.h"
#include "core/error.h"

namespace iwm::bind {
namespace agent_bind {

int ReadRows(lua_State* L, int idx, const char* fname, const char* what, int cols,
             std::vector<float>* out, bool* single, bool allow_nan) {
  idx = lua_absindex(L, idx);
  if (single) *single = false;
  if (IsArray(L, idx)) {  // an iwm.Array (e.g. pool:depth()): no Lua-table round trip
    const auto arr = ToArray(L, idx, fname, what, allow_nan);
    IWM_CHECK(arr->size() > 0 && arr->size() % cols == 0, fname, ": ", what, " has ", arr->size(),
              " numbers (expected a multiple of ", cols, ")");
    out->assign(arr->data.begin(), arr->data.end());
    return int(arr->size() / cols);
  }
  if (lua_type(L, idx) == LUA_TSTRING) {
    size_t len = 0;
    const char* s = lua_tolstring(L, idx, &len);
    IWM_CHECK(len > 0 && len % (4 * size_t(cols)) == 0, fname, ": ", what, " string has ", len,
              " bytes (expected a multiple of 4 x ", cols, ")");
    out->resize(len / 4);
    std::memcpy(out->data(), s, len);
    return int(len / 4 / cols);
  }
  IWM_CHECK(lua_type(L, idx) == LUA_TTABLE, fname, ": ", what,
            " must be a table or a float32 string (got ", TypeName(L, idx), ")");
  const lua_Integer n = luaL_len(L, idx);
  IWM_CHECK(n >= 1, fname, ": ", what, " is empty");
  lua_rawgeti(L, idx, 1);
  const bool nested = lua_type(L, -1) == LUA_TTABLE;
  lua_pop(L, 1);
  out->clear();
  if (!nested) {
    const std::vector<double> v = CheckNumberArray(L, idx, fname, what, allow_nan);
    IWM_CHECK(v.size() % size_t(cols) == 0, fname, ": ", what, " has ", v.size(),
              " numbers (expected a multiple of ", cols, ")");
    out->assign(v.begin(), v.end());
    if (single) *single = int(v.size()) == cols;
    return int(v.size() / cols);
  }
  out->reserve(size_t(n) * cols);
  for (lua_Integer i = 1; i <= n; ++i) {
    lua_rawgeti(L, idx, i);
    const std::string w = std::string(what) + "[" + std::to_string(i) + "]";
    const std::vector<double> v = CheckNumberArray(L, -1, fname, w.c_str(), allow_nan);
    IWM_CHECK(int(v.size()) == cols, fname, ": ", w, " has ", v.size(), " numbers (expected ", cols,
              ")");
    out->insert(out->end(), v.begin(), v.end());
    lua_pop(L, 1);
  }
  return int(n);
}

void PushRows(lua_State* L, const float* data, int rows, int cols, bool single) {
  if (single) {
    PushNumberArray(L, data, size_t(cols));
    return;
  }
  lua_createtable(L, rows, 0);
  for (int r = 0; r < rows; ++r) {
    PushNumberArray(L, data + size_t(r) * cols, size_t(cols));
    lua_rawseti(L, -2, r + 1);
  }
}

}  // namespace agent_bind

namespace {

using agent_bind::PushRows;
using agent_bind::ReadRows;

using agent::Agent;
using agent::AgentConfig;
using agent::Mat;

constexpr const char* kAgent = "iwm.agent.Agent";
constexpr const char* kModel = "iwm.agent.Model";
constexpr const char* kPlanner = "iwm.agent.Planner";

// Handles to an agent's parts: their Lua user value keeps the agent's userdata alive, and
// agent:close() ends them too (a named error after, as for the agent itself).
struct ModelRef {
  std::weak_ptr<Agent> agent;
};
struct PlannerRef {
  std::weak_ptr<Agent> agent;
};
std::shared_ptr<Agent> LiveAgent(const std::weak_ptr<Agent>& w, const char* fname) {
  std::shared_ptr<Agent> a = w.lock();
  IWM_CHECK(a != nullptr, fname,
            ": the agent was closed (agent:close(); expected a part of an "
            "open agent)");
  return a;
}

struct Obs {
  std::vector<float> depth, prop;
  int n = 0;
  bool single = false;
};

Obs ReadObs(lua_State* L, int idx, const char* fname, const AgentConfig& cfg) {
  IWM_CHECK(lua_type(L, idx) == LUA_TTABLE, fname, ": obs must be a table {depth=, prop=} (got ",
            TypeName(L, idx), ")");
  Obs o;
  lua_getfield(L, idx, "prop");
  IWM_CHECK(!lua_isnil(L, -1), fname, ": obs.prop is missing");
  o.n = ReadRows(L, -1, fname, "obs.prop", cfg.prop_dim, &o.prop, &o.single);
  lua_pop(L, 1);
  lua_getfield(L, idx, "depth");
  if (cfg.use_depth) {
    IWM_CHECK(!lua_isnil(L, -1), fname, ": obs.depth is missing (the agent uses depth)");
    const int S2 = cfg.image_size * cfg.image_size;
    const int nd = ReadRows(L, -1, fname, "obs.depth", S2, &o.depth, nullptr, true);
    IWM_CHECK(nd == o.n, fname, ": obs.depth holds ", nd, " images for ", o.n, " prop vectors");
  }
  lua_pop(L, 1);
  for (lua_pushnil(L); lua_next(L, idx); lua_pop(L, 1)) {
    const char* k = lua_type(L, -2) == LUA_TSTRING ? lua_tostring(L, -2) : "?";
    IWM_CHECK(!std::strcmp(k, "prop") || !std::strcmp(k, "depth"), fname, ": unknown obs key '", k,
              "' (expected depth, prop)");
  }
  return o;
}

std::vector<uint8_t> ReadFlags(lua_State* L, int idx, int n, const char* fname, const char* what) {
  std::vector<uint8_t> f(n, 0);
  if (lua_isnil(L, idx)) return f;
  if (lua_isboolean(L, idx)) {
    std::fill(f.begin(), f.end(), lua_toboolean(L, idx) ? 1 : 0);
    return f;
  }
  IWM_CHECK(lua_istable(L, idx), fname, ": ", what, " must be a boolean or a table (got ",
            TypeName(L, idx), ")");
  IWM_CHECK(luaL_len(L, idx) == n, fname, ": ", what, " has ", luaL_len(L, idx),
            " entries (expected ", n, ")");
  for (int i = 0; i < n; ++i) {
    lua_rawgeti(L, idx, i + 1);
    f[i] = lua_isnumber(L, -1) ? (lua_tonumber(L, -1) != 0) : lua_toboolean(L, -1);
    lua_pop(L, 1);
  }
  return f;
}

const std::shared_ptr<Agent>& Self(lua_State* L, const char* fname) {
  return CheckShared<Agent>(L, 1, kAgent, fname);
}

// Converts the Lua config table at idx into JSON (numbers, booleans, strings only).
Json TableToJson(lua_State* L, int idx, const char* fname) {
  Json j = Json::object();
  if (lua_isnoneornil(L, idx)) return j;
  IWM_CHECK(lua_istable(L, idx), fname, ": options must be a table (got ", TypeName(L, idx), ")");
  for (lua_pushnil(L); lua_next(L, idx); lua_pop(L, 1)) {
    IWM_CHECK(lua_type(L, -2) == LUA_TSTRING, fname, ": option keys must be strings");
    const std::string k = lua_tostring(L, -2);
    switch (lua_type(L, -1)) {
      case LUA_TBOOLEAN:
        j[k] = bool(lua_toboolean(L, -1));
        break;
      case LUA_TSTRING:
        j[k] = std::string(lua_tostring(L, -1));
        break;
      case LUA_TNUMBER:
        if (lua_isinteger(L, -1))
          j[k] = int64_t(lua_tointeger(L, -1));
        else
          j[k] = lua_tonumber(L, -1);
        break;
      default:
        Fail(fname, ": option ", k, " has type ", TypeName(L, -1),
             " (expected number, boolean or string)");
    }
  }
  return j;
}

IWM_LUA_FN(l_new) {
  CheckArgCount(L, 0, 1, "iwm.agent.new");
  const AgentConfig cfg = AgentConfig::FromJson(TableToJson(L, 1, "iwm.agent.new"));
  PushShared(L, std::make_shared<Agent>(cfg), kAgent);
  return 1;
}

IWM_LUA_FN(l_load) {
  CheckArgCount(L, 1, 1, "iwm.agent.load");
  const std::string dir = CheckString(L, 1, "iwm.agent.load", "dir");
  PushShared(L, std::shared_ptr<Agent>(Agent::Load(dir)), kAgent);
  return 1;
}

IWM_LUA_FN(l_config) {
  CheckArgCount(L, 0, 1, "iwm.agent.config");
  AgentConfig c;
  if (!lua_isnoneornil(L, 1)) c.ApplyPreset(CheckString(L, 1, "iwm.agent.config", "preset"));
  PushJson(L, c.ToJson());
  return 1;
}

const OptionKeys kActKeys{"agent:act", {"eval", "first", "planner"}};
IWM_LUA_FN(l_act) {
  CheckArgCount(L, 2, 3, "agent:act");
  const std::shared_ptr<Agent> a = Self(L, "agent:act");  // a copy: a Lua planner may close it
  Obs o = ReadObs(L, 2, "agent:act", a->cfg());
  Options opt(L, 3, kActKeys, true);
  const bool eval = opt.Boolean("eval").value_or(false);
  opt.PushRaw("first");
  const bool has_first = !lua_isnil(L, -1);
  const std::vector<uint8_t> first = ReadFlags(L, lua_gettop(L), o.n, "agent:act", "first");
  lua_pop(L, 1);
  opt.PushRaw("planner");  // stays on the stack for the Lua planner
  const int fn = lua_gettop(L);
  IWM_CHECK(lua_isnil(L, fn) || lua_isfunction(L, fn),
            "agent:act: planner must be a function "
            "(got ",
            TypeName(L, fn), "; agent:configure{planner = name} switches the agent's own)");
  opt.Finish();
  std::unique_ptr<agent::Planner> lua_planner;
  if (!lua_isnil(L, fn)) {
    PushShared(L, std::make_shared<ModelRef>(ModelRef{a}), kModel);
    lua_planner = agent_bind::NewLuaPlanner(L, fn, lua_gettop(L), a->cfg(), o.single);
  }
  std::vector<float> act(size_t(o.n) * a->cfg().action_dim);
  a->Act(o.depth.empty() ? nullptr : o.depth.data(), o.prop.data(), o.n, eval, act.data(),
         has_first ? first.data() : nullptr, lua_planner.get());
  PushRows(L, act.data(), o.n, a->cfg().action_dim, o.single);
  return 1;
}

const OptionKeys kObserveKeys{"agent:observe",
                              {"obs", "first", "action", "reward", "term", "envs", "prior"}};
IWM_LUA_FN(l_observe) {
  CheckArgCount(L, 2, 2, "agent:observe");
  auto& a = Self(L, "agent:observe");
  const char* fn = "agent:observe";
  Options opt(L, 2, fn, kObserveKeys);
  opt.PushRaw("obs");
  IWM_CHECK(!lua_isnil(L, -1), fn, ": obs is required");
  Obs o = ReadObs(L, lua_gettop(L), fn, a->cfg());
  lua_pop(L, 1);
  opt.PushRaw("first");
  const std::vector<uint8_t> first = ReadFlags(L, lua_gettop(L), o.n, fn, "first");
  lua_pop(L, 1);
  bool all_first = true;
  for (uint8_t f : first) all_first = all_first && f;
  const int A = a->cfg().action_dim;
  std::vector<float> action(size_t(o.n) * A, 0.0f), reward(o.n, 0.0f), term(o.n, 0.0f);
  opt.PushRaw("action");
  if (!lua_isnil(L, -1)) {
    const int na = ReadRows(L, -1, fn, "action", A, &action);
    IWM_CHECK(na == o.n, fn, ": action has ", na, " rows (expected ", o.n, ")");
  } else {
    IWM_CHECK(all_first, fn, ": action is required unless every entry is first");
  }
  lua_pop(L, 1);
  auto read_vec = [&](const char* key, std::vector<float>* v, bool required) {
    opt.PushRaw(key);
    if (lua_isnumber(L, -1) && o.n == 1) {
      (*v)[0] = float(lua_tonumber(L, -1));
    } else if (!lua_isnil(L, -1)) {
      const std::vector<double> d = CheckNumberArray(L, -1, fn, key);
      IWM_CHECK(int(d.size()) == o.n, fn, ": ", key, " has ", d.size(), " entries (expected ", o.n,
                ")");
      v->assign(d.begin(), d.end());
    } else {
      IWM_CHECK(!required || all_first, fn, ": ", key, " is required unless every entry is first");
    }
    lua_pop(L, 1);
  };
  read_vec("reward", &reward, true);
  read_vec("term", &term, false);
  std::vector<int> envs;
  opt.PushRaw("envs");
  if (!lua_isnil(L, -1)) {
    const std::vector<double> d = CheckNumberArray(L, -1, fn, "envs");
    IWM_CHECK(int(d.size()) == o.n, fn, ": envs has ", d.size(), " entries (expected ", o.n, ")");
    for (double x : d) envs.push_back(int(x) - 1);
  }
  lua_pop(L, 1);
  const bool prior = opt.Boolean("prior").value_or(false);
  opt.Finish();
  a->Observe(o.depth.empty() ? nullptr : o.depth.data(), o.prop.data(), o.n, action.data(),
             reward.data(), term.data(), first.data(), envs.empty() ? nullptr : envs.data(), prior);
  return 0;
}

IWM_LUA_FN(l_update) {
  CheckArgCount(L, 1, 2, "agent:update");
  auto& a = Self(L, "agent:update");
  const int64_t n = lua_isnoneornil(L, 2) ? 1 : CheckInteger(L, 2, "agent:update", "n");
  IWM_CHECK(n >= 0 && n <= 10000000, "agent:update: n must be in [0, 1e7] (got ", n, ")");
  const agent::UpdateStats s = a->Update(int(n));
  lua_newtable(L);
  auto set = [&](const char* k, double v) {
    lua_pushnumber(L, v);
    lua_setfield(L, -2, k);
  };
  set("consistency_loss", s.consistency_loss);
  set("reward_loss", s.reward_loss);
  set("value_loss", s.value_loss);
  if (a->cfg().episodic) set("termination_loss", s.termination_loss);
  set("total_loss", s.total_loss);
  set("grad_norm", s.grad_norm);
  set("pi_loss", s.pi_loss);
  set("pi_grad_norm", s.pi_grad_norm);
  set("pi_entropy", s.pi_entropy);
  set("pi_scaled_entropy", s.pi_scaled_entropy);
  set("pi_scale", s.pi_scale);
  set("q_mean", s.q_mean);
  set("td_target_mean", s.td_target_mean);
  if (a->cfg().bc_coef > 0) set("bc_loss", s.bc_loss);
  set("updates", double(a->updates()));
  return 1;
}

const OptionKeys kSaveKeys{"agent:save", {"training_state", "files"}};
IWM_LUA_FN(l_save) {
  CheckArgCount(L, 2, 3, "agent:save");
  auto& a = Self(L, "agent:save");
  const std::string dir = CheckString(L, 2, "agent:save", "dir");
  Options opt(L, 3, kSaveKeys, true);
  const bool training = opt.Boolean("training_state").value_or(true);
  std::map<std::string, std::string> files;
  opt.PushRaw("files");
  if (!lua_isnil(L, -1)) {
    IWM_CHECK(lua_istable(L, -1), "agent:save: files must be a table of name = text (got ",
              TypeName(L, -1), ")");
    for (lua_pushnil(L); lua_next(L, -2); lua_pop(L, 1)) {
      IWM_CHECK(lua_type(L, -2) == LUA_TSTRING && lua_type(L, -1) == LUA_TSTRING,
                "agent:save: files must map file names to strings (got ", TypeName(L, -2), " = ",
                TypeName(L, -1), ")");
      size_t n = 0;
      const char* text = lua_tolstring(L, -1, &n);
      files[lua_tostring(L, -2)] = std::string(text, n);
    }
  }
  lua_pop(L, 1);
  opt.Finish();
  a->Save(dir, training, files);
  return 0;
}

IWM_LUA_FN(l_configure) {
  CheckArgCount(L, 2, 2, "agent:configure");
  auto& a = Self(L, "agent:configure");
  luaL_checktype(L, 2, LUA_TTABLE);
  a->Reconfigure(TableToJson(L, 2, "agent:configure"));
  return 0;
}

IWM_LUA_FN(l_set_act_seed) {
  const char* fn = "agent:set_act_seed";
  CheckArgCount(L, 2, 3, fn);
  auto& a = Self(L, fn);
  const int64_t seed = CheckInteger(L, 2, fn, "seed");
  const int64_t stream = lua_isnoneornil(L, 3) ? 0 : CheckInteger(L, 3, fn, "stream");
  IWM_CHECK(seed >= 0 && stream >= 0, fn, ": seed and stream must be >= 0 (got ", seed, ", ",
            stream, ")");
  a->act_rng() = Rng(static_cast<uint64_t>(seed), static_cast<uint64_t>(stream));
  return 0;
}

IWM_LUA_FN(l_act_stream) {
  const char* fn = "agent:act_stream";
  CheckArgCount(L, 1, 2, fn);
  auto& a = Self(L, fn);
  lua_pushstring(L, a->act_rng().StateString().c_str());
  if (!lua_isnoneornil(L, 2)) {
    IWM_CHECK(lua_type(L, 2) == LUA_TSTRING, fn,
              ": state must be a string (what "
              "agent:act_stream() returned) (got ",
              TypeName(L, 2), ")");
    a->act_rng() = Rng::FromStateString(lua_tostring(L, 2));
  }
  return 1;
}

IWM_LUA_FN(l_info) {
  CheckArgCount(L, 1, 1, "agent:info");
  PushJson(L, Self(L, "agent:info")->Info());
  return 1;
}

IWM_LUA_FN(AgentIndex) {  // guarded: a closed agent's error must reach Lua as its message
  const char* k = lua_tostring(L, 2);
  if (k && (!std::strcmp(k, "model") || !std::strcmp(k, "planner"))) {
    auto& a = CheckShared<Agent>(L, 1, kAgent, "agent.model");
    if (k[0] == 'm')
      PushShared(L, std::make_shared<ModelRef>(ModelRef{a}), kModel);
    else
      PushShared(L, std::make_shared<PlannerRef>(PlannerRef{a}), kPlanner);
    lua_pushvalue(L, 1);
    lua_setiuservalue(L, -2, 1);
    return 1;
  }
  lua_getfield(L, LUA_REGISTRYINDEX, "iwm.agent.Agent.methods");
  lua_pushvalue(L, 2);
  lua_rawget(L, -2);
  return 1;
}

// ---- model ----
IWM_LUA_FN(l_model_encode) {
  CheckArgCount(L, 2, 2, "agent.model:encode");
  auto a = LiveAgent(CheckShared<ModelRef>(L, 1, kModel, "agent.model:encode")->agent,
                     "agent.model:encode");
  Obs o = ReadObs(L, 2, "agent.model:encode", a->cfg());
  Mat z;
  a->Encode(o.depth.empty() ? nullptr : o.depth.data(), o.prop.data(), o.n, &z);
  PushRows(L, z.data(), o.n, int(z.cols()), o.single);
  return 1;
}

IWM_LUA_FN(l_model_rollout) {
  const char* fn = "agent.model:rollout";
  CheckArgCount(L, 3, 3, fn);
  auto a = LiveAgent(CheckShared<ModelRef>(L, 1, kModel, fn)->agent, fn);
  const AgentConfig& c = a->cfg();
  std::vector<float> zv;
  bool single = false;
  const int n = ReadRows(L, 2, fn, "z", c.latent_dim, &zv, &single);
  IWM_CHECK(lua_istable(L, 3), fn, ": actions must be a table of steps (got ", TypeName(L, 3), ")");
  const int T = int(luaL_len(L, 3));
  std::vector<Mat> actions(T);
  std::vector<float> av;
  for (int t = 0; t < T; ++t) {
    lua_rawgeti(L, 3, t + 1);
    const std::string w = "actions[" + std::to_string(t + 1) + "]";
    const int na = ReadRows(L, -1, fn, w.c_str(), c.action_dim, &av);
    lua_pop(L, 1);
    IWM_CHECK(na == n, fn, ": ", w, " has ", na, " rows (expected ", n, ")");
    actions[t] = Eigen::Map<Mat>(av.data(), n, c.action_dim);
  }
  const agent::WorldModel::Rollout r =
      a->model().RollOut(Eigen::Map<Mat>(zv.data(), n, c.latent_dim), actions);
  lua_newtable(L);  // result
  lua_createtable(L, T + 1, 0);
  for (int t = 0; t <= T; ++t) {
    PushRows(L, r.latents[t].data(), n, c.latent_dim, single);
    lua_rawseti(L, -2, t + 1);
  }
  lua_setfield(L, -2, "latents");
  lua_createtable(L, T, 0);
  for (int t = 0; t < T; ++t) {
    if (single)
      lua_pushnumber(L, r.rewards[t][0]);
    else
      PushNumberArray(L, r.rewards[t].data(), size_t(n));
    lua_rawseti(L, -2, t + 1);
  }
  lua_setfield(L, -2, "rewards");
  return 1;
}

IWM_LUA_FN(l_model_policy) {
  const char* fn = "agent.model:policy";
  CheckArgCount(L, 3, 3, fn);
  auto a = LiveAgent(CheckShared<ModelRef>(L, 1, kModel, fn)->agent, fn);
  const AgentConfig& c = a->cfg();
  std::vector<float> zv, ev;
  bool single = false;
  const int n = ReadRows(L, 2, fn, "z", c.latent_dim, &zv, &single);
  const int ne = ReadRows(L, 3, fn, "eps", c.action_dim, &ev);
  IWM_CHECK(ne == n, fn, ": eps has ", ne, " rows (expected ", n, ", one per latent)");
  agent::MlpBlockCache cache;
  cache.Input(n, c.latent_dim) = Eigen::Map<Mat>(zv.data(), n, c.latent_dim);
  Mat act;
  a->model().PolicySample(a->model().pi().Forward(cache), ev.data(), &act, nullptr);
  PushRows(L, act.data(), n, c.action_dim, single);
  return 1;
}

IWM_LUA_FN(l_model_num_params) {
  auto a = LiveAgent(CheckShared<ModelRef>(L, 1, kModel, "agent.model:num_params")->agent,
                     "agent.model:num_params");
  lua_pushinteger(L, a->model().NumLearnable());
  return 1;
}

// ---- planner ----
const OptionKeys kPlanKeys{"agent.planner:plan", {"eval", "t0"}};
IWM_LUA_FN(l_planner_plan) {
  const char* fn = "agent.planner:plan";
  CheckArgCount(L, 2, 3, fn);
  auto a = LiveAgent(CheckShared<PlannerRef>(L, 1, kPlanner, fn)->agent, fn);
  const AgentConfig& c = a->cfg();
  std::vector<float> zv;
  bool single = false;
  const int n = ReadRows(L, 2, fn, "z", c.latent_dim, &zv, &single);
  Options opt(L, 3, fn, kPlanKeys, true);
  const bool eval = opt.Boolean("eval").value_or(false);
  opt.PushRaw("t0");
  std::vector<uint8_t> t0 = ReadFlags(L, lua_gettop(L), n, fn, "t0");
  if (lua_isnil(L, -1)) std::fill(t0.begin(), t0.end(), 1);
  lua_pop(L, 1);
  opt.Finish();
  Mat z = Eigen::Map<Mat>(zv.data(), n, c.latent_dim);
  std::vector<float> out(size_t(n) * c.action_dim);
  a->planner().Plan(z, t0.data(), eval, a->act_rng(), out.data());
  PushRows(L, out.data(), n, c.action_dim, single);
  return 1;
}

}  // namespace

void OpenAgent(lua_State* L, int iwm_table) {
  static const luaL_Reg agent_methods[] = {{"act", l_act},
                                           {"observe", l_observe},
                                           {"update", l_update},
                                           {"save", l_save},
                                           {"info", l_info},
                                           {"configure", l_configure},
                                           {"set_act_seed", l_set_act_seed},
                                           {"act_stream", l_act_stream},
                                           {nullptr, nullptr}};
  static const luaL_Reg agent_meta[] = {{"__index", AgentIndex}, {nullptr, nullptr}};
  RegisterType<Agent>(L, {kAgent, "Agent", nullptr, agent_meta});
  lua_newtable(L);
  luaL_setfuncs(L, agent_methods, 0);
  lua_pushcfunction(L, detail::CloseBox<Agent>);
  lua_setfield(L, -2, "close");
  lua_setfield(L, LUA_REGISTRYINDEX, "iwm.agent.Agent.methods");
  static const luaL_Reg model_methods[] = {{"encode", l_model_encode},
                                           {"rollout", l_model_rollout},
                                           {"policy", l_model_policy},
                                           {"num_params", l_model_num_params},
                                           {nullptr, nullptr}};
  RegisterType<ModelRef>(L, {kModel, "Model", model_methods, nullptr});
  static const luaL_Reg planner_methods[] = {{"plan", l_planner_plan}, {nullptr, nullptr}};
  RegisterType<PlannerRef>(L, {kPlanner, "Planner", planner_methods, nullptr});
  static const luaL_Reg fns[] = {
      {"new", l_new}, {"load", l_load}, {"config", l_config}, {nullptr, nullptr}};
  lua_newtable(L);
  SetFunctions(L, fns);
  agent_bind::OpenPointMass(L, lua_gettop(L));
  lua_setfield(L, iwm_table, "agent");
}

}  // namespace iwm::bind
