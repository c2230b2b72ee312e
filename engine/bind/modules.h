// The one registry of Lua modules: OpenModules creates the global table `iwm` (also
// package.loaded.iwm) and opens every module that was built (IWM_HAVE_<LAYER>).
#pragma once

#include <lua.hpp>
#include <string>
#include <vector>

namespace iwm::bind {

void OpenModules(lua_State* L);
// Names of the submodules compiled in, e.g. {"nn", "agent"}.
std::vector<std::string> BuiltModules();

// Per-module openers; each adds its functions to the table at iwm_table.
void OpenCore(lua_State* L, int iwm_table);
void OpenArray(lua_State* L, int iwm_table);   // called by OpenCore
void OpenApiDoc(lua_State* L, int iwm_table);  // called by OpenCore (api_doc.cpp)
#ifdef IWM_HAVE_DIST
void OpenDist(lua_State* L, int iwm_table);  // after OpenCore (uses iwm.json)
#endif

// For the executable's error exits: when this process is one rank of several, prints the
// message and ends the whole job with `code` (MPI_Abort), so that no other rank is left
// waiting for this one in a collective; with one rank it returns and the caller exits.
void AbortRanksOnError(int code, const std::string& message);
#ifdef IWM_HAVE_NN
void OpenNn(lua_State* L, int iwm_table);
#endif
#ifdef IWM_HAVE_AGENT
void OpenAgent(lua_State* L, int iwm_table);
#endif
#ifdef IWM_HAVE_ASSETS
void OpenAssets(lua_State* L, int iwm_table);
#endif
#ifdef IWM_HAVE_RENDER
void OpenRender(lua_State* L, int iwm_table);
#endif
#ifdef IWM_HAVE_SIM
void OpenSim(lua_State* L, int iwm_table);
#endif

}  // namespace iwm::bind
