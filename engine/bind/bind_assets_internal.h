// Shared by the iwm.assets binding files (bind_assets.cpp: the module, meshes, assemblies;
// bind_assets_sdf.cpp: the Sdf methods). Not a public header.
#pragma once

#include <Eigen/Core>

struct lua_State;

namespace iwm::bind::assets_bind {

inline constexpr const char* kMesh = "iwm.assets.Mesh";
inline constexpr const char* kSdf = "iwm.assets.Sdf";

// Pushes {x, y, z}.
void PushVec3(lua_State* L, const Eigen::Vector3d& v);
// Registers the Sdf type and its methods (query, info, check).
void RegisterSdf(lua_State* L);

}  // namespace iwm::bind::assets_bind
