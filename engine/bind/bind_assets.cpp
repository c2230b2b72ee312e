// Lua module iwm.assets: meshes, signed distance fields, assemblies, loaders, generator. Exports:
// (the Sdf methods: bind_assets_sdf.cpp)
//   iwm.assets.load_mesh(path [, scale])      Mesh from an OBJ, STL or PLY file (metres * scale)
//   iwm.assets.mesh{vertices=, faces=, name=} Mesh from tables ({{x,y,z},...}, {{i,j,k},...}, 1-based)
//   iwm.assets.load_automate(dir [, ids])     list of Assembly from an AutoMate-layout directory
//   iwm.assets.automate_ids(dir)              sorted ids found under dir/mesh
//   iwm.assets.generate{seed=, count=, dir=, first_id=, families=, min_clearance=, max_clearance=,
//                       min_size=, max_size=, chamfer=}   generates assemblies into dir (our format)
//   iwm.assets.load(dir [, ids])              list of Assembly from a directory in our format
//   iwm.assets.default_set([ids])             the default generated set (made on first use, cached)
//   iwm.assets.default_set_dir()              where the default set lives
//   iwm.assets.families()                     generator family names
//   iwm.assets.split(ids)                     train, test (sorted; test = the last 10)
//   iwm.assets.sdf(mesh [, {voxel=, gap=, band=, cache=, threads=}])   Sdf of a mesh (cache: a directory; threads=1: one core)
//   iwm.assets.measure_clearance(plug, socket)    minimum gap (m) above the seat, negative if overlapping
//   mesh:validate()                           report {ok, clean, watertight, errors={{code,message,count}}, warnings=...}
//   mesh:repaired()                           repaired copy, report
//   mesh:save(path)                           writes .obj, .stl or .ply
//   mesh:info()                               {name, vertices, faces, bbox_lo, bbox_hi, area, volume}
//   mesh:mass_properties(density)             {mass, volume, com={x,y,z}, inertia={{...},{...},{...}}}
//   mesh:sample(n [, {seed=, edge_spacing=, edge_angle=}])  points {{x,y,z}...}, normals {{...}...}
//   mesh:vertices() / mesh:faces()            tables (faces 1-based)
//   assembly:info()                           table: id, source, family, grasp, distances, clearance, meshes
//   assembly:plug() / assembly:socket()       Mesh
//   assembly:build_sdfs([{voxel=, gap=, band=, cache=, threads=}])   builds (or loads cached)
//                                    plug and socket SDFs (options as for iwm.assets.sdf)
//   assembly:socket_sdf() / assembly:plug_sdf()   Sdf (after build_sdfs)
//   assembly:measure()                        recomputes clearance and geometric disassembly distance
#include <cmath>
#include <memory>

#include "assets/assembly.h"
#include "assets/assembly_io.h"
#include "assets/automate.h"
#include "assets/generator.h"
#include "assets/mesh_io.h"
#include "assets/mesh_props.h"
#include "assets/mesh_validate.h"
#include "assets/sampling.h"
#include "assets/sdf.h"
#include "bind/bind_assets_internal.h"
#include "bind/modules.h"
#include "bind/runtime.h"
#include "core/rng.h"

namespace iwm::bind {
namespace assets_bind {

void PushVec3(lua_State* L, const Eigen::Vector3d& v) {
  lua_createtable(L, 3, 0);
  for (int k = 0; k < 3; ++k) {
    lua_pushnumber(L, v[k]);
    lua_rawseti(L, -2, k + 1);
  }
}

}  // namespace assets_bind

namespace {

using assets::Assembly;
using assets::Sdf;
using assets::TriMesh;
constexpr const char* kAssembly = "iwm.assets.Assembly";
using assets_bind::kMesh;
using assets_bind::kSdf;
using assets_bind::PushVec3;
using assets_bind::RegisterSdf;

void PushMesh(lua_State* L, std::shared_ptr<const TriMesh> m) {
  PushShared(L, std::move(m), kMesh);
}

std::vector<std::string> CheckIds(lua_State* L, int idx, const char* fname) {
  std::vector<std::string> ids;
  if (lua_isnoneornil(L, idx)) return ids;
  luaL_checktype(L, idx, LUA_TTABLE);
  const lua_Integer n = luaL_len(L, idx);
  for (lua_Integer i = 1; i <= n; ++i) {
    lua_rawgeti(L, idx, i);
    std::string id;
    if (lua_type(L, -1) == LUA_TSTRING) {
      id = lua_tostring(L, -1);
    } else if (lua_isinteger(L, -1)) {
      char buf[16];
      std::snprintf(buf, sizeof buf, "%05lld", static_cast<long long>(lua_tointeger(L, -1)));
      id = buf;
    } else {
      const char* tn = TypeName(L, -1);
      lua_pop(L, 1);
      Fail(fname, ": ids[", i, "] must be a string like \"00015\" (got ", tn, ")");
    }
    lua_pop(L, 1);
    assets::CheckId(id, fname);
    ids.push_back(id);
  }
  return ids;
}

void PushAssemblies(lua_State* L, std::vector<Assembly>&& list) {
  lua_createtable(L, static_cast<int>(list.size()), 0);
  for (size_t i = 0; i < list.size(); ++i) {
    PushShared(L, std::make_shared<Assembly>(std::move(list[i])), kAssembly);
    lua_rawseti(L, -2, static_cast<lua_Integer>(i + 1));
  }
}

void PushReport(lua_State* L, const assets::ValidationReport& r) {
  lua_newtable(L);
  lua_pushboolean(L, r.ok());
  lua_setfield(L, -2, "ok");
  lua_pushboolean(L, r.clean());
  lua_setfield(L, -2, "clean");
  lua_pushboolean(L, r.watertight());
  lua_setfield(L, -2, "watertight");
  lua_pushinteger(L, r.components);
  lua_setfield(L, -2, "pieces");
  lua_pushnumber(L, r.volume);
  lua_setfield(L, -2, "volume");
  for (const auto& [name, list] :
       {std::pair{"errors", &r.errors}, std::pair{"warnings", &r.warnings}}) {
    lua_createtable(L, static_cast<int>(list->size()), 0);
    int i = 1;
    for (const auto& issue : *list) {
      lua_newtable(L);
      lua_pushstring(L, issue.code.c_str());
      lua_setfield(L, -2, "code");
      lua_pushstring(L, issue.message.c_str());
      lua_setfield(L, -2, "message");
      lua_pushinteger(L, issue.count);
      lua_setfield(L, -2, "count");
      lua_pushboolean(L, issue.repaired);
      lua_setfield(L, -2, "repaired");
      lua_rawseti(L, -2, i++);
    }
    lua_setfield(L, -2, name);
  }
  lua_pushstring(L, r.Summary().c_str());
  lua_setfield(L, -2, "summary");
}

// iwm.assets.sdf and assembly:build_sdfs read the same options.
const OptionKeys kSdfKeys{"iwm.assets.sdf", {"voxel", "gap", "band", "cache", "threads"}};
const OptionKeys kBuildSdfsKeys{"assembly:build_sdfs",
                                {"voxel", "gap", "band", "cache", "threads"}};

assets::SdfOptions ReadSdfOptions(lua_State* L, int idx, const OptionKeys& keys,
                                  std::string* cache) {
  const char* fname = keys.fname;
  Options o(L, idx, fname, keys, true);
  assets::SdfOptions s;
  if (auto v = o.Number("voxel")) s.voxel_m = *v;
  if (auto v = o.Number("gap")) s.gap_m = *v;
  if (auto v = o.Number("band")) s.band_m = *v;
  if (auto v = o.String("cache")) *cache = *v;
  if (auto v = o.Integer("threads")) s.threads = static_cast<int>(*v);
  o.Finish();
  IWM_CHECK(s.threads >= 0, fname, ": threads must be >= 0 (got ", s.threads, ")");
  IWM_CHECK(s.voxel_m >= 0 && s.voxel_m < 0.01, fname, ": voxel must be in [0, 0.01) m (got ",
            s.voxel_m, ")");
  IWM_CHECK(s.gap_m >= 0 && s.gap_m < 0.01, fname, ": gap must be in [0, 0.01) m (got ", s.gap_m,
            ")");
  IWM_CHECK(s.band_m > 0 && s.band_m < 0.05, fname, ": band must be in (0, 0.05) m (got ", s.band_m,
            ")");
  return s;
}

// ---- module functions ----
IWM_LUA_FN(l_load_mesh) {
  CheckArgCount(L, 1, 2, "iwm.assets.load_mesh");
  const std::string path = CheckString(L, 1, "iwm.assets.load_mesh", "path");
  const double scale =
      lua_isnoneornil(L, 2) ? 1.0 : CheckNumber(L, 2, "iwm.assets.load_mesh", "scale");
  PushMesh(L, std::make_shared<const TriMesh>(assets::LoadMesh(path, scale)));
  return 1;
}

const OptionKeys kMeshKeys{"iwm.assets.mesh", {"vertices", "faces", "name"}};
IWM_LUA_FN(l_mesh) {
  constexpr const char* fn = "iwm.assets.mesh";
  Options o(L, 1, fn, kMeshKeys);
  TriMesh m;
  m.name = o.String("name").value_or("lua mesh");
  o.PushRaw("vertices");
  IWM_CHECK(lua_istable(L, -1), fn, ": vertices must be a table of {x, y, z}");
  const lua_Integer nv = luaL_len(L, -1);
  m.vertices.resize(nv, 3);
  for (lua_Integer i = 1; i <= nv; ++i) {
    lua_rawgeti(L, -1, i);
    const std::vector<double> v = CheckNumberArray(L, -1, fn, "vertex", true);
    IWM_CHECK(v.size() == 3, fn, ": vertices[", i, "] must have 3 numbers (got ", v.size(), ")");
    for (int k = 0; k < 3; ++k) m.vertices(i - 1, k) = v[k];
    lua_pop(L, 1);
  }
  lua_pop(L, 1);
  o.PushRaw("faces");
  IWM_CHECK(lua_istable(L, -1), fn, ": faces must be a table of {i, j, k} (1-based)");
  const lua_Integer nf = luaL_len(L, -1);
  m.faces.resize(nf, 3);
  for (lua_Integer i = 1; i <= nf; ++i) {
    lua_rawgeti(L, -1, i);
    const std::vector<double> v = CheckNumberArray(L, -1, fn, "face");
    IWM_CHECK(v.size() == 3, fn, ": faces[", i, "] must have 3 indices (got ", v.size(), ")");
    for (int k = 0; k < 3; ++k) {
      IWM_CHECK(v[k] == std::floor(v[k]) && v[k] >= 1 && v[k] <= static_cast<double>(nv), fn,
                ": faces[", i, "] index ", v[k], " out of range (expected 1..", nv, ")");
      m.faces(i - 1, k) = static_cast<int>(v[k]) - 1;
    }
    lua_pop(L, 1);
  }
  lua_pop(L, 1);
  o.Finish();
  PushMesh(L, std::make_shared<const TriMesh>(std::move(m)));
  return 1;
}

IWM_LUA_FN(l_load_automate) {
  CheckArgCount(L, 1, 2, "iwm.assets.load_automate");
  assets::AutomateOptions o;
  const std::string dir = CheckString(L, 1, "iwm.assets.load_automate", "dir");
  o.ids = CheckIds(L, 2, "iwm.assets.load_automate");
  PushAssemblies(L, assets::LoadAutomate(dir, o));
  return 1;
}

IWM_LUA_FN(l_automate_ids) {
  CheckArgCount(L, 1, 1, "iwm.assets.automate_ids");
  const auto ids = assets::ListAutomateIds(CheckString(L, 1, "iwm.assets.automate_ids", "dir"));
  PushJson(L, Json(ids));
  return 1;
}

const OptionKeys kGenerateKeys{"iwm.assets.generate",
                               {"seed", "count", "dir", "first_id", "families", "min_clearance",
                                "max_clearance", "min_size", "max_size", "chamfer"}};
IWM_LUA_FN(l_generate) {
  constexpr const char* fn = "iwm.assets.generate";
  CheckArgCount(L, 0, 1, fn);
  Options o(L, 1, fn, kGenerateKeys, true);
  assets::GeneratorOptions g;
  if (auto v = o.Integer("seed")) {
    IWM_CHECK(*v >= 0, fn, ": seed must be >= 0 (got ", *v, ")");
    g.seed = static_cast<uint64_t>(*v);
  }
  if (auto v = o.Integer("count")) g.count = static_cast<int>(*v);
  if (auto v = o.Integer("first_id")) g.first_id = static_cast<int>(*v);
  if (auto v = o.Number("min_clearance")) g.min_clearance_m = *v;
  if (auto v = o.Number("max_clearance")) g.max_clearance_m = *v;
  if (auto v = o.Number("min_size")) g.min_size_m = *v;
  if (auto v = o.Number("max_size")) g.max_size_m = *v;
  if (auto v = o.Boolean("chamfer")) g.chamfer = *v;
  o.PushRaw("families");
  if (!lua_isnil(L, -1)) {
    IWM_CHECK(lua_istable(L, -1), fn, ": option 'families' must be a table of names");
    const lua_Integer n = luaL_len(L, -1);
    for (lua_Integer i = 1; i <= n; ++i) {
      lua_rawgeti(L, -1, i);
      IWM_CHECK(lua_type(L, -1) == LUA_TSTRING, fn, ": families[", i, "] must be a string");
      g.families.push_back(lua_tostring(L, -1));
      lua_pop(L, 1);
    }
  }
  lua_pop(L, 1);
  std::string dir = o.String("dir").value_or("");
  o.Finish();
  IWM_CHECK(g.count >= 1 && g.count <= 99999, fn, ": count must be 1..99999 (got ", g.count, ")");
  if (dir.empty())
    dir = assets::DefaultCacheDir() + "/generated-v" + std::to_string(assets::kGeneratorVersion) +
          "-seed" + std::to_string(g.seed) + "-n" + std::to_string(g.count);
  PushAssemblies(L, assets::Generate(g, dir));
  return 1;
}

IWM_LUA_FN(l_load) {
  CheckArgCount(L, 1, 2, "iwm.assets.load");
  const std::string dir = CheckString(L, 1, "iwm.assets.load", "dir");
  PushAssemblies(L, assets::LoadAssemblies(dir, CheckIds(L, 2, "iwm.assets.load")));
  return 1;
}

IWM_LUA_FN(l_default_set) {
  CheckArgCount(L, 0, 1, "iwm.assets.default_set");
  PushAssemblies(L, assets::LoadDefaultSet("", CheckIds(L, 1, "iwm.assets.default_set")));
  return 1;
}

IWM_LUA_FN(l_default_set_dir) {
  lua_pushstring(L, assets::DefaultSetDir().c_str());
  return 1;
}

IWM_LUA_FN(l_families) {
  PushJson(L, Json(assets::GeneratorFamilies()));
  return 1;
}

IWM_LUA_FN(l_split) {
  CheckArgCount(L, 1, 1, "iwm.assets.split");
  const auto s = assets::SplitIds(CheckIds(L, 1, "iwm.assets.split"));
  PushJson(L, Json(s.train));
  PushJson(L, Json(s.test));
  return 2;
}

IWM_LUA_FN(l_sdf) {
  CheckArgCount(L, 1, 2, "iwm.assets.sdf");
  const auto& m = CheckShared<const TriMesh>(L, 1, kMesh, "iwm.assets.sdf");
  std::string cache;
  const assets::SdfOptions o = ReadSdfOptions(L, 2, kSdfKeys, &cache);
  PushShared(L, Sdf::BuildCached(*m, o, cache), kSdf);
  return 1;
}

IWM_LUA_FN(l_measure_clearance) {
  CheckArgCount(L, 2, 2, "iwm.assets.measure_clearance");
  const auto& p = CheckShared<const TriMesh>(L, 1, kMesh, "iwm.assets.measure_clearance");
  const auto& s = CheckShared<const TriMesh>(L, 2, kMesh, "iwm.assets.measure_clearance");
  lua_pushnumber(L, assets::MeasureClearance(*p, *s));
  return 1;
}

// ---- Mesh ----
IWM_LUA_FN(l_mesh_validate) {
  const auto& m = CheckShared<const TriMesh>(L, 1, kMesh, "mesh:validate");
  PushReport(L, assets::CheckMesh(*m));
  return 1;
}

IWM_LUA_FN(l_mesh_repaired) {
  const auto& m = CheckShared<const TriMesh>(L, 1, kMesh, "mesh:repaired");
  TriMesh copy = *m;
  const auto r = assets::ValidateMesh(copy);
  PushMesh(L, std::make_shared<const TriMesh>(std::move(copy)));
  PushReport(L, r);
  return 2;
}

IWM_LUA_FN(l_mesh_save) {
  CheckArgCount(L, 2, 2, "mesh:save");
  const auto& m = CheckShared<const TriMesh>(L, 1, kMesh, "mesh:save");
  assets::SaveMesh(*m, CheckString(L, 2, "mesh:save", "path"));
  return 0;
}

IWM_LUA_FN(l_mesh_info) {
  const auto& m = CheckShared<const TriMesh>(L, 1, kMesh, "mesh:info");
  const assets::Aabb b = assets::BoundingBox(*m);
  Json j = {{"name", m->name},
            {"vertices", m->num_vertices()},
            {"faces", m->num_faces()},
            {"bbox_lo", {b.lo.x(), b.lo.y(), b.lo.z()}},
            {"bbox_hi", {b.hi.x(), b.hi.y(), b.hi.z()}},
            {"area", assets::SurfaceArea(*m)},
            {"volume", assets::SignedVolume(*m)}};
  PushJson(L, j);
  return 1;
}

IWM_LUA_FN(l_mesh_mass) {
  CheckArgCount(L, 2, 2, "mesh:mass_properties");
  const auto& m = CheckShared<const TriMesh>(L, 1, kMesh, "mesh:mass_properties");
  const double density = CheckNumber(L, 2, "mesh:mass_properties", "density");
  const auto mp = assets::ComputeMassProperties(*m, density);
  lua_newtable(L);
  lua_pushnumber(L, mp.mass);
  lua_setfield(L, -2, "mass");
  lua_pushnumber(L, mp.volume);
  lua_setfield(L, -2, "volume");
  PushVec3(L, mp.com);
  lua_setfield(L, -2, "com");
  lua_createtable(L, 3, 0);
  for (int r = 0; r < 3; ++r) {
    PushVec3(L, mp.inertia_com.row(r).transpose());
    lua_rawseti(L, -2, r + 1);
  }
  lua_setfield(L, -2, "inertia");
  return 1;
}

const OptionKeys kSampleKeys{"mesh:sample", {"seed", "edge_spacing", "edge_angle"}};
IWM_LUA_FN(l_mesh_sample) {
  constexpr const char* fn = "mesh:sample";
  CheckArgCount(L, 2, 3, fn);
  const auto& m = CheckShared<const TriMesh>(L, 1, kMesh, fn);
  const int64_t n = CheckInteger(L, 2, fn, "count");
  IWM_CHECK(n >= 1 && n <= 1000000, fn, ": count must be 1..1000000 (got ", n, ")");
  Options o(L, 3, fn, kSampleKeys, true);
  const uint64_t seed = static_cast<uint64_t>(o.Integer("seed").value_or(1));
  const double spacing = o.Number("edge_spacing").value_or(0);
  const double angle = o.Number("edge_angle").value_or(30);
  o.Finish();
  Rng rng(seed);
  assets::SurfaceSamples s = assets::SampleSurface(*m, static_cast<int>(n), rng);
  if (spacing > 0) s = assets::Concat(s, assets::SampleSharpEdges(*m, spacing, angle));
  for (const auto* pts : {&s.points, &s.normals}) {
    lua_createtable(L, s.num(), 0);
    for (int i = 0; i < s.num(); ++i) {
      PushVec3(L, pts->row(i).transpose());
      lua_rawseti(L, -2, i + 1);
    }
  }
  return 2;
}

IWM_LUA_FN(l_mesh_vertices) {
  const auto& m = CheckShared<const TriMesh>(L, 1, kMesh, "mesh:vertices");
  lua_createtable(L, m->num_vertices(), 0);
  for (int i = 0; i < m->num_vertices(); ++i) {
    PushVec3(L, m->vertices.row(i).transpose());
    lua_rawseti(L, -2, i + 1);
  }
  return 1;
}

IWM_LUA_FN(l_mesh_faces) {
  const auto& m = CheckShared<const TriMesh>(L, 1, kMesh, "mesh:faces");
  lua_createtable(L, m->num_faces(), 0);
  for (int f = 0; f < m->num_faces(); ++f) {
    lua_createtable(L, 3, 0);
    for (int k = 0; k < 3; ++k) {
      lua_pushinteger(L, m->faces(f, k) + 1);
      lua_rawseti(L, -2, k + 1);
    }
    lua_rawseti(L, -2, f + 1);
  }
  return 1;
}

int l_mesh_tostring(lua_State* L) {
  auto* box = static_cast<Box<const TriMesh>*>(luaL_checkudata(L, 1, kMesh));
  if (!box->ptr) {
    lua_pushstring(L, "Mesh (closed)");
  } else {
    lua_pushfstring(L, "Mesh '%s' (%d vertices, %d faces)", box->ptr->name.c_str(),
                    box->ptr->num_vertices(), box->ptr->num_faces());
  }
  return 1;
}

// ---- Assembly ----
IWM_LUA_FN(l_asm_info) {
  const auto& a = CheckShared<Assembly>(L, 1, kAssembly, "assembly:info");
  PushJson(L, assets::AssemblyInfo(*a));
  return 1;
}
IWM_LUA_FN(l_asm_plug) {
  PushMesh(L, CheckShared<Assembly>(L, 1, kAssembly, "assembly:plug")->plug);
  return 1;
}
IWM_LUA_FN(l_asm_socket) {
  PushMesh(L, CheckShared<Assembly>(L, 1, kAssembly, "assembly:socket")->socket);
  return 1;
}
IWM_LUA_FN(l_asm_build_sdfs) {
  CheckArgCount(L, 1, 2, "assembly:build_sdfs");
  const auto& a = CheckShared<Assembly>(L, 1, kAssembly, "assembly:build_sdfs");
  std::string cache = assets::DefaultCacheDir() + "/sdf";
  const assets::SdfOptions o = ReadSdfOptions(L, 2, kBuildSdfsKeys, &cache);
  assets::BuildSdfs(*a, o, cache);
  return 0;
}
IWM_LUA_FN(l_asm_socket_sdf) {
  const auto& a = CheckShared<Assembly>(L, 1, kAssembly, "assembly:socket_sdf");
  a->SocketSdf();
  PushShared(L, a->socket_sdf, kSdf);
  return 1;
}
IWM_LUA_FN(l_asm_plug_sdf) {
  const auto& a = CheckShared<Assembly>(L, 1, kAssembly, "assembly:plug_sdf");
  a->PlugSdf();
  PushShared(L, a->plug_sdf, kSdf);
  return 1;
}
IWM_LUA_FN(l_asm_measure) {
  const auto& a = CheckShared<Assembly>(L, 1, kAssembly, "assembly:measure");
  assets::Measure(*a);
  lua_pushnumber(L, a->clearance_m);
  lua_pushnumber(L, a->geometric_disassembly_m);
  return 2;
}
int l_asm_tostring(lua_State* L) {
  auto* box = static_cast<Box<Assembly>*>(luaL_checkudata(L, 1, kAssembly));
  if (!box->ptr) {
    lua_pushstring(L, "Assembly (closed)");
  } else {
    lua_pushfstring(L, "Assembly %s (%s%s%s)", box->ptr->id.c_str(), box->ptr->source.c_str(),
                    box->ptr->family.empty() ? "" : " ", box->ptr->family.c_str());
  }
  return 1;
}

const luaL_Reg kMeshMethods[] = {
    {"validate", l_mesh_validate}, {"repaired", l_mesh_repaired},    {"save", l_mesh_save},
    {"info", l_mesh_info},         {"mass_properties", l_mesh_mass}, {"sample", l_mesh_sample},
    {"vertices", l_mesh_vertices}, {"faces", l_mesh_faces},          {nullptr, nullptr}};

const luaL_Reg kAsmMethods[] = {{"info", l_asm_info},
                                {"plug", l_asm_plug},
                                {"socket", l_asm_socket},
                                {"build_sdfs", l_asm_build_sdfs},
                                {"socket_sdf", l_asm_socket_sdf},
                                {"plug_sdf", l_asm_plug_sdf},
                                {"measure", l_asm_measure},
                                {nullptr, nullptr}};
const luaL_Reg kFns[] = {{"load_mesh", l_load_mesh},
                         {"mesh", l_mesh},
                         {"load_automate", l_load_automate},
                         {"automate_ids", l_automate_ids},
                         {"generate", l_generate},
                         {"load", l_load},
                         {"default_set", l_default_set},
                         {"default_set_dir", l_default_set_dir},
                         {"families", l_families},
                         {"split", l_split},
                         {"sdf", l_sdf},
                         {"measure_clearance", l_measure_clearance},
                         {nullptr, nullptr}};

}  // namespace

void OpenAssets(lua_State* L, int iwm_table) {
  RegisterType<const TriMesh>(L, {kMesh, "Mesh", kMeshMethods, nullptr}, l_mesh_tostring);
  RegisterSdf(L);
  RegisterType<Assembly>(L, {kAssembly, "Assembly", kAsmMethods, nullptr}, l_asm_tostring);
  lua_newtable(L);
  SetFunctions(L, kFns);
  lua_setfield(L, iwm_table, "assets");
}

}  // namespace iwm::bind
