// iwm._option_keys(): {fname = {key, ...}} of every OptionKeys declared by the bindings
// (runtime.h), sorted, for scripts/lua_api.lua --check.
#include <algorithm>
#include <string>
#include <vector>

#include "bind/modules.h"
#include "bind/runtime.h"

namespace iwm::bind {
namespace {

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
  lua_pushcfunction(L, l_option_keys);
  lua_setfield(L, iwm_table, "_option_keys");
}

}  // namespace iwm::bind
