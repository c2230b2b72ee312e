// Lua module iwm.dist: ranks and collectives (engine/dist; docs/distributed.md). Exports:
//   iwm.dist.rank()                  this process's rank, 0..size()-1 (0 without mpirun)
//   iwm.dist.size()                  the number of ranks (1 without mpirun)
//   iwm.dist.describe()              e.g. "rank 1 of 2 (MPI 3.1, host vm)"
//   iwm.dist.barrier()               waits until every rank has reached it
//   iwm.dist.allreduce(values [, op [, precision]])  in place over all ranks, op "sum"
//                                    (default) or "mean": an iwm.Array (float32) or a table
//                                    of numbers (float64); returns values. Every rank passes
//                                    the same length (checked: a mismatch fails on every
//                                    rank). precision "float16" (Arrays only) sends the
//                                    values as half floats, scaled by a common power of two:
//                                    half the bytes, 11 significant bits (dist::AllreduceHalf)
//   iwm.dist.broadcast(value, root)  root's value on every rank (the others' argument is
//                                    ignored): an iwm.Array (a copy, shape kept) or a plain
//                                    Lua value (nil, boolean, number, string, table), sent
//                                    as iwm.json text
//   iwm.dist.gather(value, root)     at root, the list of every rank's value (entry r+1 is
//                                    rank r's; Arrays or plain values as for broadcast);
//                                    nil on the other ranks
//   iwm.dist.data_parallel(agent [, {check_every=, precision=}])  makes agent one
//                                    data-parallel copy: rank 0's weights go to every rank
//                                    now, and each agent:update averages the gradients of
//                                    all ranks (allreduce mean) before clipping and Adam, and
//                                    merges the running Q scale's batch range and the
//                                    obs_norm statistics of all ranks; every
//                                    check_every updates (default 100; 0: never) the weight
//                                    hashes are compared and a difference is an error;
//                                    precision: the gradients' on the wire, "float32"
//                                    (default) or "float16" (half the bytes; see allreduce)
//   iwm.dist.weights_hash(agent)     64-bit FNV-1a hash of the agent's weights (model,
//                                    policy, target), as an integer
// Every rank calls the collectives in the same order. Under mpirun a non-zero os.exit, or
// a script that ends in an error, ends the whole job (MPI_Abort) instead of leaving the
// other ranks waiting for this one.
#include <cstring>

#include "bind/modules.h"
#include "bind/runtime.h"
#include "core/array.h"
#include "core/error.h"
#include "dist/dist.h"
#ifdef IWM_HAVE_AGENT
#include <map>

#include "agent/agent.h"
#include "agent/grad_reducer.h"
#endif

namespace iwm::bind {
namespace {

constexpr char kArrayTag = 'A';
constexpr char kJsonTag = 'J';
constexpr char kErrorTag = 'E';  // the sender could not encode its value: the message

int CheckRootArg(lua_State* L, int idx, const char* fname) {
  const int64_t r = CheckInteger(L, idx, fname, "root");
  IWM_CHECK(r >= 0 && r < dist::Size(), fname, ": root must be a rank (got ", r, ", expected 0..",
            dist::Size() - 1, ")");
  return static_cast<int>(r);
}

IWM_LUA_FN(l_rank) {
  lua_pushinteger(L, dist::Rank());
  return 1;
}

IWM_LUA_FN(l_size) {
  lua_pushinteger(L, dist::Size());
  return 1;
}

IWM_LUA_FN(l_describe) {
  lua_pushstring(L, dist::Describe().c_str());
  return 1;
}

IWM_LUA_FN(l_barrier) {
  CheckArgCount(L, 0, 0, "iwm.dist.barrier");
  dist::Barrier();
  return 0;
}

// "float32" (false) or "float16" (true); anything else is an error naming fname.
bool ParseHalf(const std::string& name, const char* fname) {
  IWM_CHECK(name == "float32" || name == "float16", fname, ": unknown precision '", name,
            "' (expected float32 or float16)");
  return name == "float16";
}

IWM_LUA_FN(l_allreduce) {
  const char* fn = "iwm.dist.allreduce";
  CheckArgCount(L, 1, 3, fn);
  const dist::ReduceOp op = lua_isnoneornil(L, 2)
                                ? dist::ReduceOp::kSum
                                : dist::ParseReduceOp(CheckString(L, 2, fn, "op"), fn);
  const bool half = !lua_isnoneornil(L, 3) && ParseHalf(CheckString(L, 3, fn, "precision"), fn);
  lua_settop(L, 1);
  if (IsArray(L, 1)) {
    auto& a = CheckShared<FloatArray>(L, 1, kArrayType, fn);
    a->CheckFinite(fn, "values");
    dist::CheckSame(a->size(), fn, "the array size");
    if (half) {
      dist::AllreduceHalf(a->data.data(), a->data.size(), op);
    } else {
      dist::Allreduce(a->data.data(), a->data.size(), op);
    }
    return 1;
  }
  IWM_CHECK(lua_istable(L, 1), fn, ": values must be an iwm.Array or a table of numbers (got ",
            TypeName(L, 1), ")");
  IWM_CHECK(!half, fn,
            ": precision float16 takes an iwm.Array (a table of numbers is reduced "
            "in float64)");
  std::vector<double> v = CheckNumberArray(L, 1, fn, "values");
  dist::CheckSame(static_cast<int64_t>(v.size()), fn, "the table length");
  dist::Allreduce(v.data(), v.size(), op);
  for (size_t i = 0; i < v.size(); ++i) {
    lua_pushnumber(L, v[i]);
    lua_rawseti(L, 1, static_cast<lua_Integer>(i + 1));
  }
  return 1;
}

// A value as bytes: 'A' + ndim (int64) + shape + float32 data for an iwm.Array, else 'J'
// + its iwm.json text (upvalue 1 is iwm.json.encode), or 'E' + the encoder's error: a
// value that cannot be sent is still a message, so every rank learns of the failure and
// none is left waiting.
std::string Encode(lua_State* L, int idx, const char* fn) {
  idx = lua_absindex(L, idx);
  if (IsArray(L, idx)) {
    auto& a = CheckShared<FloatArray>(L, idx, kArrayType, fn);
    const int64_t ndim = static_cast<int64_t>(a->shape.size());
    std::string out(1 + sizeof(int64_t) * (1 + ndim) + sizeof(float) * a->data.size(), kArrayTag);
    char* p = out.data() + 1;
    std::memcpy(p, &ndim, sizeof ndim);
    std::memcpy(p + sizeof ndim, a->shape.data(), sizeof(int64_t) * ndim);
    std::memcpy(p + sizeof(int64_t) * (1 + ndim), a->data.data(), sizeof(float) * a->data.size());
    return out;
  }
  lua_pushvalue(L, lua_upvalueindex(1));
  lua_pushvalue(L, idx);
  const bool ok = lua_pcall(L, 1, 1, 0) == LUA_OK;
  size_t len = 0;
  const char* s = lua_tolstring(L, -1, &len);
  std::string out(1, ok ? kJsonTag : kErrorTag);
  if (!ok) out.append(fn).append(": ");
  out.append(s ? s : "?", s ? len : 1);
  lua_pop(L, 1);
  return out;
}

// Pushes the value of Encode's bytes (upvalue 2 is iwm.json.decode).
void Decode(lua_State* L, const std::string& b, const char* fn) {
  IWM_CHECK(!b.empty(), fn, ": empty message from another rank");
  if (b[0] == kArrayTag) {
    int64_t ndim = 0;
    IWM_CHECK(b.size() >= 1 + sizeof ndim, fn, ": truncated array message");
    std::memcpy(&ndim, b.data() + 1, sizeof ndim);
    const size_t head = 1 + sizeof(int64_t) * (1 + static_cast<size_t>(ndim));
    IWM_CHECK(ndim >= 0 && ndim < 16 && b.size() >= head, fn, ": malformed array message");
    std::vector<int64_t> shape(static_cast<size_t>(ndim));
    std::memcpy(shape.data(), b.data() + 1 + sizeof ndim, sizeof(int64_t) * ndim);
    auto a = std::make_shared<FloatArray>(shape);
    IWM_CHECK(b.size() == head + sizeof(float) * a->data.size(), fn, ": malformed array message");
    std::memcpy(a->data.data(), b.data() + head, sizeof(float) * a->data.size());
    PushArray(L, a);
    return;
  }
  if (b[0] == kErrorTag) Fail(b.substr(1));
  IWM_CHECK(b[0] == kJsonTag, fn, ": unknown message kind from another rank");
  lua_pushvalue(L, lua_upvalueindex(2));
  lua_pushlstring(L, b.data() + 1, b.size() - 1);
  lua_call(L, 1, 1);
}

IWM_LUA_FN(l_broadcast) {
  const char* fn = "iwm.dist.broadcast";
  CheckArgCount(L, 2, 2, fn);
  const int root = CheckRootArg(L, 2, fn);
  // Only root encodes: the others may pass anything (nil, a placeholder).
  const std::string mine = dist::Rank() == root ? Encode(L, 1, fn) : std::string();
  Decode(L, dist::BroadcastBlob(mine, root), fn);
  return 1;
}

IWM_LUA_FN(l_gather) {
  const char* fn = "iwm.dist.gather";
  CheckArgCount(L, 2, 2, fn);
  const int root = CheckRootArg(L, 2, fn);
  const std::string mine = Encode(L, 1, fn);
  const auto all = dist::Gather(mine, root);
  // A rank that could not encode its value fails, and so does every other rank.
  double failed = mine[0] == kErrorTag ? 1 : 0;
  dist::Allreduce(&failed, 1, dist::ReduceOp::kSum);
  if (mine[0] == kErrorTag) Fail(mine.substr(1));
  IWM_CHECK(failed == 0, fn, ": ", failed, " rank(s) could not send their value");
  if (dist::Rank() != root) {
    lua_pushnil(L);
    return 1;
  }
  lua_createtable(L, static_cast<int>(all.size()), 0);
  for (size_t r = 0; r < all.size(); ++r) {
    Decode(L, all[r], fn);
    lua_rawseti(L, -2, static_cast<lua_Integer>(r + 1));
  }
  return 1;
}

// os.exit with a failure code on one rank of several: MPI_Abort ends every rank (a plain
// exit would leave the others blocked in their next collective). Upvalue 1: os.exit.
IWM_LUA_FN(l_os_exit) {
  const bool failure = lua_isboolean(L, 1) ? !lua_toboolean(L, 1)
                                           : (!lua_isnoneornil(L, 1) && lua_tointeger(L, 1) != 0);
  if (failure && dist::Size() > 1) {
    const int code = lua_isboolean(L, 1) ? 1 : static_cast<int>(lua_tointeger(L, 1));
    dist::Abort(code, "os.exit(" + std::to_string(code) + ") ends the job");
  }
  lua_pushvalue(L, lua_upvalueindex(1));
  lua_insert(L, 1);
  lua_call(L, lua_gettop(L) - 1, 0);
  return 0;
}

#ifdef IWM_HAVE_AGENT
constexpr const char* kAgentType = "iwm.agent.Agent";  // bind_agent.cpp's type

uint64_t WeightsHash(agent::WorldModel& wm) {
  uint64_t h = 1469598103934665603ull;
  for (agent::ParamStore* s : {&wm.model(), &wm.policy(), &wm.target()}) {
    const float* v = s->values().data();
    for (size_t i = 0; i < s->size(); ++i) {
      uint32_t w;
      std::memcpy(&w, v + i, sizeof w);
      h = (h ^ w) * 1099511628211ull;
    }
  }
  return h;
}

void CheckWeights(agent::Agent& a, int64_t update) {
  const uint64_t h = WeightsHash(a.model());
  dist::CheckSame(static_cast<int64_t>(h), "agent:update",
                  ("the weight hash before update " + std::to_string(update) +
                   " (data-parallel copies drifted apart)")
                      .c_str());
}

// Averages the gradients over the ranks; checks the weights every check_every updates (at
// the model store's reduction, i.e. before that update changes anything).
class DistReducer : public agent::GradientReducer {
 public:
  DistReducer(agent::Agent* a, int64_t check_every, bool half)
      : agent_(a), check_every_(check_every), half_(half) {}
  void Reduce(float* grad, size_t n) override {
    if (grad == agent_->model().model().grads().data()) {
      if (check_every_ > 0 && updates_ % check_every_ == 0) CheckWeights(*agent_, updates_);
      ++updates_;
    }
    if (half_) {
      dist::AllreduceHalf(grad, n, dist::ReduceOp::kMean);
    } else {
      dist::Allreduce(grad, n, dist::ReduceOp::kMean);
    }
  }
  void Sum(double* v, size_t n) override { dist::Allreduce(v, n, dist::ReduceOp::kSum); }
  int copies() const override { return dist::Size(); }

 private:
  agent::Agent* agent_;
  int64_t check_every_;
  bool half_;
  int64_t updates_ = 0;
};

// The reducers of connected agents (an Updater holds a plain pointer to its reducer).
std::map<const agent::Agent*, std::unique_ptr<DistReducer>>& Reducers() {
  static std::map<const agent::Agent*, std::unique_ptr<DistReducer>> m;
  return m;
}

const OptionKeys kDataParallelKeys{"iwm.dist.data_parallel", {"check_every", "precision"}};

IWM_LUA_FN(l_data_parallel) {
  const char* fn = "iwm.dist.data_parallel";
  CheckArgCount(L, 1, 2, fn);
  auto& a = CheckShared<agent::Agent>(L, 1, kAgentType, fn);
  Options o(L, 2, kDataParallelKeys, true);
  const int64_t every = o.Integer("check_every").value_or(100);
  const bool half = ParseHalf(o.String("precision").value_or("float32"), fn);
  o.Finish();
  IWM_CHECK(every >= 0, fn, ": check_every must be >= 0 (got ", every, ")");
  dist::CheckSame(every, fn, "check_every");
  dist::CheckSame(half ? 1 : 0, fn, "the gradient precision");
  for (agent::ParamStore* s : {&a->model().model(), &a->model().policy(), &a->model().target()}) {
    dist::CheckSame(static_cast<int64_t>(s->size()), fn, "the parameter count");
    dist::Broadcast(s->values().data(), s->size() * sizeof(float), 0);
  }
  auto r = std::make_unique<DistReducer>(a.get(), every, half);
  a->SetReducer(r.get());
  Reducers()[a.get()] = std::move(r);
  return 0;
}

IWM_LUA_FN(l_weights_hash) {
  const char* fn = "iwm.dist.weights_hash";
  CheckArgCount(L, 1, 1, fn);
  auto& a = CheckShared<agent::Agent>(L, 1, kAgentType, fn);
  lua_pushinteger(L, static_cast<lua_Integer>(WeightsHash(a->model())));
  return 1;
}
#endif

const luaL_Reg kDistFns[] = {{"rank", l_rank},
                             {"size", l_size},
                             {"describe", l_describe},
                             {"barrier", l_barrier},
                             {"allreduce", l_allreduce},
#ifdef IWM_HAVE_AGENT
                             {"data_parallel", l_data_parallel},
                             {"weights_hash", l_weights_hash},
#endif
                             {nullptr, nullptr}};
const luaL_Reg kCodecFns[] = {{"broadcast", l_broadcast}, {"gather", l_gather}, {nullptr, nullptr}};

}  // namespace

void AbortRanksOnError(int code, const std::string& message) {
  if (dist::Size() > 1) dist::Abort(code, message);
}

void OpenDist(lua_State* L, int iwm_table) {
  dist::Init();
  lua_newtable(L);
  SetFunctions(L, kDistFns);
  // broadcast and gather share iwm.json.encode and decode as upvalues 1 and 2.
  lua_getfield(L, iwm_table, "json");
  lua_getfield(L, -1, "encode");
  lua_getfield(L, -2, "decode");
  lua_remove(L, -3);
  luaL_setfuncs(L, kCodecFns, 2);
  lua_setfield(L, iwm_table, "dist");
  // os.exit(failure) under mpirun ends the job (see l_os_exit).
  if (lua_getglobal(L, "os") == LUA_TTABLE) {
    lua_getfield(L, -1, "exit");
    lua_pushcclosure(L, l_os_exit, 1);
    lua_setfield(L, -2, "exit");
  }
  lua_pop(L, 1);
}

}  // namespace iwm::bind
