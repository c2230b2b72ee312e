// Lua module iwm.assets, part 2: the Sdf methods. Exports:
// (an Sdf comes from iwm.assets.sdf or assembly:socket_sdf / plug_sdf)
//   sdf:query(points)                         values, gradients; points {{x,y,z},...} or flat {x,y,z,...}
//   sdf:info()                                {voxel, band, blocks, fine_blocks, exact_cells, memory_bytes, build_s, origin, extent}
//   sdf:check(mesh [, {points=, edge_points=, band=, seed=}])   error against exact distances to mesh: {max_error, p99_error, wrong_sign_far, ...}
#include <vector>

#include "assets/mesh.h"
#include "assets/sdf.h"
#include "assets/sdf_check.h"
#include "bind/bind_assets_internal.h"
#include "bind/runtime.h"
#include "core/error.h"

namespace iwm::bind::assets_bind {
namespace {

using assets::Sdf;
using assets::TriMesh;

IWM_LUA_FN(l_sdf_query) {
  constexpr const char* fn = "sdf:query";
  CheckArgCount(L, 2, 2, fn);
  const auto& s = CheckShared<const Sdf>(L, 1, kSdf, fn);
  luaL_argexpected(L, lua_istable(L, 2), 2, "table of points");
  const lua_Integer n = luaL_len(L, 2);
  bool nested = false;
  if (n > 0) {
    nested = lua_rawgeti(L, 2, 1) == LUA_TTABLE;
    lua_pop(L, 1);
  }
  std::vector<double> pts;
  if (nested) {
    pts.resize(static_cast<size_t>(n) * 3);
    for (lua_Integer i = 1; i <= n; ++i) {
      lua_rawgeti(L, 2, i);
      const std::vector<double> p = CheckNumberArray(L, -1, fn, "point");
      IWM_CHECK(p.size() == 3, fn, ": points[", i, "] must have 3 numbers (got ", p.size(), ")");
      for (int k = 0; k < 3; ++k) pts[3 * (i - 1) + k] = p[k];
      lua_pop(L, 1);
    }
  } else {
    pts = CheckNumberArray(L, 2, fn, "points");
    IWM_CHECK(pts.size() % 3 == 0, fn, ": a flat points table needs 3 numbers per point (got ",
              pts.size(), ")");
  }
  const int64_t np = static_cast<int64_t>(pts.size() / 3);
  std::vector<double> values(np), grads(3 * np);
  s->Query(pts.data(), np, values.data(), grads.data());
  PushNumberArray(L, values.data(), values.size());
  if (nested) {
    lua_createtable(L, static_cast<int>(np), 0);
    for (int64_t i = 0; i < np; ++i) {
      PushVec3(L, Eigen::Vector3d(grads[3 * i], grads[3 * i + 1], grads[3 * i + 2]));
      lua_rawseti(L, -2, i + 1);
    }
  } else {
    PushNumberArray(L, grads.data(), grads.size());
  }
  return 2;
}

IWM_LUA_FN(l_sdf_info) {
  const auto& s = CheckShared<const Sdf>(L, 1, kSdf, "sdf:info");
  const Eigen::Vector3d o = s->origin(), e = s->extent();
  PushJson(L, Json{{"voxel", s->voxel()},
                   {"band", s->band()},
                   {"blocks", s->num_blocks()},
                   {"fine_blocks", s->num_fine_blocks()},
                   {"exact_cells", s->num_exact_cells()},
                   {"memory_bytes", s->MemoryBytes()},
                   {"build_s", s->build_seconds()},
                   {"origin", {o.x(), o.y(), o.z()}},
                   {"extent", {e.x(), e.y(), e.z()}},
                   {"name", s->name()}});
  return 1;
}

const OptionKeys kCheckKeys{"sdf:check", {"points", "edge_points", "band", "seed"}};
IWM_LUA_FN(l_sdf_check) {
  constexpr const char* fn = "sdf:check";
  CheckArgCount(L, 2, 3, fn);
  const auto& s = CheckShared<const Sdf>(L, 1, kSdf, fn);
  const auto& m = CheckShared<const TriMesh>(L, 2, kMesh, fn);
  assets::SdfCheckOptions c;
  {
    Options o(L, 3, fn, kCheckKeys, true);
    if (auto v = o.Integer("points")) c.random_points = static_cast<int>(*v);
    if (auto v = o.Integer("edge_points")) c.edge_points = static_cast<int>(*v);
    if (auto v = o.Number("band")) c.band_m = *v;
    if (auto v = o.Integer("seed")) c.seed = static_cast<uint64_t>(*v);
    o.Finish();
  }
  IWM_CHECK(
      c.random_points >= 0 && c.edge_points >= 0 && c.random_points + c.edge_points <= 10000000, fn,
      ": points and edge_points must be in [0, 1e7] (got ", c.random_points, ", ", c.edge_points,
      ")");
  const assets::SdfCheckReport r = assets::CheckSdf(*m, *s, c);
  PushJson(L, Json{{"points", r.points},
                   {"edge_points", r.edge_points},
                   {"max_error", r.max_error},
                   {"p99_error", r.p99_error},
                   {"mean_error", r.mean_error},
                   {"worst_point", {r.worst_point.x(), r.worst_point.y(), r.worst_point.z()}},
                   {"worst_exact", r.worst_exact},
                   {"wrong_sign", r.wrong_sign},
                   {"wrong_sign_far", r.wrong_sign_far},
                   {"max_gradient_error", r.max_gradient_error}});
  return 1;
}

}  // namespace

void RegisterSdf(lua_State* L) {
  static const luaL_Reg methods[] = {
      {"query", l_sdf_query}, {"info", l_sdf_info}, {"check", l_sdf_check}, {nullptr, nullptr}};
  RegisterType<const Sdf>(L, {kSdf, "Sdf", methods, nullptr});
}

}  // namespace iwm::bind::assets_bind
