// Lua module iwm.agent (in progress).
#include "bind/modules.h"
#include "bind/runtime.h"
namespace iwm::bind {
void OpenAgent(lua_State* L, int iwm_table) {
  lua_newtable(L);
  lua_setfield(L, iwm_table, "agent");
}
}  // namespace iwm::bind
