// Lua binding runtime: the only place besides bind_*.cpp that sees Lua headers.
// - Guarded(L, body): runs a binding body; a C++ exception becomes a Lua error with its
//   message (Lua's own errors, thrown by the C++ build of Lua, pass through untouched).
// - Typed userdata holding a std::shared_ptr<T>: metatable "iwm.<module>.<Type>" with
//   __index (methods), __gc, __close (drops the object; later use is a named error) and
//   __tostring.
// - Checked readers for numbers, integers, strings, vectors and strict options tables:
//   an unknown key, a wrong type or a missing required key is an error naming the key.
// Lua runs on the main thread only; nothing here is thread-safe.
#pragma once

#include <cmath>
#include <initializer_list>
#include <lua.hpp>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "core/array.h"
#include "core/error.h"
#include "core/json.h"
#include "core/pose.h"

namespace iwm::bind {

// Runs body() and converts a C++ exception into a Lua error. Returns body's result.
template <class F>
int Guarded(lua_State* L, F&& body) {
  std::string message;
  try {
    return body();
  } catch (const std::bad_alloc&) {
    message = "out of memory";
  } catch (const std::exception& e) {
    message = e.what();
  }
  lua_pushstring(L, message.c_str());
  return lua_error(L);
}

// Declares a lua_CFunction whose body is guarded: IWM_LUA_FN(name) { ...; return n; }
#define IWM_LUA_FN(fname)                                            \
  static int fname##_impl(lua_State* L);                             \
  static int fname(lua_State* L) {                                   \
    return ::iwm::bind::Guarded(L, [L] { return fname##_impl(L); }); \
  }                                                                  \
  static int fname##_impl(lua_State* L)

// ---- typed userdata ----
template <class T>
struct Box {
  std::shared_ptr<T> ptr;
};

struct TypeSpec {
  const char* tname;        // metatable name, e.g. "iwm.nn.Tensor"
  const char* display;      // name in messages, e.g. "Tensor"
  const luaL_Reg* methods;  // __index methods (nullptr-terminated)
  const luaL_Reg* meta;     // extra metamethods (__len, __call...), may be nullptr
};

// Creates the metatable once. tostring_fn may be nullptr (then "<display> 0x...").
template <class T>
void RegisterType(lua_State* L, const TypeSpec& spec, lua_CFunction tostring_fn = nullptr);

template <class T>
void PushShared(lua_State* L, std::shared_ptr<T> p, const char* tname) {
  void* mem = lua_newuserdatauv(L, sizeof(Box<T>), 1);
  new (mem) Box<T>{std::move(p)};
  luaL_setmetatable(L, tname);
}

// The object at idx, or a named error if it is of another type or closed.
template <class T>
const std::shared_ptr<T>& CheckShared(lua_State* L, int idx, const char* tname, const char* fname);

// True if the value at idx is a userdata of type tname.
bool IsType(lua_State* L, int idx, const char* tname);

// ---- checked readers (fname names the Lua function in errors) ----
double CheckNumber(lua_State* L, int idx, const char* fname, const char* what);
int64_t CheckInteger(lua_State* L, int idx, const char* fname, const char* what);
std::string CheckString(lua_State* L, int idx, const char* fname, const char* what);
bool CheckBoolean(lua_State* L, int idx, const char* fname, const char* what);
// A table of numbers (array part 1..n), finite unless allow_nonfinite.
std::vector<double> CheckNumberArray(lua_State* L, int idx, const char* fname, const char* what,
                                     bool allow_nonfinite = false);
void CheckArgCount(lua_State* L, int min, int max, const char* fname);
const char* TypeName(lua_State* L, int idx);

// The keys one Lua function's options table accepts, declared once beside its binding as a
// namespace-scope constant (registered at start-up):
//   const OptionKeys kPoolKeys{"iwm.sim.pool", {"assemblies", "scene", "seed", "demos"}};
// Options read against it reject other keys naming these, and reading a key it does not
// declare is an internal error, so the list cannot fall behind the code. iwm._option_keys()
// returns every declaration; scripts/lua_api.lua --check compares them with the {key=, ...}
// tables of the export lists, so docs and bindings cannot disagree either.
struct OptionKeys {
  OptionKeys(const char* fname, std::initializer_list<const char*> keys);
  bool Has(const std::string& key) const;
  const char* fname;
  std::vector<std::string> keys;
};
// Every OptionKeys of the binary, in registration order.
const std::vector<const OptionKeys*>& DeclaredOptionKeys();

// Strict options table at stack index idx (absolute). Read every key you support, then
// call Finish(): it fails on any key nobody read (with `keys`: on any key not declared).
// fname names the function in errors; without it, keys.fname does.
class Options {
 public:
  Options(lua_State* L, int idx, const char* fname, bool optional = false);
  Options(lua_State* L, int idx, const OptionKeys& keys, bool optional = false);
  Options(lua_State* L, int idx, const char* fname, const OptionKeys& keys, bool optional = false);
  bool Has(const char* key);
  std::optional<double> Number(const char* key, bool required = false);
  std::optional<int64_t> Integer(const char* key, bool required = false);
  std::optional<std::string> String(const char* key, bool required = false);
  std::optional<bool> Boolean(const char* key, bool required = false);
  std::optional<std::vector<double>> NumberArray(const char* key, bool required = false);
  // Pushes the raw value of key onto the stack (nil if absent) and marks it read.
  void PushRaw(const char* key);
  void Finish();
  bool present() const { return present_; }

 private:
  int PushField(const char* key, int want_type, const char* type_name, bool required);
  lua_State* L_;
  int idx_;
  const char* fname_;
  const OptionKeys* keys_ = nullptr;
  bool present_;
  std::set<std::string> read_;
};

void PushNumberArray(lua_State* L, const double* data, size_t n);
void PushNumberArray(lua_State* L, const float* data, size_t n);

// ---- iwm.Array (core/array.h) ----
constexpr const char* kArrayType = "iwm.Array";
void PushArray(lua_State* L, std::shared_ptr<FloatArray> a);
// An Array userdata (shared, no copy) or a table of numbers (flat, or a table of equal
// rows, copied into a new array). Non-finite values are an error unless allowed.
std::shared_ptr<FloatArray> ToArray(lua_State* L, int idx, const char* fname, const char* what,
                                    bool allow_nonfinite = false);
bool IsArray(lua_State* L, int idx);

// Pushes a JSON value as Lua: objects -> tables (null members left out), arrays -> arrays,
// null -> nil, or the value at null_idx (e.g. iwm.json.null) when null_idx != 0.
void PushJson(lua_State* L, const Json& j, int null_idx = 0);

// Pushes {p = {x, y, z}, q = {x, y, z, w}} for a pose (quaternion as stored).
void PushPose(lua_State* L, const Pose& X);

// Sets field `name` of the table on top of the stack to a C function.
void SetFunctions(lua_State* L, const luaL_Reg* fns);
// The same into the table at stack index `table` (a module's part adding to its table).
void SetFunctions(lua_State* L, int table, const luaL_Reg* fns);

}  // namespace iwm::bind

#include "bind/runtime_inl.h"
