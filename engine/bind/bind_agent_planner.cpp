// Lua module iwm.agent, part 2: the planner a Lua function implements for one agent:act
// call ({planner = function(model, z, info) ... end}). Slow, for experiments: every call
// crosses into Lua once and the function plans with agent.model's batched calls.
#include <cmath>
#include <string>

#include "bind/bind_agent_internal.h"

namespace iwm::bind::agent_bind {
namespace {

constexpr const char* kFn = "agent:act";

class LuaPlanner final : public agent::Planner {
 public:
  LuaPlanner(lua_State* L, int fn, int model, const agent::AgentConfig& cfg, bool single)
      : L_(L),
        fn_(lua_absindex(L, fn)),
        model_(lua_absindex(L, model)),
        cfg_(cfg),
        single_(single) {}

  const char* name() const override { return "lua"; }
  void Resize(int n) override { n_env_ = n; }
  int num_envs() const override { return n_env_; }
  double FlopsPerCall(int) const override { return 0.0; }

  void Plan(const agent::Mat& z, const uint8_t* t0, bool eval, Rng&, float* out) override {
    const int n = static_cast<int>(z.rows()), L = cfg_.latent_dim;
    Resize(n);
    lua_pushvalue(L_, fn_);
    lua_pushvalue(L_, model_);
    if (single_) {
      PushNumberArray(L_, z.data(), size_t(L));
    } else {
      lua_createtable(L_, n, 0);
      for (int e = 0; e < n; ++e) {
        PushNumberArray(L_, z.data() + size_t(e) * L, size_t(L));
        lua_rawseti(L_, -2, e + 1);
      }
    }
    lua_createtable(L_, 0, 2);
    lua_pushboolean(L_, eval);
    lua_setfield(L_, -2, "eval");
    lua_createtable(L_, n, 0);
    for (int e = 0; e < n; ++e) {
      lua_pushboolean(L_, t0[e] != 0);
      lua_rawseti(L_, -2, e + 1);
    }
    lua_setfield(L_, -2, "t0");
    lua_call(L_, 3, 1);  // a Lua error in the planner propagates as it is
    ReadActions(lua_gettop(L_), n, out);
    lua_pop(L_, 1);
  }

 private:
  // The returned actions at idx into out (n x A), checked: shape, finite, in [-1, 1].
  void ReadActions(int idx, int n, float* out) const {
    const int A = cfg_.action_dim;
    IWM_CHECK(lua_type(L_, idx) == LUA_TTABLE, kFn, ": planner returned a ", TypeName(L_, idx),
              " (expected ", single_ ? "a table of " : std::to_string(n) + " tables of ", A,
              " numbers)");
    lua_rawgeti(L_, idx, 1);
    const bool flat = lua_type(L_, -1) == LUA_TNUMBER;
    lua_pop(L_, 1);
    if (single_ && flat) {
      Row(idx, "planner action", 0, out);
      return;
    }
    const lua_Integer rows = luaL_len(L_, idx);
    IWM_CHECK(rows == n, kFn, ": planner returned ", rows, " actions (expected ", n, " tables of ",
              A, " numbers)");
    for (int e = 0; e < n; ++e) {
      lua_rawgeti(L_, idx, e + 1);
      Row(lua_gettop(L_), "planner action[" + std::to_string(e + 1) + "]", e, out);
      lua_pop(L_, 1);
    }
  }

  void Row(int idx, const std::string& what, int e, float* out) const {
    const int A = cfg_.action_dim;
    const std::vector<double> v = CheckNumberArray(L_, idx, kFn, what.c_str(), true);
    IWM_CHECK(int(v.size()) == A, kFn, ": ", what, " has ", v.size(), " numbers (expected ", A,
              ")");
    for (int j = 0; j < A; ++j) {
      IWM_CHECK(std::isfinite(v[j]), kFn, ": ", what, "[", j + 1, "] is not finite (got ", v[j],
                ")");
      IWM_CHECK(std::fabs(v[j]) <= 1.0, kFn, ": ", what, "[", j + 1, "] is ", v[j],
                " (expected a value in [-1, 1])");
      out[size_t(e) * A + j] = static_cast<float>(v[j]);
    }
  }

  lua_State* L_;
  int fn_, model_;
  agent::AgentConfig cfg_;
  bool single_;
  int n_env_ = 0;
};

}  // namespace

std::unique_ptr<agent::Planner> NewLuaPlanner(lua_State* L, int fn, int model,
                                              const agent::AgentConfig& cfg, bool single) {
  return std::make_unique<LuaPlanner>(L, fn, model, cfg, single);
}

}  // namespace iwm::bind::agent_bind
