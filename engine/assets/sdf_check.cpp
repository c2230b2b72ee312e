#include "assets/sdf_check.h"

#include <algorithm>
#include <cmath>

#include "assets/mesh_props.h"
#include "assets/mesh_query.h"
#include "assets/sampling.h"
#include "core/error.h"
#include "core/rng.h"
#include "core/thread_pool.h"

namespace iwm::assets {

SdfCheckReport CheckSdf(const TriMesh& mesh, const Sdf& sdf, const SdfCheckOptions& o) {
  IWM_CHECK(o.random_points >= 0 && o.edge_points >= 0 && o.random_points + o.edge_points > 0,
            "assets.sdf_check: need points (got random ", o.random_points, ", edge ", o.edge_points,
            ")");
  IWM_CHECK(o.band_m > 0, "assets.sdf_check: band must be > 0 (got ", o.band_m, ")");
  const MeshQuery query(mesh);
  const Aabb box = BoundingBox(mesh);
  Rng rng(o.seed);
  // Candidates in rounds; exact distances in parallel; keep those within the band.
  std::vector<Eigen::Vector3d> pts;
  std::vector<double> exact;
  std::vector<unsigned char> is_edge;
  auto add_round = [&](const std::vector<Eigen::Vector3d>& cand, bool edge, int want) {
    std::vector<double> d(cand.size());
    // The reference sign is the generalized winding number's (inside where w >= 0.5) at every
    // point, not the pseudo-normal rule the field itself uses where the mesh is clean.
    GlobalPool().ParallelFor(cand.size(), [&](size_t i, int) {
      const double u = query.UnsignedDistance(cand[i]);
      d[i] = u <= o.band_m && query.WindingNumber(cand[i]) >= 0.5 ? -u : u;
    });
    int kept = 0;
    for (size_t i = 0; i < cand.size() && kept < want; ++i)
      if (std::abs(d[i]) <= o.band_m) {
        pts.push_back(cand[i]);
        exact.push_back(d[i]);
        is_edge.push_back(edge);
        ++kept;
      }
    return kept;
  };
  const double grow = o.band_m + 0.001;
  for (int have = 0, round = 0; have < o.random_points; ++round) {
    IWM_CHECK(round < 100, "assets.sdf_check: too few random points near the surface of '",
              mesh.name, "'");
    std::vector<Eigen::Vector3d> cand(std::max(1000, 2 * (o.random_points - have)));
    for (auto& p : cand)
      for (int k = 0; k < 3; ++k) p[k] = rng.Uniform(box.lo[k] - grow, box.hi[k] + grow);
    have += add_round(cand, false, o.random_points - have);
  }
  if (o.edge_points > 0) {
    const SurfaceSamples e = SampleSharpEdges(mesh, 0.2 * sdf.voxel() + 1e-5, o.edge_angle_deg);
    if (e.num() > 0) {
      for (int have = 0, round = 0; have < o.edge_points && round < 100; ++round) {
        std::vector<Eigen::Vector3d> cand(o.edge_points - have);
        for (auto& p : cand) {
          const int i = static_cast<int>(rng.Below(static_cast<uint64_t>(e.num())));
          Eigen::Vector3d dir(rng.Normal(), rng.Normal(), rng.Normal());
          dir /= std::max(dir.norm(), 1e-12);
          const double u = rng.Uniform(0.0, 1.0);
          p = e.points.row(i).transpose() + o.band_m * u * u * u * dir;
        }
        have += add_round(cand, true, o.edge_points - have);
      }
    }
  }
  const int n = static_cast<int>(pts.size());
  std::vector<double> val(n), grad(3 * static_cast<size_t>(n));
  std::vector<double> flat(3 * static_cast<size_t>(n));
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < 3; ++k) flat[3 * i + k] = pts[i][k];
  sdf.Query(flat.data(), n, val.data(), grad.data());
  SdfCheckReport r;
  r.points = n;
  std::vector<double> err(n);
  double sum = 0;
  for (int i = 0; i < n; ++i) {
    r.edge_points += is_edge[i];
    err[i] = std::abs(val[i] - exact[i]);
    sum += err[i];
    if (err[i] > r.max_error) {
      r.max_error = err[i];
      r.worst_point = pts[i];
      r.worst_exact = exact[i];
    }
    const bool wrong = (val[i] < 0) != (exact[i] < 0) && exact[i] != 0;
    r.wrong_sign += wrong;
    if (wrong && std::abs(exact[i]) > sdf.voxel()) ++r.wrong_sign_far;
    if (std::abs(exact[i]) > sdf.voxel()) {
      // Exact gradient direction: from the closest point, signed.
      const MeshQuery::Closest c = query.ClosestPoint(pts[i]);
      const Eigen::Vector3d dir = (pts[i] - c.point).normalized() * (exact[i] < 0 ? -1.0 : 1.0);
      const Eigen::Vector3d g(grad[3 * i], grad[3 * i + 1], grad[3 * i + 2]);
      r.max_gradient_error = std::max(r.max_gradient_error, (g - dir).norm());
    }
  }
  if (n > 0) {
    r.mean_error = sum / n;
    std::sort(err.begin(), err.end());
    r.p99_error = err[std::min<size_t>(n - 1, static_cast<size_t>(0.99 * n))];
  }
  return r;
}

}  // namespace iwm::assets
