// Template part of runtime.h.
#pragma once

namespace iwm::bind {

namespace detail {
template <class T>
int GcBox(lua_State* L) {
  auto* box = static_cast<Box<T>*>(lua_touserdata(L, 1));
  if (box) box->~Box<T>();
  return 0;
}
template <class T>
int CloseBox(lua_State* L) {
  auto* box = static_cast<Box<T>*>(lua_touserdata(L, 1));
  if (box) box->ptr.reset();
  return 0;
}
int DefaultToString(lua_State* L);
}  // namespace detail

template <class T>
void RegisterType(lua_State* L, const TypeSpec& spec, lua_CFunction tostring_fn) {
  if (luaL_newmetatable(L, spec.tname) == 0) {
    lua_pop(L, 1);
    return;
  }
  lua_pushstring(L, spec.display);
  lua_setfield(L, -2, "__name");
  lua_pushcfunction(L, detail::GcBox<T>);
  lua_setfield(L, -2, "__gc");
  lua_pushcfunction(L, detail::CloseBox<T>);
  lua_setfield(L, -2, "__close");
  lua_pushcfunction(L, tostring_fn ? tostring_fn : detail::DefaultToString);
  lua_setfield(L, -2, "__tostring");
  if (spec.meta) luaL_setfuncs(L, spec.meta, 0);
  lua_getfield(L, -1, "__index");
  const bool has_index = !lua_isnil(L, -1);
  lua_pop(L, 1);
  if (!has_index) {
    lua_newtable(L);
    if (spec.methods) luaL_setfuncs(L, spec.methods, 0);
    lua_pushcfunction(L, detail::CloseBox<T>);
    lua_setfield(L, -2, "close");
    lua_setfield(L, -2, "__index");
  }
  lua_pop(L, 1);
}

template <class T>
const std::shared_ptr<T>& CheckShared(lua_State* L, int idx, const char* tname, const char* fname) {
  auto* box = static_cast<Box<T>*>(luaL_testudata(L, idx, tname));
  if (!box) {
    Fail(fname, ": argument ", idx, " must be a ", tname, " (got ", TypeName(L, idx), ")");
  }
  if (!box->ptr) Fail(fname, ": the ", tname, " was closed");
  return box->ptr;
}

}  // namespace iwm::bind
