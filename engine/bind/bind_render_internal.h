// Shared by the iwm.render binding files (bind_render.cpp: module, cameras, scene file;
// bind_render_scene.cpp: scenes, meshes, primitives; bind_render_images.cpp: depth images,
// their writers and the recorder). Not a public header: other layers' bindings take a camera
// with CheckShared<render::DepthCamera>(L, i, kRenderCamera, fname).
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "bind/runtime.h"
#include "core/pose.h"
#include "render/camera.h"
#include "render/image_io.h"

namespace iwm::bind::render_bind {

inline constexpr const char* kCamera = "iwm.render.Camera";
inline constexpr const char* kScene = "iwm.render.Scene";
inline constexpr const char* kMesh = "iwm.render.Mesh";
inline constexpr const char* kImage = "iwm.render.DepthImage";
inline constexpr const char* kRecorder = "iwm.render.Recorder";
inline constexpr const char* kAssetsMesh =
    "iwm.assets.Mesh";  // bind_assets.cpp: shared_ptr<const TriMesh>

Eigen::Vector3d Vec3(const std::vector<double>& v, const std::string& what);
Eigen::Vector3d CheckVec3(lua_State* L, int idx, const char* fname, const char* what);
// {p=, q=} (q optional, x y z w) or {x, y, z [, qx, qy, qz, qw]}.
Pose CheckPose(lua_State* L, int idx, const char* fname);
render::DepthImage& CheckImage(lua_State* L, int idx, const char* fname);
void PushImage(lua_State* L, render::DepthImage img);

// Each file registers its types and adds its functions to the iwm.render table at module_idx.
void OpenRenderScene(lua_State* L, int module_idx);
void OpenRenderImages(lua_State* L, int module_idx);

}  // namespace iwm::bind::render_bind
