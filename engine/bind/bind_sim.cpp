// Lua module iwm.sim (placeholder while the layer is built).
#include "bind/modules.h"
#include "bind/runtime.h"

namespace iwm::bind {
void OpenSim(lua_State* L, int iwm_table) {
  lua_newtable(L);
  lua_setfield(L, iwm_table, "sim");
}
}  // namespace iwm::bind
