// Lua module iwm.render (work in progress).
#include "bind/modules.h"
#include "bind/runtime.h"

namespace iwm::bind {
void OpenRender(lua_State* L, int iwm_table) {
  lua_newtable(L);
  lua_setfield(L, iwm_table, "render");
}
}  // namespace iwm::bind
