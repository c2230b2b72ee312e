#include "assets/assembly.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>

#include "assets/mesh_props.h"
#include "assets/mesh_query.h"
#include "assets/sampling.h"
#include "core/error.h"
#include "core/rng.h"
#include "core/thread_pool.h"

namespace iwm::assets {

using Eigen::Vector3d;

const Sdf& Assembly::SocketSdf() const {
  IWM_CHECK(socket_sdf != nullptr, "assembly ", id, ": socket SDF not built (call BuildSdfs)");
  return *socket_sdf;
}
const Sdf& Assembly::PlugSdf() const {
  IWM_CHECK(plug_sdf != nullptr, "assembly ", id, ": plug SDF not built (call BuildSdfs)");
  return *plug_sdf;
}

double MeasureClearance(const TriMesh& plug, const TriMesh& socket, const ClearanceOptions& opt) {
  IWM_CHECK(plug.num_faces() > 0 && socket.num_faces() > 0,
            "assets.measure_clearance: empty mesh (", plug.name, ", ", socket.name, ")");
  const MeshQuery sq(socket);
  const double zmin = plug.vertices.col(2).minCoeff();
  const Aabb sb = BoundingBox(socket);
  // Candidate points: all plug vertices, then random area-weighted samples.
  std::vector<Vector3d> pts;
  pts.reserve(plug.num_vertices() + opt.samples);
  for (int i = 0; i < plug.num_vertices(); ++i) pts.push_back(plug.vertices.row(i).transpose());
  {
    std::vector<double> cdf(plug.num_faces());
    double total = 0;
    for (int f = 0; f < plug.num_faces(); ++f) {
      const Vector3d a = plug.vertices.row(plug.faces(f, 0)),
                     b = plug.vertices.row(plug.faces(f, 1)),
                     c = plug.vertices.row(plug.faces(f, 2));
      total += 0.5 * (b - a).cross(c - a).norm();
      cdf[f] = total;
    }
    Rng rng(opt.seed);
    for (int i = 0; i < opt.samples && total > 0; ++i) {
      const int f = std::min<int>(
          plug.num_faces() - 1,
          std::upper_bound(cdf.begin(), cdf.end(), rng.Uniform() * total) - cdf.begin());
      double r1 = rng.Uniform(), r2 = rng.Uniform();
      if (r1 + r2 > 1) {
        r1 = 1 - r1;
        r2 = 1 - r2;
      }
      const Vector3d a = plug.vertices.row(plug.faces(f, 0)),
                     b = plug.vertices.row(plug.faces(f, 1)),
                     c = plug.vertices.row(plug.faces(f, 2));
      pts.push_back(a + r1 * (b - a) + r2 * (c - a));
    }
  }
  // Keep points above the seat and near the socket's box (others cannot set the minimum).
  std::vector<Vector3d> keep;
  for (const Vector3d& p : pts)
    if (p[2] > zmin + opt.seat_ignore_m && (p.array() > sb.lo.array() - 0.01).all() &&
        (p.array() < sb.hi.array() + 0.01).all())
      keep.push_back(p);
  if (keep.empty()) return std::numeric_limits<double>::infinity();
  const int nw = GlobalThreads();
  std::vector<double> best(nw, std::numeric_limits<double>::infinity());
  GlobalPool().ParallelFor(keep.size(), [&](size_t i, int w) {
    best[w] = std::min(best[w], sq.SignedDistance(keep[i]));
  });
  return *std::min_element(best.begin(), best.end());
}

double MeasureDisassemblyDistance(const TriMesh& plug, const TriMesh& socket) {
  const Aabb sb = BoundingBox(socket);
  double lowest = std::numeric_limits<double>::infinity();
  for (int i = 0; i < plug.num_vertices(); ++i) {
    const double x = plug.vertices(i, 0), y = plug.vertices(i, 1);
    if (x >= sb.lo[0] && x <= sb.hi[0] && y >= sb.lo[1] && y <= sb.hi[1])
      lowest = std::min(lowest, plug.vertices(i, 2));
  }
  if (!std::isfinite(lowest)) return 0.0;
  return std::max(0.0, sb.hi[2] - lowest);
}

void Measure(Assembly& a, const ClearanceOptions& options) {
  IWM_CHECK(a.plug && a.socket, "assembly ", a.id, ": plug or socket mesh missing");
  a.clearance_m = MeasureClearance(*a.plug, *a.socket, options);
  a.geometric_disassembly_m = MeasureDisassemblyDistance(*a.plug, *a.socket);
}

void BuildSdfs(Assembly& a, const SdfOptions& base, const std::string& cache_dir) {
  IWM_CHECK(a.plug && a.socket, "assembly ", a.id, ": plug or socket mesh missing");
  SdfOptions o = base;
  if (o.voxel_m <= 0 && o.gap_m <= 0 && std::isfinite(a.clearance_m))
    o.gap_m = std::max(a.clearance_m, 0.0);
  // Interpenetrating or touching: there is no gap to resolve, so the voxel is 2 x min_voxel_m
  // (gap 4 x min_voxel_m, clamped to max_voxel_m: 0.4 mm with the defaults).
  if (o.gap_m == 0 && o.voxel_m <= 0) o.gap_m = o.min_voxel_m * 4;
  a.socket_sdf = Sdf::BuildCached(*a.socket, o, cache_dir);
  a.plug_sdf = Sdf::BuildCached(*a.plug, o, cache_dir);
}

std::string DefaultCacheDir() {
  if (const char* d = std::getenv("IWM_CACHE_DIR"); d && *d) return d;
  if (const char* d = std::getenv("XDG_CACHE_HOME"); d && *d)
    return std::string(d) + "/insertionwm";
  if (const char* d = std::getenv("HOME"); d && *d) return std::string(d) + "/.cache/insertionwm";
  return "/tmp/insertionwm-cache";
}

IdSplit SplitIds(std::vector<std::string> ids, int num_test) {
  std::sort(ids.begin(), ids.end());
  ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
  const int n = static_cast<int>(ids.size());
  const int k = std::min(num_test, n / 2);
  IdSplit s;
  s.train.assign(ids.begin(), ids.end() - k);
  s.test.assign(ids.end() - k, ids.end());
  return s;
}

void CheckId(const std::string& id, const char* fname) {
  bool ok = id.size() == 5;
  for (char c : id) ok &= c >= '0' && c <= '9';
  IWM_CHECK(ok, fname, ": assembly id must be five digits (got '", id, "')");
}

Json AssemblyInfo(const Assembly& a) {
  Json j;
  j["id"] = a.id;
  j["source"] = a.source;
  if (!a.family.empty()) j["family"] = a.family;
  j["dir"] = a.dir;
  j["grasp"] = {{"position", {a.grasp.p.x(), a.grasp.p.y(), a.grasp.p.z()}},
                {"quat_wxyz", {a.grasp.q.w(), a.grasp.q.x(), a.grasp.q.y(), a.grasp.q.z()}}};
  j["disassembly_dist_m"] = a.disassembly_dist_m;
  auto num = [](double v) { return std::isfinite(v) ? Json(v) : Json(nullptr); };
  j["clearance_m"] = num(a.clearance_m);
  j["geometric_disassembly_m"] = num(a.geometric_disassembly_m);
  j["plug_density"] = a.plug_density;
  j["socket_density"] = a.socket_density;
  j["plug_friction"] = a.plug_friction;
  j["socket_friction"] = a.socket_friction;
  auto mesh_info = [](const TriMesh& m, const ValidationReport& r) {
    const Aabb b = BoundingBox(m);
    Json w = Json::array();
    for (const MeshIssue& i : r.warnings) w.push_back(i.code);
    return Json{{"file", m.name},
                {"vertices", m.num_vertices()},
                {"faces", m.num_faces()},
                {"bbox_lo", {b.lo.x(), b.lo.y(), b.lo.z()}},
                {"bbox_hi", {b.hi.x(), b.hi.y(), b.hi.z()}},
                {"watertight", r.watertight()},
                {"warnings", w}};
  };
  if (a.plug) j["plug"] = mesh_info(*a.plug, a.plug_report);
  if (a.socket) j["socket"] = mesh_info(*a.socket, a.socket_report);
  if (!a.params.empty()) j["params"] = a.params;
  return j;
}

}  // namespace iwm::assets
