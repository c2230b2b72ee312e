// Lua module iwm.nn (in progress).
#include "bind/modules.h"
#include "bind/runtime.h"

namespace iwm::bind {
void OpenNn(lua_State* L, int iwm_table) {
  lua_newtable(L);
  lua_setfield(L, iwm_table, "nn");
}
}  // namespace iwm::bind
