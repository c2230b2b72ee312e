// iwm._api_sources(): the leading comment blocks (export lists) of engine/bind/bind_*.cpp and
// lua/iwm/*.lua as they were when this binary was built, {{path, text}, ...}. The text is
// written into api_doc.inc by embed_api.cmake at build time, from the files the document
// docs/lua-api.md is generated from; lua/iwm/api.lua parses it for help() in the REPL.
// iwm._option_keys(): {fname = {key, ...}} of every OptionKeys declared by the bindings
// (runtime.h), sorted, for scripts/lua_api.lua --check.
#include <algorithm>
#include <string>
#include <vector>

#include "bind/modules.h"
#include "bind/runtime.h"

namespace iwm::bind {
namespace {

struct ApiSource {
  const char* path;
  const char* text;
};

const ApiSource kApiSources[] = {
#include "api_doc.inc"
};

int l_api_sources(lua_State* L) {
  const int n = static_cast<int>(sizeof(kApiSources) / sizeof(kApiSources[0]));
  lua_createtable(L, n, 0);
  for (int i = 0; i < n; ++i) {
    lua_createtable(L, 2, 0);
    lua_pushstring(L, kApiSources[i].path);
    lua_rawseti(L, -2, 1);
    lua_pushstring(L, kApiSources[i].text);
    lua_rawseti(L, -2, 2);
    lua_rawseti(L, -2, i + 1);
  }
  return 1;
}

int l_option_keys(lua_State* L) {
  lua_newtable(L);
  for (const OptionKeys* k : DeclaredOptionKeys()) {
    std::vector<std::string> keys = k->keys;
    std::sort(keys.begin(), keys.end());
    lua_createtable(L, static_cast<int>(keys.size()), 0);
    for (size_t i = 0; i < keys.size(); ++i) {
      lua_pushstring(L, keys[i].c_str());
      lua_rawseti(L, -2, static_cast<lua_Integer>(i + 1));
    }
    lua_setfield(L, -2, k->fname);
  }
  return 1;
}

}  // namespace

void OpenApiDoc(lua_State* L, int iwm_table) {
  lua_pushcfunction(L, l_api_sources);
  lua_setfield(L, iwm_table, "_api_sources");
  lua_pushcfunction(L, l_option_keys);
  lua_setfield(L, iwm_table, "_option_keys");
}

}  // namespace iwm::bind
