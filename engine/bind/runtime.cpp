#include "bind/runtime.h"

#include <cstring>

namespace iwm::bind {

namespace detail {
int DefaultToString(lua_State* L) {
  lua_getmetatable(L, 1);
  lua_getfield(L, -1, "__name");
  const char* name = lua_tostring(L, -1);
  auto* box = static_cast<Box<void>*>(lua_touserdata(L, 1));
  if (box && !box->ptr)
    lua_pushfstring(L, "%s (closed)", name ? name : "object");
  else
    lua_pushfstring(L, "%s: %p", name ? name : "object", lua_touserdata(L, 1));
  return 1;
}
}  // namespace detail

const char* TypeName(lua_State* L, int idx) {
  if (luaL_getmetafield(L, idx, "__name") == LUA_TSTRING) {
    const char* n = lua_tostring(L, -1);
    lua_pop(L, 1);
    return n;  // interned in the metatable, stays valid
  }
  return luaL_typename(L, idx);
}

bool IsType(lua_State* L, int idx, const char* tname) {
  return luaL_testudata(L, idx, tname) != nullptr;
}

void CheckArgCount(lua_State* L, int min, int max, const char* fname) {
  const int n = lua_gettop(L);
  if (n < min || n > max) {
    if (min == max) Fail(fname, ": wrong number of arguments (got ", n, ", expected ", min, ")");
    Fail(fname, ": wrong number of arguments (got ", n, ", expected ", min, " to ", max, ")");
  }
}

double CheckNumber(lua_State* L, int idx, const char* fname, const char* what) {
  if (lua_type(L, idx) != LUA_TNUMBER)
    Fail(fname, ": ", what, " must be a number (got ", TypeName(L, idx), ")");
  const double v = lua_tonumber(L, idx);
  if (!std::isfinite(v)) Fail(fname, ": ", what, " must be finite (got ", v, ")");
  return v;
}

int64_t CheckInteger(lua_State* L, int idx, const char* fname, const char* what) {
  if (lua_type(L, idx) != LUA_TNUMBER)
    Fail(fname, ": ", what, " must be an integer (got ", TypeName(L, idx), ")");
  int isnum = 0;
  const lua_Integer v = lua_tointegerx(L, idx, &isnum);
  if (!isnum) Fail(fname, ": ", what, " must be an integer (got ", lua_tonumber(L, idx), ")");
  return v;
}

std::string CheckString(lua_State* L, int idx, const char* fname, const char* what) {
  if (lua_type(L, idx) != LUA_TSTRING)
    Fail(fname, ": ", what, " must be a string (got ", TypeName(L, idx), ")");
  size_t n = 0;
  const char* s = lua_tolstring(L, idx, &n);
  return std::string(s, n);
}

bool CheckBoolean(lua_State* L, int idx, const char* fname, const char* what) {
  if (lua_type(L, idx) != LUA_TBOOLEAN)
    Fail(fname, ": ", what, " must be a boolean (got ", TypeName(L, idx), ")");
  return lua_toboolean(L, idx) != 0;
}

std::vector<double> CheckNumberArray(lua_State* L, int idx, const char* fname, const char* what,
                                     bool allow_nonfinite) {
  idx = lua_absindex(L, idx);
  if (lua_type(L, idx) != LUA_TTABLE)
    Fail(fname, ": ", what, " must be a table of numbers (got ", TypeName(L, idx), ")");
  const lua_Integer n = luaL_len(L, idx);
  std::vector<double> out(static_cast<size_t>(n));
  for (lua_Integer i = 1; i <= n; ++i) {
    if (lua_rawgeti(L, idx, i) != LUA_TNUMBER) {
      const char* tn = TypeName(L, -1);
      lua_pop(L, 1);
      Fail(fname, ": ", what, "[", i, "] must be a number (got ", tn, ")");
    }
    const double v = lua_tonumber(L, -1);
    lua_pop(L, 1);
    if (!allow_nonfinite && !std::isfinite(v))
      Fail(fname, ": ", what, "[", i, "] must be finite (got ", v, ")");
    out[static_cast<size_t>(i - 1)] = v;
  }
  return out;
}

namespace {
std::vector<const OptionKeys*>& OptionKeysRegistry() {
  static std::vector<const OptionKeys*> registry;
  return registry;
}
}  // namespace

OptionKeys::OptionKeys(const char* fname_in, std::initializer_list<const char*> keys_in)
    : fname(fname_in), keys(keys_in.begin(), keys_in.end()) {
  OptionKeysRegistry().push_back(this);
}

bool OptionKeys::Has(const std::string& key) const {
  for (const auto& k : keys)
    if (k == key) return true;
  return false;
}

const std::vector<const OptionKeys*>& DeclaredOptionKeys() { return OptionKeysRegistry(); }

Options::Options(lua_State* L, int idx, const char* fname, bool optional)
    : L_(L), idx_(lua_absindex(L, idx)), fname_(fname) {
  const int t = lua_type(L, idx_);
  present_ = t == LUA_TTABLE;
  if (!present_ && !(optional && t == LUA_TNONE) && !(optional && t == LUA_TNIL))
    Fail(fname, ": options must be a table (got ", TypeName(L, idx_), ")");
}

Options::Options(lua_State* L, int idx, const OptionKeys& keys, bool optional)
    : Options(L, idx, keys.fname, keys, optional) {}

Options::Options(lua_State* L, int idx, const char* fname, const OptionKeys& keys, bool optional)
    : Options(L, idx, fname, optional) {
  keys_ = &keys;
}

bool Options::Has(const char* key) {
  if (keys_ && !keys_->Has(key))
    Fail(fname_, ": internal error: the binding asks for option '", key,
         "', which its OptionKeys do not declare");
  if (!present_) return false;
  lua_getfield(L_, idx_, key);
  const bool has = !lua_isnil(L_, -1);
  lua_pop(L_, 1);
  return has;
}

int Options::PushField(const char* key, int want_type, const char* type_name, bool required) {
  if (keys_ && !keys_->Has(key))
    Fail(fname_, ": internal error: the binding reads option '", key,
         "', which its OptionKeys do not declare");
  read_.insert(key);
  if (!present_) {
    if (required) Fail(fname_, ": missing required option '", key, "'");
    lua_pushnil(L_);
    return LUA_TNIL;
  }
  const int t = lua_getfield(L_, idx_, key);
  if (t == LUA_TNIL) {
    if (required) Fail(fname_, ": missing required option '", key, "'");
    return t;
  }
  if (want_type != LUA_TNONE && t != want_type) {
    const char* got = TypeName(L_, -1);
    Fail(fname_, ": option '", key, "' must be a ", type_name, " (got ", got, ")");
  }
  return t;
}

std::optional<double> Options::Number(const char* key, bool required) {
  std::optional<double> r;
  if (PushField(key, LUA_TNUMBER, "number", required) != LUA_TNIL) {
    r = lua_tonumber(L_, -1);
    if (!std::isfinite(*r)) Fail(fname_, ": option '", key, "' must be finite (got ", *r, ")");
  }
  lua_pop(L_, 1);
  return r;
}

std::optional<int64_t> Options::Integer(const char* key, bool required) {
  std::optional<int64_t> r;
  if (PushField(key, LUA_TNUMBER, "integer", required) != LUA_TNIL) {
    int isnum = 0;
    const lua_Integer v = lua_tointegerx(L_, -1, &isnum);
    if (!isnum)
      Fail(fname_, ": option '", key, "' must be an integer (got ", lua_tonumber(L_, -1), ")");
    r = v;
  }
  lua_pop(L_, 1);
  return r;
}

std::optional<std::string> Options::String(const char* key, bool required) {
  std::optional<std::string> r;
  if (PushField(key, LUA_TSTRING, "string", required) != LUA_TNIL) {
    size_t n;
    const char* s = lua_tolstring(L_, -1, &n);
    r = std::string(s, n);
  }
  lua_pop(L_, 1);
  return r;
}

std::optional<bool> Options::Boolean(const char* key, bool required) {
  std::optional<bool> r;
  if (PushField(key, LUA_TBOOLEAN, "boolean", required) != LUA_TNIL) r = lua_toboolean(L_, -1);
  lua_pop(L_, 1);
  return r;
}

std::optional<std::vector<double>> Options::NumberArray(const char* key, bool required) {
  std::optional<std::vector<double>> r;
  if (PushField(key, LUA_TTABLE, "table of numbers", required) != LUA_TNIL) {
    const std::string what = std::string("option '") + key + "'";
    r = CheckNumberArray(L_, -1, fname_, what.c_str());
  }
  lua_pop(L_, 1);
  return r;
}

void Options::PushRaw(const char* key) { PushField(key, LUA_TNONE, "", false); }

void Options::Finish() {
  if (!present_) return;
  lua_pushnil(L_);
  while (lua_next(L_, idx_) != 0) {
    lua_pop(L_, 1);
    if (lua_type(L_, -1) != LUA_TSTRING) {
      lua_pop(L_, 1);
      Fail(fname_, ": options must have string keys only");
    }
    const std::string key = lua_tostring(L_, -1);
    if (keys_ ? !keys_->Has(key) : !read_.count(key)) {
      lua_pop(L_, 1);
      std::string known;
      if (keys_) {
        std::set<std::string> sorted(keys_->keys.begin(), keys_->keys.end());
        for (const auto& k : sorted) known += (known.empty() ? "" : ", ") + k;
      } else {
        for (const auto& k : read_) known += (known.empty() ? "" : ", ") + k;
      }
      Fail(fname_, ": unknown option '", key, "' (expected one of: ", known, ")");
    }
  }
}

void PushNumberArray(lua_State* L, const double* data, size_t n) {
  lua_createtable(L, static_cast<int>(n), 0);
  for (size_t i = 0; i < n; ++i) {
    lua_pushnumber(L, data[i]);
    lua_rawseti(L, -2, static_cast<lua_Integer>(i + 1));
  }
}

void PushNumberArray(lua_State* L, const float* data, size_t n) {
  lua_createtable(L, static_cast<int>(n), 0);
  for (size_t i = 0; i < n; ++i) {
    lua_pushnumber(L, data[i]);
    lua_rawseti(L, -2, static_cast<lua_Integer>(i + 1));
  }
}

void SetFunctions(lua_State* L, const luaL_Reg* fns) { luaL_setfuncs(L, fns, 0); }

void SetFunctions(lua_State* L, int table, const luaL_Reg* fns) {
  table = lua_absindex(L, table);
  for (const luaL_Reg* f = fns; f->name; ++f) {
    lua_pushcfunction(L, f->func);
    lua_setfield(L, table, f->name);
  }
}

}  // namespace iwm::bind

namespace iwm::bind {

void PushArray(lua_State* L, std::shared_ptr<FloatArray> a) {
  PushShared(L, std::move(a), kArrayType);
}

bool IsArray(lua_State* L, int idx) { return IsType(L, idx, kArrayType); }

std::shared_ptr<FloatArray> ToArray(lua_State* L, int idx, const char* fname, const char* what,
                                    bool allow_nonfinite) {
  idx = lua_absindex(L, idx);
  if (IsArray(L, idx)) {
    auto a = CheckShared<FloatArray>(L, idx, kArrayType, fname);
    if (!allow_nonfinite) a->CheckFinite(fname, what);
    return a;
  }
  if (lua_type(L, idx) != LUA_TTABLE)
    Fail(fname, ": ", what, " must be an iwm.Array or a table of numbers (got ", TypeName(L, idx),
         ")");
  const lua_Integer n = luaL_len(L, idx);
  auto a = std::make_shared<FloatArray>();
  if (n > 0 && lua_rawgeti(L, idx, 1) == LUA_TTABLE) {
    // A table of rows.
    const lua_Integer cols = luaL_len(L, -1);
    lua_pop(L, 1);
    a->shape = {n, cols};
    a->data.resize(static_cast<size_t>(n * cols));
    for (lua_Integer r = 1; r <= n; ++r) {
      if (lua_rawgeti(L, idx, r) != LUA_TTABLE || luaL_len(L, -1) != cols) {
        lua_pop(L, 1);
        Fail(fname, ": ", what, "[", r, "] must be a row of ", cols, " numbers");
      }
      for (lua_Integer c = 1; c <= cols; ++c) {
        if (lua_rawgeti(L, -1, c) != LUA_TNUMBER)
          Fail(fname, ": ", what, "[", r, "][", c, "] must be a number (got ", TypeName(L, -1),
               ")");
        a->data[static_cast<size_t>((r - 1) * cols + (c - 1))] =
            static_cast<float>(lua_tonumber(L, -1));
        lua_pop(L, 1);
      }
      lua_pop(L, 1);
    }
  } else {
    if (n > 0) lua_pop(L, 1);
    const auto v = CheckNumberArray(L, idx, fname, what, true);
    a->shape = {static_cast<int64_t>(v.size())};
    a->data.assign(v.begin(), v.end());
  }
  if (!allow_nonfinite) a->CheckFinite(fname, what);
  return a;
}

void PushJson(lua_State* L, const Json& j, int null_idx) {
  luaL_checkstack(L, 4, "json nesting");
  switch (j.type()) {
    case Json::value_t::null:
      if (null_idx != 0)
        lua_pushvalue(L, null_idx);
      else
        lua_pushnil(L);
      return;
    case Json::value_t::boolean:
      lua_pushboolean(L, j.get<bool>());
      return;
    case Json::value_t::number_integer:
      lua_pushinteger(L, j.get<int64_t>());
      return;
    case Json::value_t::number_unsigned:
      lua_pushinteger(L, static_cast<lua_Integer>(j.get<uint64_t>()));
      return;
    case Json::value_t::number_float:
      lua_pushnumber(L, j.get<double>());
      return;
    case Json::value_t::string:
      lua_pushstring(L, j.get_ref<const std::string&>().c_str());
      return;
    case Json::value_t::array: {
      lua_createtable(L, static_cast<int>(j.size()), 0);
      lua_Integer i = 1;
      for (const auto& e : j) {
        PushJson(L, e, null_idx);
        lua_rawseti(L, -2, i++);
      }
      return;
    }
    case Json::value_t::object: {
      lua_createtable(L, 0, static_cast<int>(j.size()));
      for (auto it = j.begin(); it != j.end(); ++it) {
        if (it->is_null()) continue;
        PushJson(L, *it, null_idx);
        lua_setfield(L, -2, it.key().c_str());
      }
      return;
    }
    default:
      lua_pushnil(L);
      return;
  }
}

void PushPose(lua_State* L, const Pose& X) {
  lua_createtable(L, 0, 2);
  PushNumberArray(L, X.p.data(), 3);
  lua_setfield(L, -2, "p");
  const double q[4] = {X.q.x(), X.q.y(), X.q.z(), X.q.w()};
  PushNumberArray(L, q, 4);
  lua_setfield(L, -2, "q");
}

}  // namespace iwm::bind
