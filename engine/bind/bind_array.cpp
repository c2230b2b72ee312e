// Lua type iwm.Array (core/array.h): float32 batches that bindings pass between modules.
// Exports:
//   iwm.array(values [, shape])      an Array (float32) from a flat table or a table of rows,
//                                    optionally reshaped; iwm.array{shape={...}} is zeros
//   Array:shape()                    the shape as a table
//   Array:size()                     the element count (also #a)
//   Array:get(i)                     element i (flat, 1-based; also a[i])
//   Array:set(i, v)                  sets element i (also a[i] = v)
//   Array:row(r)                     row r (1-based) as a new Array
//   Array:totable()                  the elements as a flat table
//   Array:reshape(shape)             the same data with another shape (in place; returns a)
//   Array:stats()                    {min=, max=, mean=, std=} over all elements
#include <algorithm>
#include <cmath>
#include <cstdio>

#include "bind/modules.h"
#include "bind/runtime.h"
#include "core/array.h"
#include "core/safetensors.h"

namespace iwm::bind {
namespace {

// ---- Array ----
std::vector<int64_t> CheckShapeTable(lua_State* L, int idx, const char* fname) {
  const auto v = CheckNumberArray(L, idx, fname, "shape");
  std::vector<int64_t> shape;
  for (double d : v) {
    IWM_CHECK(d >= 0 && d == std::floor(d) && d < 1e12, fname,
              ": shape entries must be non-negative integers (got ", d, ")");
    shape.push_back(static_cast<int64_t>(d));
  }
  return shape;
}

IWM_LUA_FN(l_array) {
  const char* fn = "iwm.array";
  CheckArgCount(L, 1, 2, fn);
  lua_settop(L, 2);
  std::shared_ptr<FloatArray> a;
  const bool zeros =
      lua_istable(L, 1) && lua_rawlen(L, 1) == 0 && lua_getfield(L, 1, "shape") != LUA_TNIL;
  if (zeros) {
    a = std::make_shared<FloatArray>(CheckShapeTable(L, 3, fn));
  } else {
    auto src = ToArray(L, 1, fn, "values", true);
    a = IsArray(L, 1) ? std::make_shared<FloatArray>(*src) : src;  // always a new array
    if (!lua_isnil(L, 2)) a->Reshape(CheckShapeTable(L, 2, fn), fn);
  }
  PushArray(L, a);
  return 1;
}

const std::shared_ptr<FloatArray>& SelfArray(lua_State* L, const char* fn) {
  return CheckShared<FloatArray>(L, 1, kArrayType, fn);
}

size_t CheckFlatIndex(lua_State* L, int idx, const FloatArray& a, const char* fn) {
  const int64_t i = CheckInteger(L, idx, fn, "index");
  IWM_CHECK(i >= 1 && i <= a.size(), fn, ": index out of range (got ", i, ", expected 1..",
            a.size(), ")");
  return static_cast<size_t>(i - 1);
}

IWM_LUA_FN(l_array_shape) {
  const auto& a = SelfArray(L, "Array:shape");
  lua_createtable(L, static_cast<int>(a->shape.size()), 0);
  for (size_t i = 0; i < a->shape.size(); ++i) {
    lua_pushinteger(L, a->shape[i]);
    lua_rawseti(L, -2, static_cast<lua_Integer>(i + 1));
  }
  return 1;
}
IWM_LUA_FN(l_array_size) {
  lua_pushinteger(L, SelfArray(L, "Array:size")->size());
  return 1;
}
IWM_LUA_FN(l_array_get) {
  CheckArgCount(L, 2, 2, "Array:get");
  const auto& a = SelfArray(L, "Array:get");
  lua_pushnumber(L, a->data[CheckFlatIndex(L, 2, *a, "Array:get")]);
  return 1;
}
IWM_LUA_FN(l_array_set) {
  CheckArgCount(L, 3, 3, "Array:set");
  const auto& a = SelfArray(L, "Array:set");
  const size_t i = CheckFlatIndex(L, 2, *a, "Array:set");
  a->data[i] = static_cast<float>(CheckNumber(L, 3, "Array:set", "value"));
  return 0;
}
IWM_LUA_FN(l_array_row) {
  CheckArgCount(L, 2, 2, "Array:row");
  const auto& a = SelfArray(L, "Array:row");
  const int64_t r = CheckInteger(L, 2, "Array:row", "row");
  IWM_CHECK(a->shape.size() >= 2, "Array:row: the array must have at least 2 dimensions (got ",
            ShapeString(a->shape), ")");
  IWM_CHECK(r >= 1 && r <= a->rows(), "Array:row: row out of range (got ", r, ", expected 1..",
            a->rows(), ")");
  auto out =
      std::make_shared<FloatArray>(std::vector<int64_t>(a->shape.begin() + 1, a->shape.end()));
  std::copy_n(a->data.begin() + (r - 1) * a->cols(), a->cols(), out->data.begin());
  PushArray(L, out);
  return 1;
}
IWM_LUA_FN(l_array_totable) {
  const auto& a = SelfArray(L, "Array:totable");
  PushNumberArray(L, a->data.data(), a->data.size());
  return 1;
}
IWM_LUA_FN(l_array_reshape) {
  CheckArgCount(L, 2, 2, "Array:reshape");
  const auto& a = SelfArray(L, "Array:reshape");
  a->Reshape(CheckShapeTable(L, 2, "Array:reshape"), "Array:reshape");
  lua_settop(L, 1);
  return 1;
}
IWM_LUA_FN(l_array_stats) {
  const auto& a = SelfArray(L, "Array:stats");
  double mn = INFINITY, mx = -INFINITY, sum = 0, sq = 0;
  for (float v : a->data) {
    mn = std::min<double>(mn, v);
    mx = std::max<double>(mx, v);
    sum += v;
  }
  const double n = static_cast<double>(std::max<int64_t>(a->size(), 1));
  const double mean = sum / n;
  for (float v : a->data) sq += (v - mean) * (v - mean);
  lua_createtable(L, 0, 4);
  lua_pushnumber(L, mn);
  lua_setfield(L, -2, "min");
  lua_pushnumber(L, mx);
  lua_setfield(L, -2, "max");
  lua_pushnumber(L, mean);
  lua_setfield(L, -2, "mean");
  lua_pushnumber(L, std::sqrt(sq / n));
  lua_setfield(L, -2, "std");
  return 1;
}
// a[i] reads an element; a.method finds a method.
IWM_LUA_FN(l_array_index) {
  if (lua_type(L, 2) == LUA_TNUMBER) {
    const auto& a = SelfArray(L, "Array[]");
    lua_pushnumber(L, a->data[CheckFlatIndex(L, 2, *a, "Array[]")]);
    return 1;
  }
  luaL_getmetafield(L, 1, "methods");
  lua_pushvalue(L, 2);
  lua_rawget(L, -2);
  return 1;
}
IWM_LUA_FN(l_array_newindex) {
  const auto& a = SelfArray(L, "Array[]=");
  const size_t i = CheckFlatIndex(L, 2, *a, "Array[]=");
  a->data[i] = static_cast<float>(CheckNumber(L, 3, "Array[]=", "value"));
  return 0;
}
IWM_LUA_FN(l_array_len) {
  lua_pushinteger(L, SelfArray(L, "#Array")->size());
  return 1;
}
IWM_LUA_FN(l_array_tostring) {
  auto* box = static_cast<Box<FloatArray>*>(luaL_testudata(L, 1, kArrayType));
  if (!box || !box->ptr) {
    lua_pushstring(L, "iwm.Array (closed)");
    return 1;
  }
  std::string s = "iwm.Array" + ShapeString(box->ptr->shape) + " {";
  const size_t n = std::min<size_t>(box->ptr->data.size(), 8);
  for (size_t i = 0; i < n; ++i) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%s%.6g", i ? ", " : "", box->ptr->data[i]);
    s += buf;
  }
  if (box->ptr->data.size() > n) s += ", ...";
  lua_pushstring(L, (s + "}").c_str());
  return 1;
}

const luaL_Reg kArrayMethods[] = {
    {"shape", l_array_shape},     {"size", l_array_size},   {"get", l_array_get},
    {"set", l_array_set},         {"row", l_array_row},     {"totable", l_array_totable},
    {"reshape", l_array_reshape}, {"stats", l_array_stats}, {nullptr, nullptr}};
const luaL_Reg kArrayMeta[] = {{"__index", l_array_index},
                               {"__newindex", l_array_newindex},
                               {"__len", l_array_len},
                               {nullptr, nullptr}};

}  // namespace

void OpenArray(lua_State* L, int iwm_table) {
  RegisterType<FloatArray>(L, {kArrayType, "iwm.Array", kArrayMethods, kArrayMeta},
                           l_array_tostring);
  // __index is a function (numeric indexing), so methods live in a "methods" field.
  luaL_getmetatable(L, kArrayType);
  lua_newtable(L);
  SetFunctions(L, kArrayMethods);
  lua_pushcfunction(L, detail::CloseBox<FloatArray>);
  lua_setfield(L, -2, "close");
  lua_setfield(L, -2, "methods");
  lua_pop(L, 1);
  lua_pushcfunction(L, l_array);
  lua_setfield(L, iwm_table, "array");
}

}  // namespace iwm::bind
