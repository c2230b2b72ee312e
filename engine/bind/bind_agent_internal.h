// Shared by the iwm.agent binding files (bind_agent.cpp: the module, agents, model, planner;
// bind_agent_planner.cpp: the Lua planner of agent:act; bind_agent_point_mass.cpp: the
// point-mass test env). Not a public header.
#pragma once

#include <memory>
#include <vector>

#include "agent/planner.h"
#include "bind/runtime.h"

namespace iwm::bind::agent_bind {

// Reads a rows x cols matrix from a table of tables, a flat table (single row if its length
// is cols), an iwm.Array or a float32 byte string. Returns rows; *single is true for a flat
// one-row table.
int ReadRows(lua_State* L, int idx, const char* fname, const char* what, int cols,
             std::vector<float>* out, bool* single = nullptr, bool allow_nan = false);
// Pushes rows x cols floats as n tables of cols numbers (one flat table when single).
void PushRows(lua_State* L, const float* data, int rows, int cols, bool single);
// Registers the PointMass type and iwm.agent.point_mass into the table at agent_table.
void OpenPointMass(lua_State* L, int agent_table);

// A planner that plans in Lua (agent:act's planner option): Plan calls the function at
// stack index fn as fn(model, z, {eval=, t0=}), where model is the value at stack index
// model (the agent's agent.model), z the latents (n tables of latent_dim numbers, one flat
// table when single), t0 n booleans; it must return the actions in the same shape, finite
// and in [-1, 1] (named errors otherwise). Both indices must stay valid while it is used;
// main thread only.
std::unique_ptr<agent::Planner> NewLuaPlanner(lua_State* L, int fn, int model,
                                              const agent::AgentConfig& cfg, bool single);

}  // namespace iwm::bind::agent_bind
