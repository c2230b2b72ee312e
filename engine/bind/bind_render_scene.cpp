// Lua module iwm.render, part 2: scenes of meshes and mesh primitives. Exports:
//   iwm.render.scene()               an empty Scene
//   iwm.render.mesh(m [, {max_triangles=, name=}])  a prepared Mesh from a Mesh, an
//                                    iwm.assets mesh or {vertices={{x,y,z},...}, faces=
//                                    {{i,j,k},...}} (1-based indices), decimated to the budget
//   iwm.render.box{size=, subdivisions=}          a box Mesh centred at the origin
//   iwm.render.plane{size=, subdivisions=}        a square in z = 0, normal +z
//   iwm.render.cylinder{radius=, height=, segments=}  along z, base at z = 0
//   iwm.render.block_with_hole{size=, hole_radius=, hole_depth=, segments=}  a socket block
//   iwm.render.demo_scene{detail=, plug_gap_m=}  -> Scene, hand_pose: an insertion-like stand-in
//                                    (table, socket, plug, fingers, hand; objects 1..6 in that order)
//   iwm.render.look_at(eye, target, up)  pose {p=, q=} of a camera at eye looking at target
//   scene:add(mesh [, pose [, name]]) -> object index (1-based); mesh as for iwm.render.mesh
//   scene:set_pose(i, pose), scene:pose(i)  object i's pose (1-based)
//   scene:set_visible(i, bool)       hides or shows object i
//   scene:size(), scene:triangles(), scene:name(i)  object count, triangle count, i's name
//   mesh:triangles(), mesh:source_triangles(), mesh:name()  an iwm.render.Mesh's triangle
//                                    counts (drawn, before decimation) and name
#include <cmath>
#include <string>
#include <vector>

#include "bind/bind_render_internal.h"
#include "bind/runtime.h"
#include "core/error.h"
#include "render/demo_scene.h"
#include "render/primitives.h"

namespace iwm::bind::render_bind {
namespace {

using render::RenderMesh;
using render::Scene;

// ---------------------------------------------------------------- meshes

std::shared_ptr<const RenderMesh> MeshFromTable(lua_State* L, int idx, const char* fname,
                                                int max_triangles, const std::string& name) {
  assets::TriMesh m;
  m.name = name.empty() ? "lua mesh" : name;
  auto rows = [&](const char* key, int* count) {
    lua_getfield(L, idx, key);
    IWM_CHECK(lua_istable(L, -1), fname, ": mesh table needs '", key,
              "' as a table of triples (got ", TypeName(L, -1), ")");
    *count = static_cast<int>(luaL_len(L, -1));
  };
  int nv = 0, nf = 0;
  rows("vertices", &nv);
  m.vertices.resize(nv, 3);
  for (int i = 0; i < nv; ++i) {
    lua_rawgeti(L, -1, i + 1);
    m.vertices.row(i) = Vec3(CheckNumberArray(L, -1, fname, "vertex"),
                             std::string(fname) + ": vertex " + std::to_string(i + 1))
                            .transpose();
    lua_pop(L, 1);
  }
  lua_pop(L, 1);
  rows("faces", &nf);
  m.faces.resize(nf, 3);
  for (int f = 0; f < nf; ++f) {
    lua_rawgeti(L, -1, f + 1);
    const std::vector<double> v = CheckNumberArray(L, -1, fname, "face");
    IWM_CHECK(v.size() == 3, fname, ": face ", f + 1, " must have 3 indices (got ", v.size(), ")");
    for (int j = 0; j < 3; ++j) {
      IWM_CHECK(v[j] == std::floor(v[j]) && v[j] >= 1 && v[j] <= nv, fname, ": face ", f + 1,
                " index ", v[j], " is not a vertex (expected 1..", nv, ")");
      m.faces(f, j) = static_cast<int>(v[j]) - 1;
    }
    lua_pop(L, 1);
  }
  lua_pop(L, 1);
  return RenderMesh::Make(m, max_triangles);
}

// Accepts a prepared Mesh, an iwm.assets mesh (through its to_render hook) or a table.
std::shared_ptr<const RenderMesh> CheckMesh(lua_State* L, int idx, const char* fname,
                                            int max_triangles, const std::string& name) {
  idx = lua_absindex(L, idx);
  if (IsType(L, idx, kMesh)) return CheckShared<const RenderMesh>(L, idx, kMesh, fname);
  if (IsType(L, idx, kAssetsMesh)) {
    const auto& m = CheckShared<const assets::TriMesh>(L, idx, kAssetsMesh, fname);
    return RenderMesh::Make(*m, max_triangles);
  }
  if (lua_istable(L, idx)) return MeshFromTable(L, idx, fname, max_triangles, name);
  // Another layer's mesh userdata: it may offer to_render_table() -> {vertices=, faces=}.
  if (lua_isuserdata(L, idx) && luaL_getmetafield(L, idx, "__index") != LUA_TNIL) {
    lua_getfield(L, -1, "to_render_table");
    lua_remove(L, -2);
    if (lua_isfunction(L, -1)) {
      lua_pushvalue(L, idx);
      lua_call(L, 1, 1);
      auto mesh = MeshFromTable(L, lua_gettop(L), fname, max_triangles, name);
      lua_pop(L, 1);
      return mesh;
    }
    lua_pop(L, 1);
  }
  Fail(fname,
       ": expected a mesh (iwm.render.Mesh, an iwm.assets mesh or {vertices=, faces=}), got ",
       TypeName(L, idx));
}

void PushMesh(lua_State* L, std::shared_ptr<const RenderMesh> m) {
  PushShared<const RenderMesh>(L, std::move(m), kMesh);
}

// ---------------------------------------------------------------- scene and meshes

constexpr int kDefaultBudget = 3000;  // as scenes/cameras.lua max_triangles_per_mesh

int ObjectIndex(lua_State* L, int idx, const Scene& s, const char* fn) {
  const int64_t i = CheckInteger(L, idx, fn, "object index");
  IWM_CHECK(i >= 1 && i <= s.size(), fn, ": object index out of range (got ", i, ", expected 1..",
            s.size(), ")");
  return static_cast<int>(i - 1);
}

IWM_LUA_FN(l_scene) {
  CheckArgCount(L, 0, 0, "iwm.render.scene");
  PushShared<Scene>(L, std::make_shared<Scene>(), kScene);
  return 1;
}

IWM_LUA_FN(l_scene_add) {
  const char* fn = "iwm.render.Scene:add";
  CheckArgCount(L, 2, 4, fn);
  Scene& s = *CheckShared<Scene>(L, 1, kScene, fn);
  const std::string name = lua_isnoneornil(L, 4) ? "object " + std::to_string(s.size() + 1)
                                                 : CheckString(L, 4, fn, "name");
  auto mesh = CheckMesh(L, 2, fn, kDefaultBudget, name);
  const Pose X = lua_isnoneornil(L, 3) ? Pose() : CheckPose(L, 3, fn);
  lua_pushinteger(L, s.Add(std::move(mesh), X, name) + 1);
  return 1;
}

IWM_LUA_FN(l_scene_set_pose) {
  const char* fn = "iwm.render.Scene:set_pose";
  CheckArgCount(L, 3, 3, fn);
  Scene& s = *CheckShared<Scene>(L, 1, kScene, fn);
  s.SetPose(ObjectIndex(L, 2, s, fn), CheckPose(L, 3, fn));
  return 0;
}

IWM_LUA_FN(l_scene_pose) {
  const char* fn = "iwm.render.Scene:pose";
  const Scene& s = *CheckShared<Scene>(L, 1, kScene, fn);
  PushPose(L, s.pose(ObjectIndex(L, 2, s, fn)));
  return 1;
}

IWM_LUA_FN(l_scene_set_visible) {
  const char* fn = "iwm.render.Scene:set_visible";
  CheckArgCount(L, 3, 3, fn);
  Scene& s = *CheckShared<Scene>(L, 1, kScene, fn);
  s.SetVisible(ObjectIndex(L, 2, s, fn), CheckBoolean(L, 3, fn, "visible"));
  return 0;
}

IWM_LUA_FN(l_scene_size) {
  lua_pushinteger(L, CheckShared<Scene>(L, 1, kScene, "iwm.render.Scene:size")->size());
  return 1;
}

IWM_LUA_FN(l_scene_triangles) {
  lua_pushinteger(L,
                  CheckShared<Scene>(L, 1, kScene, "iwm.render.Scene:triangles")->num_triangles());
  return 1;
}

IWM_LUA_FN(l_scene_name) {
  const char* fn = "iwm.render.Scene:name";
  const Scene& s = *CheckShared<Scene>(L, 1, kScene, fn);
  lua_pushstring(L, s.name(ObjectIndex(L, 2, s, fn)).c_str());
  return 1;
}

const OptionKeys kMeshKeys{"iwm.render.mesh", {"max_triangles", "name"}};
IWM_LUA_FN(l_mesh) {
  const char* fn = "iwm.render.mesh";
  CheckArgCount(L, 1, 2, fn);
  Options o(L, 2, fn, kMeshKeys, true);
  const int budget = static_cast<int>(o.Integer("max_triangles").value_or(kDefaultBudget));
  IWM_CHECK(budget == 0 || budget >= 4, fn, ": max_triangles must be 0 (no limit) or >= 4 (got ",
            budget, ")");
  const std::string name = o.String("name").value_or("");
  o.Finish();
  if (IsType(L, 1, kMesh)) {
    // Re-prepare an existing mesh under a new budget: rebuild it from its arrays.
    const auto& m = *CheckShared<const RenderMesh>(L, 1, kMesh, fn);
    assets::TriMesh t;
    t.name = name.empty() ? m.name() : name;
    t.vertices.resize(m.num_vertices(), 3);
    for (int i = 0; i < m.num_vertices(); ++i)
      for (int j = 0; j < 3; ++j) t.vertices(i, j) = m.vertices()[3 * i + j];
    t.faces.resize(m.num_triangles(), 3);
    for (int f = 0; f < m.num_triangles(); ++f)
      for (int j = 0; j < 3; ++j) t.faces(f, j) = static_cast<int>(m.indices()[3 * f + j]);
    PushMesh(L, RenderMesh::Make(t, budget));
    return 1;
  }
  PushMesh(L, CheckMesh(L, 1, fn, budget, name));
  return 1;
}

IWM_LUA_FN(l_mesh_triangles) {
  lua_pushinteger(
      L, CheckShared<const RenderMesh>(L, 1, kMesh, "iwm.render.Mesh:triangles")->num_triangles());
  return 1;
}
IWM_LUA_FN(l_mesh_source_triangles) {
  lua_pushinteger(L, CheckShared<const RenderMesh>(L, 1, kMesh, "iwm.render.Mesh:source_triangles")
                         ->source_triangles());
  return 1;
}
IWM_LUA_FN(l_mesh_name) {
  lua_pushstring(
      L, CheckShared<const RenderMesh>(L, 1, kMesh, "iwm.render.Mesh:name")->name().c_str());
  return 1;
}

int PrimitiveSubdiv(Options& o, int def) {
  return static_cast<int>(o.Integer("subdivisions").value_or(def));
}

const OptionKeys kBoxKeys{"iwm.render.box", {"size", "subdivisions"}};
IWM_LUA_FN(l_box) {
  const char* fn = "iwm.render.box";
  Options o(L, 1, fn, kBoxKeys);
  const Eigen::Vector3d size = Vec3(*o.NumberArray("size", true), "iwm.render.box: size");
  const int n = PrimitiveSubdiv(o, 1);
  o.Finish();
  PushMesh(L, RenderMesh::Make(render::MakeBox(size, n), 0));
  return 1;
}

const OptionKeys kPlaneKeys{"iwm.render.plane", {"size", "subdivisions"}};
IWM_LUA_FN(l_plane) {
  const char* fn = "iwm.render.plane";
  Options o(L, 1, fn, kPlaneKeys);
  const auto size = *o.NumberArray("size", true);
  IWM_CHECK(size.size() == 2, fn, ": size must be {x, y} (got ", size.size(), " numbers)");
  const int n = PrimitiveSubdiv(o, 1);
  o.Finish();
  PushMesh(L, RenderMesh::Make(render::MakePlane(size[0], size[1], n), 0));
  return 1;
}

const OptionKeys kCylinderKeys{"iwm.render.cylinder", {"radius", "height", "segments"}};
IWM_LUA_FN(l_cylinder) {
  const char* fn = "iwm.render.cylinder";
  Options o(L, 1, fn, kCylinderKeys);
  const double r = *o.Number("radius", true), h = *o.Number("height", true);
  const int seg = static_cast<int>(o.Integer("segments").value_or(32));
  o.Finish();
  PushMesh(L, RenderMesh::Make(render::MakeCylinder(r, h, seg), 0));
  return 1;
}

const OptionKeys kBlockKeys{"iwm.render.block_with_hole",
                            {"size", "hole_radius", "hole_depth", "segments"}};
IWM_LUA_FN(l_block_with_hole) {
  const char* fn = "iwm.render.block_with_hole";
  Options o(L, 1, fn, kBlockKeys);
  const Eigen::Vector3d size =
      Vec3(*o.NumberArray("size", true), "iwm.render.block_with_hole: size");
  const double r = *o.Number("hole_radius", true), d = *o.Number("hole_depth", true);
  const int seg = static_cast<int>(o.Integer("segments").value_or(48));
  o.Finish();
  PushMesh(L, RenderMesh::Make(render::MakeBlockWithHole(size, r, d, seg), 0));
  return 1;
}

const OptionKeys kDemoSceneKeys{"iwm.render.demo_scene", {"detail", "plug_gap_m"}};
IWM_LUA_FN(l_demo_scene) {
  const char* fn = "iwm.render.demo_scene";
  CheckArgCount(L, 0, 1, fn);
  Options o(L, 1, fn, kDemoSceneKeys, true);
  render::DemoSceneOptions d;
  if (auto v = o.Integer("detail")) d.detail = static_cast<int>(*v);
  if (auto v = o.Number("plug_gap_m")) d.plug_gap_m = *v;
  o.Finish();
  render::DemoScene s = render::MakeInsertionDemoScene(d);
  PushShared<Scene>(L, std::make_shared<Scene>(std::move(s.scene)), kScene);
  PushPose(L, s.X_WH);
  return 2;
}

IWM_LUA_FN(l_look_at) {
  const char* fn = "iwm.render.look_at";
  CheckArgCount(L, 2, 3, fn);
  const Eigen::Vector3d up =
      lua_isnoneornil(L, 3) ? Eigen::Vector3d(0, 0, 1) : CheckVec3(L, 3, fn, "up");
  PushPose(L, render::LookAt(CheckVec3(L, 1, fn, "eye"), CheckVec3(L, 2, fn, "target"), up));
  return 1;
}

const luaL_Reg kSceneMethods[] = {{"add", l_scene_add},   {"set_pose", l_scene_set_pose},
                                  {"pose", l_scene_pose}, {"set_visible", l_scene_set_visible},
                                  {"size", l_scene_size}, {"triangles", l_scene_triangles},
                                  {"name", l_scene_name}, {nullptr, nullptr}};
const luaL_Reg kSceneMeta[] = {{"__len", l_scene_size}, {nullptr, nullptr}};
const luaL_Reg kMeshMethods[] = {{"triangles", l_mesh_triangles},
                                 {"source_triangles", l_mesh_source_triangles},
                                 {"name", l_mesh_name},
                                 {nullptr, nullptr}};
const luaL_Reg kSceneFns[] = {{"scene", l_scene},       {"mesh", l_mesh},
                              {"box", l_box},           {"plane", l_plane},
                              {"cylinder", l_cylinder}, {"block_with_hole", l_block_with_hole},
                              {"look_at", l_look_at},   {"demo_scene", l_demo_scene},
                              {nullptr, nullptr}};

}  // namespace

void OpenRenderScene(lua_State* L, int module_idx) {
  RegisterType<Scene>(L, {kScene, "Scene", kSceneMethods, kSceneMeta});
  RegisterType<const RenderMesh>(L, {kMesh, "Mesh", kMeshMethods, nullptr});
  lua_pushvalue(L, module_idx);
  SetFunctions(L, kSceneFns);
  lua_pop(L, 1);
}

}  // namespace iwm::bind::render_bind
