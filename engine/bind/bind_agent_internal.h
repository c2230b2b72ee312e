// Shared by the iwm.agent binding files (bind_agent.cpp: the module, agents, model, planner
// and point-mass env; bind_agent_planner.cpp: the Lua planner of agent:act). Not a public
// header.
#pragma once

#include <memory>

#include "agent/planner.h"
#include "bind/runtime.h"

namespace iwm::bind::agent_bind {

// A planner that plans in Lua (agent:act's planner option): Plan calls the function at
// stack index fn as fn(model, z, {eval=, t0=}), where model is the value at stack index
// model (the agent's agent.model), z the latents (n tables of latent_dim numbers, one flat
// table when single), t0 n booleans; it must return the actions in the same shape, finite
// and in [-1, 1] (named errors otherwise). Both indices must stay valid while it is used;
// main thread only.
std::unique_ptr<agent::Planner> NewLuaPlanner(lua_State* L, int fn, int model,
                                              const agent::AgentConfig& cfg, bool single);

}  // namespace iwm::bind::agent_bind
