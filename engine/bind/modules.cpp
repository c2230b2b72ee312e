#include "bind/modules.h"

namespace iwm::bind {

#ifndef IWM_HAVE_DIST
void AbortRanksOnError(int, const std::string&) {}  // built without MPI: always one rank
#endif

std::vector<std::string> BuiltModules() {
  std::vector<std::string> m;
#ifdef IWM_HAVE_DIST
  m.push_back("dist");
#endif
#ifdef IWM_HAVE_NN
  m.push_back("nn");
#endif
#ifdef IWM_HAVE_AGENT
  m.push_back("agent");
#endif
#ifdef IWM_HAVE_ASSETS
  m.push_back("assets");
#endif
#ifdef IWM_HAVE_RENDER
  m.push_back("render");
#endif
#ifdef IWM_HAVE_SIM
  m.push_back("sim");
#endif
  return m;
}

void OpenModules(lua_State* L) {
  lua_newtable(L);
  const int t = lua_gettop(L);
  OpenCore(L, t);
#ifdef IWM_HAVE_DIST
  OpenDist(L, t);
#endif
#ifdef IWM_HAVE_NN
  OpenNn(L, t);
#endif
#ifdef IWM_HAVE_AGENT
  OpenAgent(L, t);
#endif
#ifdef IWM_HAVE_ASSETS
  OpenAssets(L, t);
#endif
#ifdef IWM_HAVE_RENDER
  OpenRender(L, t);
#endif
#ifdef IWM_HAVE_SIM
  OpenSim(L, t);
#endif
  lua_pushvalue(L, t);
  lua_setglobal(L, "iwm");
  luaL_getsubtable(L, LUA_REGISTRYINDEX, LUA_LOADED_TABLE);
  lua_pushvalue(L, t);
  lua_setfield(L, -2, "iwm");
  lua_pop(L, 2);
}

}  // namespace iwm::bind
