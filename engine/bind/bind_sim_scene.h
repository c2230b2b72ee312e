// The sim module's scene and assembly objects (iwm.sim.Scene, iwm.sim.Assembly), shared by
// bind_sim.cpp (pools take them), bind_sim_demos.cpp and bind_sim_scene.cpp (the schema naming every
// scene value, scene files and overrides; the assemblies). Owner: bind (sim). Lua thread only. Units: those of sim/scene_config.h.
#pragma once

#include <memory>

#include "sim/geometry.h"
#include "sim/robot_spec.h"
#include "sim/scene_config.h"

struct lua_State;

namespace iwm::bind {

inline constexpr const char* kScene = "iwm.sim.Scene";
inline constexpr const char* kAssembly = "iwm.sim.Assembly";
inline constexpr const char* kDemos = "iwm.sim.Demos";  // bind_sim_demos.cpp's
inline constexpr const char* kPool = "iwm.sim.Pool";    // bind_sim.cpp's
#ifdef IWM_HAVE_ASSETS
inline constexpr const char* kAssetsAssembly = "iwm.assets.Assembly";  // bind_assets.cpp's
#endif

struct SceneBox {
  std::shared_ptr<sim::SceneConfig> cfg;
  std::shared_ptr<const sim::RobotSpec> robot;  // loaded once per scene
};

// AutoMate's defaults (the compiled scene) with the robot loaded.
std::shared_ptr<SceneBox> DefaultScene(lua_State* L);

// The simulator's assembly at idx: an iwm.sim.Assembly, or an iwm.assets.Assembly adapted
// (its SDFs built or loaded on first use). Errors name fname.
std::shared_ptr<const sim::ContactAssembly> CheckAssembly(lua_State* L, int idx, const char* fname);

// Registers the Scene and Assembly types, iwm.sim.scene, round_peg and assembly and iwm.sim.scene into the table at sim_table.
void OpenSimScene(lua_State* L, int sim_table);
// Registers the Demos type, iwm.sim.generate_demos and load_demos (bind_sim_demos.cpp).
void OpenSimDemos(lua_State* L, int sim_table);
// pool:reset_records() and pool:replay_resets(records) (bind_sim_records.cpp).
int PoolResetRecords(lua_State* L);
int PoolReplayResets(lua_State* L);

}  // namespace iwm::bind
