// Lua module `iwm` (core part). Exports:
//   iwm.version                      string, the engine version
//   iwm.set_seed(n)                  sets the default seed (and math.randomseed)
//   iwm.seed()                       the default seed
//   iwm.threads()                    size of the worker pool
//   iwm.set_threads(n)               resizes the worker pool (1..256)
//   iwm.clock()                      seconds since start (monotonic)
//   iwm.log.debug/info/warn/error(...) log a line to stderr (arguments tostring'ed, joined)
//   iwm.log.set_level(name)          debug | info | warn | error | off
//   iwm.progress{total=, label=, force_tty=}  a progress line with count, rate and ETA on a
//                                    terminal (or always, with force_tty = true); quiet
//                                    otherwise, then one summary line at the end
//   Progress:update(n [, status])    sets the count (and a status text)
//   Progress:advance([k [, status]]) adds k (default 1)
//   Progress:finish()                prints the final line and returns it
//   Progress:line()                  the current line
//   Progress:rate()                  items per second so far
//   iwm.save_tensors(path, tensors [, metadata])
//                                    tensors = {name = {dtype=, shape=, data=}}; data is a
//                                    table of numbers or a string of raw little-endian bytes
//   iwm.load_tensors(path)           -> tensors, metadata (same form, data as a table)
//   iwm.json.encode(value [, indent]) a JSON string (tables with 1..n keys become arrays,
//                                    empty tables objects; NaN and infinity are errors)
//   iwm.json.decode(text)            the Lua value of a JSON text (null becomes nil in
//                                    objects and iwm.json.null in arrays)
//   iwm.json.read(path)              decode a JSON file; errors name the file
//   iwm.json.write(path, value [, indent]) write a JSON file atomically
//   iwm.write_file(path, text)       write a file atomically (temp file, fsync, rename)
//   iwm.read_file(path)              the bytes of a file; errors name the file
#include <cstring>
#include <limits>

#include "bind/modules.h"
#include "bind/runtime.h"
#include "core/atomic_file.h"
#include "core/error.h"
#include "core/half.h"
#include "core/json.h"
#include "core/log.h"
#include "core/progress.h"
#include "core/rng.h"
#include "core/safetensors.h"
#include "core/thread_pool.h"

#ifndef IWM_VERSION
#define IWM_VERSION "0.0.0"
#endif

namespace iwm::bind {
namespace {

constexpr const char* kProgress = "iwm.Progress";

IWM_LUA_FN(l_set_seed) {
  CheckArgCount(L, 1, 1, "iwm.set_seed");
  const int64_t s = CheckInteger(L, 1, "iwm.set_seed", "seed");
  IWM_CHECK(s >= 0, "iwm.set_seed: seed must be >= 0 (got ", s, ")");
  SetGlobalSeed(static_cast<uint64_t>(s));
  lua_getglobal(L, "math");
  lua_getfield(L, -1, "randomseed");
  lua_pushinteger(L, s);
  lua_call(L, 1, 0);
  lua_pop(L, 1);
  return 0;
}

IWM_LUA_FN(l_seed) {
  lua_pushinteger(L, static_cast<lua_Integer>(GlobalSeed()));
  return 1;
}

IWM_LUA_FN(l_threads) {
  lua_pushinteger(L, GlobalThreads());
  return 1;
}

IWM_LUA_FN(l_set_threads) {
  CheckArgCount(L, 1, 1, "iwm.set_threads");
  SetGlobalThreads(static_cast<int>(
      std::clamp<int64_t>(CheckInteger(L, 1, "iwm.set_threads", "thread count"), -1, 1000)));
  return 0;
}

IWM_LUA_FN(l_clock) {
  lua_pushnumber(L, ClockSeconds());
  return 1;
}

std::string JoinArgs(lua_State* L) {
  std::string msg;
  const int n = lua_gettop(L);
  for (int i = 1; i <= n; ++i) {
    size_t len;
    const char* s = luaL_tolstring(L, i, &len);
    if (i > 1) msg += " ";
    msg.append(s, len);
    lua_pop(L, 1);
  }
  return msg;
}

IWM_LUA_FN(l_log_debug) {
  Log(LogLevel::kDebug, JoinArgs(L));
  return 0;
}
IWM_LUA_FN(l_log_info) {
  Log(LogLevel::kInfo, JoinArgs(L));
  return 0;
}
IWM_LUA_FN(l_log_warn) {
  Log(LogLevel::kWarn, JoinArgs(L));
  return 0;
}
IWM_LUA_FN(l_log_error) {
  Log(LogLevel::kError, JoinArgs(L));
  return 0;
}
IWM_LUA_FN(l_log_set_level) {
  CheckArgCount(L, 1, 1, "iwm.log.set_level");
  SetLogLevel(LogLevelFromName(CheckString(L, 1, "iwm.log.set_level", "level")));
  return 0;
}

// ---- progress ----
const OptionKeys kProgressKeys{"iwm.progress", {"total", "label", "force_tty"}};

IWM_LUA_FN(l_progress) {
  CheckArgCount(L, 1, 1, "iwm.progress");
  Options o(L, 1, kProgressKeys);
  const int64_t total = *o.Integer("total", true);
  const std::string label = o.String("label").value_or("progress");
  const bool tty = o.Boolean("force_tty").value_or(false);
  o.Finish();
  IWM_CHECK(total >= 0, "iwm.progress: option 'total' must be >= 0 (got ", total, ")");
  PushShared(L, std::make_shared<Progress>(total, label, tty), kProgress);
  return 1;
}
IWM_LUA_FN(l_progress_update) {
  CheckArgCount(L, 2, 3, "Progress:update");
  auto& p = CheckShared<Progress>(L, 1, kProgress, "Progress:update");
  const int64_t n = CheckInteger(L, 2, "Progress:update", "count");
  IWM_CHECK(n >= 0, "Progress:update: count must be >= 0 (got ", n, ")");
  p->Update(n, lua_isnoneornil(L, 3) ? "" : CheckString(L, 3, "Progress:update", "status"));
  return 0;
}
IWM_LUA_FN(l_progress_advance) {
  CheckArgCount(L, 1, 3, "Progress:advance");
  auto& p = CheckShared<Progress>(L, 1, kProgress, "Progress:advance");
  const int64_t k = lua_isnoneornil(L, 2) ? 1 : CheckInteger(L, 2, "Progress:advance", "step");
  IWM_CHECK(k >= 0, "Progress:advance: step must be >= 0 (got ", k, ")");
  p->Advance(k, lua_isnoneornil(L, 3) ? "" : CheckString(L, 3, "Progress:advance", "status"));
  return 0;
}
IWM_LUA_FN(l_progress_finish) {
  auto& p = CheckShared<Progress>(L, 1, kProgress, "Progress:finish");
  lua_pushstring(L, p->Finish().c_str());
  return 1;
}
IWM_LUA_FN(l_progress_line) {
  auto& p = CheckShared<Progress>(L, 1, kProgress, "Progress:line");
  lua_pushstring(L, p->Line().c_str());
  return 1;
}
IWM_LUA_FN(l_progress_rate) {
  auto& p = CheckShared<Progress>(L, 1, kProgress, "Progress:rate");
  lua_pushnumber(L, p->Rate());
  return 1;
}

// ---- tensors ----
template <class T>
void StoreAs(double v, void* dst, size_t i, const std::string& ctx) {
  if constexpr (std::is_integral_v<T>) {
    IWM_CHECK(std::isfinite(v) && v == std::floor(v), ctx, ": value ", v,
              " is not an integer (dtype is integral)");
    IWM_CHECK(v >= static_cast<double>(std::numeric_limits<T>::lowest()) &&
                  v <= static_cast<double>(std::numeric_limits<T>::max()),
              ctx, ": value ", v, " out of range for the dtype");
  }
  static_cast<T*>(dst)[i] = static_cast<T>(v);
}

void StoreValue(DType d, double v, void* dst, size_t i, const std::string& ctx) {
  switch (d) {
    case DType::kF32:
      static_cast<float*>(dst)[i] = static_cast<float>(v);
      break;
    case DType::kF64:
      static_cast<double*>(dst)[i] = v;
      break;
    case DType::kF16:
      static_cast<uint16_t*>(dst)[i] = FloatToHalf(static_cast<float>(v));
      break;
    case DType::kU8:
      StoreAs<uint8_t>(v, dst, i, ctx);
      break;
    case DType::kI8:
      StoreAs<int8_t>(v, dst, i, ctx);
      break;
    case DType::kU16:
      StoreAs<uint16_t>(v, dst, i, ctx);
      break;
    case DType::kI16:
      StoreAs<int16_t>(v, dst, i, ctx);
      break;
    case DType::kI32:
      StoreAs<int32_t>(v, dst, i, ctx);
      break;
    case DType::kU32:
      StoreAs<uint32_t>(v, dst, i, ctx);
      break;
    case DType::kI64:
      StoreAs<int64_t>(v, dst, i, ctx);
      break;
    case DType::kU64:
      StoreAs<uint64_t>(v, dst, i, ctx);
      break;
    case DType::kBool:
      IWM_CHECK(v == 0 || v == 1, ctx, ": BOOL values must be 0 or 1 (got ", v, ")");
      static_cast<uint8_t*>(dst)[i] = static_cast<uint8_t>(v);
      break;
    default:
      Fail(ctx, ": dtype ", DTypeName(d), " cannot be written from Lua numbers");
  }
}

void PushValue(lua_State* L, DType d, const void* src, size_t i) {
  switch (d) {
    case DType::kF32:
      lua_pushnumber(L, static_cast<const float*>(src)[i]);
      return;
    case DType::kF64:
      lua_pushnumber(L, static_cast<const double*>(src)[i]);
      return;
    case DType::kF16:
      lua_pushnumber(L, HalfToFloat(static_cast<const uint16_t*>(src)[i]));
      return;
    case DType::kBF16: {
      uint32_t x = static_cast<uint32_t>(static_cast<const uint16_t*>(src)[i]) << 16;
      float f;
      std::memcpy(&f, &x, 4);
      lua_pushnumber(L, f);
      return;
    }
    case DType::kU8:
    case DType::kBool:
      lua_pushinteger(L, static_cast<const uint8_t*>(src)[i]);
      return;
    case DType::kI8:
      lua_pushinteger(L, static_cast<const int8_t*>(src)[i]);
      return;
    case DType::kU16:
      lua_pushinteger(L, static_cast<const uint16_t*>(src)[i]);
      return;
    case DType::kI16:
      lua_pushinteger(L, static_cast<const int16_t*>(src)[i]);
      return;
    case DType::kI32:
      lua_pushinteger(L, static_cast<const int32_t*>(src)[i]);
      return;
    case DType::kU32:
      lua_pushinteger(L, static_cast<const uint32_t*>(src)[i]);
      return;
    case DType::kI64:
      lua_pushinteger(L, static_cast<const int64_t*>(src)[i]);
      return;
    case DType::kU64:
      lua_pushinteger(L, static_cast<lua_Integer>(static_cast<const uint64_t*>(src)[i]));
      return;
  }
}

IWM_LUA_FN(l_save_tensors) {
  const char* fn = "iwm.save_tensors";
  CheckArgCount(L, 2, 3, fn);
  const std::string path = CheckString(L, 1, fn, "path");
  IWM_CHECK(lua_istable(L, 2), fn,
            ": tensors must be a table {name = {dtype=, shape=, data=}} (got ", TypeName(L, 2),
            ")");
  std::map<std::string, std::string> storage;
  TensorMap tensors;
  lua_pushnil(L);
  while (lua_next(L, 2) != 0) {
    IWM_CHECK(lua_type(L, -2) == LUA_TSTRING, fn, ": tensor names must be strings (got ",
              TypeName(L, -2), ")");
    const std::string name = lua_tostring(L, -2);
    const std::string ctx = std::string(fn) + ": tensor '" + name + "'";
    IWM_CHECK(lua_istable(L, -1), ctx, " must be a table {dtype=, shape=, data=} (got ",
              TypeName(L, -1), ")");
    Options o(L, -1, ctx.c_str());
    TensorView v;
    v.dtype = DTypeFromName(o.String("dtype").value_or("F32"), ctx);
    const auto shape_d = *o.NumberArray("shape", true);
    for (double s : shape_d) {
      IWM_CHECK(s >= 0 && s == std::floor(s) && s <= 9007199254740992.0, ctx,
                ": shape entries must be non-negative integers up to 2^53 (got ", s, ")");
      v.shape.push_back(static_cast<int64_t>(s));
    }
    const size_t numel = CheckedByteCount(v.dtype, v.shape, ctx) / DTypeSize(v.dtype);
    std::string& bytes = storage[name];
    o.PushRaw("data");
    if (lua_type(L, -1) == LUA_TSTRING) {
      size_t n;
      const char* s = lua_tolstring(L, -1, &n);
      IWM_CHECK(n == numel * DTypeSize(v.dtype), ctx, ": data string has ", n, " bytes (expected ",
                numel * DTypeSize(v.dtype), " for ", DTypeName(v.dtype), " ", ShapeString(v.shape),
                ")");
      bytes.assign(s, n);
    } else if (lua_type(L, -1) == LUA_TTABLE) {
      const lua_Integer n = luaL_len(L, -1);
      IWM_CHECK(static_cast<size_t>(n) == numel, ctx, ": data has ", n, " values (expected ", numel,
                " for shape ", ShapeString(v.shape), ")");
      bytes.resize(numel * DTypeSize(v.dtype));
      for (size_t i = 0; i < numel; ++i) {
        if (lua_rawgeti(L, -1, static_cast<lua_Integer>(i + 1)) != LUA_TNUMBER)
          Fail(ctx, ": data[", i + 1, "] must be a number (got ", TypeName(L, -1), ")");
        StoreValue(v.dtype, lua_tonumber(L, -1), bytes.data(), i, ctx);
        lua_pop(L, 1);
      }
    } else {
      Fail(ctx, ": 'data' must be a table of numbers or a byte string (got ", TypeName(L, -1), ")");
    }
    lua_pop(L, 1);
    o.Finish();
    v.data = bytes.data();
    tensors[name] = v;
    lua_pop(L, 1);
  }
  Metadata meta;
  if (!lua_isnoneornil(L, 3)) {
    IWM_CHECK(lua_istable(L, 3), fn, ": metadata must be a table of strings (got ", TypeName(L, 3),
              ")");
    lua_pushnil(L);
    while (lua_next(L, 3) != 0) {
      IWM_CHECK(lua_type(L, -2) == LUA_TSTRING && lua_type(L, -1) == LUA_TSTRING, fn,
                ": metadata keys and values must be strings");
      meta[lua_tostring(L, -2)] = lua_tostring(L, -1);
      lua_pop(L, 1);
    }
  }
  SaveSafetensors(path, tensors, meta);
  return 0;
}

IWM_LUA_FN(l_load_tensors) {
  const char* fn = "iwm.load_tensors";
  CheckArgCount(L, 1, 1, fn);
  auto f = SafetensorsFile::Open(CheckString(L, 1, fn, "path"));
  lua_newtable(L);
  for (const auto& [name, v] : f->tensors()) {
    lua_newtable(L);
    lua_pushstring(L, DTypeName(v.dtype));
    lua_setfield(L, -2, "dtype");
    lua_createtable(L, static_cast<int>(v.shape.size()), 0);
    for (size_t i = 0; i < v.shape.size(); ++i) {
      lua_pushinteger(L, v.shape[i]);
      lua_rawseti(L, -2, static_cast<lua_Integer>(i + 1));
    }
    lua_setfield(L, -2, "shape");
    const size_t n = static_cast<size_t>(NumElements(v.shape));
    lua_createtable(L, static_cast<int>(n), 0);
    for (size_t i = 0; i < n; ++i) {
      PushValue(L, v.dtype, v.data, i);
      lua_rawseti(L, -2, static_cast<lua_Integer>(i + 1));
    }
    lua_setfield(L, -2, "data");
    lua_setfield(L, -2, name.c_str());
  }
  lua_newtable(L);
  for (const auto& [k, val] : f->metadata()) {
    lua_pushstring(L, val.c_str());
    lua_setfield(L, -2, k.c_str());
  }
  return 2;
}

// ---- JSON ----
Json ToJson(lua_State* L, int idx, int depth, const std::string& where) {
  IWM_CHECK(depth < 64, "iwm.json.encode: nesting too deep at ", where);
  idx = lua_absindex(L, idx);
  switch (lua_type(L, idx)) {
    case LUA_TNIL:
      return nullptr;
    case LUA_TBOOLEAN:
      return lua_toboolean(L, idx) != 0;
    case LUA_TNUMBER: {
      if (lua_isinteger(L, idx)) return static_cast<int64_t>(lua_tointeger(L, idx));
      const double v = lua_tonumber(L, idx);
      IWM_CHECK(std::isfinite(v), "iwm.json.encode: ", where, " is ", v,
                " (JSON has no NaN or infinity)");
      return v;
    }
    case LUA_TSTRING:
      return std::string(lua_tostring(L, idx));
    case LUA_TTABLE: {
      luaL_checkstack(L, 4, "iwm.json.encode: nesting");
      if (lua_rawequal(L, idx, lua_upvalueindex(1))) return nullptr;  // iwm.json.null
      const lua_Integer n = static_cast<lua_Integer>(lua_rawlen(L, idx));
      size_t count = 0;
      lua_pushnil(L);
      while (lua_next(L, idx) != 0) {
        ++count;
        lua_pop(L, 1);
      }
      if (n > 0 && static_cast<size_t>(n) == count) {
        Json a = Json::array();
        for (lua_Integer i = 1; i <= n; ++i) {
          lua_rawgeti(L, idx, i);
          a.push_back(ToJson(L, -1, depth + 1, where + "[" + std::to_string(i) + "]"));
          lua_pop(L, 1);
        }
        return a;
      }
      Json o = Json::object();
      lua_pushnil(L);
      while (lua_next(L, idx) != 0) {
        std::string key;
        if (lua_type(L, -2) == LUA_TSTRING) {
          key = lua_tostring(L, -2);
        } else if (lua_isinteger(L, -2)) {
          key = std::to_string(lua_tointeger(L, -2));
        } else {
          Fail("iwm.json.encode: ", where, " has a key of type ", TypeName(L, -2),
               " (expected string or integer keys)");
        }
        o[key] = ToJson(L, -1, depth + 1, where + "." + key);
        lua_pop(L, 1);
      }
      return o;
    }
    default:
      Fail("iwm.json.encode: ", where, " is a ", TypeName(L, idx),
           " (expected nil, boolean, number, string or table)");
  }
}

int Indent(lua_State* L, int idx, const char* fn) {
  if (lua_isnoneornil(L, idx)) return -1;
  const int64_t k = CheckInteger(L, idx, fn, "indent");
  IWM_CHECK(k >= 0 && k <= 16, fn, ": indent out of range (got ", k, ", expected 0..16)");
  return static_cast<int>(k);
}

IWM_LUA_FN(l_json_encode) {
  CheckArgCount(L, 1, 2, "iwm.json.encode");
  const int indent = Indent(L, 2, "iwm.json.encode");
  const std::string s = ToJson(L, 1, 0, "value").dump(indent);
  lua_pushlstring(L, s.data(), s.size());
  return 1;
}

IWM_LUA_FN(l_json_decode) {
  CheckArgCount(L, 1, 1, "iwm.json.decode");
  PushJson(L, ParseJson(CheckString(L, 1, "iwm.json.decode", "text"), "iwm.json.decode", "text"),
           lua_upvalueindex(1));
  return 1;
}

IWM_LUA_FN(l_json_read) {
  CheckArgCount(L, 1, 1, "iwm.json.read");
  const std::string path = CheckString(L, 1, "iwm.json.read", "path");
  PushJson(L, ParseJson(ReadFile(path), "iwm.json.read", "'" + path + "'"), lua_upvalueindex(1));
  return 1;
}

IWM_LUA_FN(l_json_write) {
  CheckArgCount(L, 2, 3, "iwm.json.write");
  const std::string path = CheckString(L, 1, "iwm.json.write", "path");
  const int indent = Indent(L, 3, "iwm.json.write");
  WriteFileAtomic(path, ToJson(L, 2, 0, "value").dump(indent < 0 ? 2 : indent) + "\n");
  return 0;
}

IWM_LUA_FN(l_write_file) {
  CheckArgCount(L, 2, 2, "iwm.write_file");
  const std::string path = CheckString(L, 1, "iwm.write_file", "path");
  WriteFileAtomic(path, CheckString(L, 2, "iwm.write_file", "text"));
  return 0;
}

IWM_LUA_FN(l_read_file) {
  CheckArgCount(L, 1, 1, "iwm.read_file");
  const std::string s = ReadFile(CheckString(L, 1, "iwm.read_file", "path"));
  lua_pushlstring(L, s.data(), s.size());
  return 1;
}

const luaL_Reg kJsonFns[] = {{"encode", l_json_encode},
                             {"decode", l_json_decode},
                             {"read", l_json_read},
                             {"write", l_json_write},
                             {nullptr, nullptr}};

const luaL_Reg kProgressMethods[] = {{"update", l_progress_update}, {"advance", l_progress_advance},
                                     {"finish", l_progress_finish}, {"line", l_progress_line},
                                     {"rate", l_progress_rate},     {nullptr, nullptr}};

const luaL_Reg kCoreFns[] = {{"set_seed", l_set_seed},
                             {"seed", l_seed},
                             {"threads", l_threads},
                             {"set_threads", l_set_threads},
                             {"clock", l_clock},
                             {"progress", l_progress},
                             {"save_tensors", l_save_tensors},
                             {"load_tensors", l_load_tensors},
                             {"write_file", l_write_file},
                             {"read_file", l_read_file},
                             {nullptr, nullptr}};
const luaL_Reg kLogFns[] = {{"debug", l_log_debug},         {"info", l_log_info},
                            {"warn", l_log_warn},           {"error", l_log_error},
                            {"set_level", l_log_set_level}, {nullptr, nullptr}};

}  // namespace

void OpenCore(lua_State* L, int iwm_table) {
  RegisterType<Progress>(L, {kProgress, "Progress", kProgressMethods, nullptr});
  OpenArray(L, iwm_table);
  OpenApiDoc(L, iwm_table);
  lua_pushvalue(L, iwm_table);
  SetFunctions(L, kCoreFns);
  lua_pushstring(L, IWM_VERSION);
  lua_setfield(L, -2, "version");
  lua_newtable(L);
  SetFunctions(L, kLogFns);
  lua_setfield(L, -2, "log");
  // iwm.json: its functions share the `null` sentinel as upvalue 1.
  lua_newtable(L);
  lua_newtable(L);
  lua_pushvalue(L, -1);
  lua_setfield(L, -3, "null");
  luaL_setfuncs(L, kJsonFns, 1);
  lua_setfield(L, -2, "json");
  lua_pop(L, 1);
}

}  // namespace iwm::bind
