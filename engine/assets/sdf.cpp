#include "assets/sdf.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <functional>
#include <type_traits>

#include "assets/mesh_props.h"
#include "assets/mesh_query.h"
#include "assets/sdf_internal.h"
#include "core/atomic_file.h"
#include "core/error.h"
#include "core/log.h"
#include "core/safetensors.h"
#include "core/thread_pool.h"

namespace iwm::assets {
namespace {

using Eigen::Vector3d;
using sdf_internal::kWindingRefs;
using sdf_internal::WindingRef;
// A cell whose trilinear interpolant errs by more than this (bounded analytically, or measured
// at 7 points against the exact distance) takes the exact path. 6 um keeps the measured maximum
// over dense random samples of all 90 AutoMate sockets under 0.02 mm (docs/assets.md).
constexpr double kCellTolerance = 6e-6;
// A face within a cell that no corner sees, at more than this angle to all the faces they see,
// makes the cell exact (cos 20 degrees).
constexpr double kCosSeen = 0.9397;

// Squared distances from n points (xs, ys, zs) to triangle abc: the arithmetic of
// ClosestOnTriangle (the same regions, tested in the same order, and the same expressions),
// branch-free so that the compiler runs it across SIMD lanes.
void TriangleDist2Lanes(const double* xs, const double* ys, const double* zs, int n, const Vector3d& a,
                        const Vector3d& b, const Vector3d& c, double* out) {
  const double ax = a[0], ay = a[1], az = a[2], bx = b[0], by = b[1], bz = b[2], cx = c[0], cy = c[1], cz = c[2];
  const double abx = bx - ax, aby = by - ay, abz = bz - az, acx = cx - ax, acy = cy - ay, acz = cz - az;
  const double cbx = cx - bx, cby = cy - by, cbz = cz - bz;
  for (int i = 0; i < n; ++i) {
    const double px = xs[i], py = ys[i], pz = zs[i];
    const double apx = px - ax, apy = py - ay, apz = pz - az;
    const double d1 = abx * apx + aby * apy + abz * apz, d2 = acx * apx + acy * apy + acz * apz;
    const double bpx = px - bx, bpy = py - by, bpz = pz - bz;
    const double d3 = abx * bpx + aby * bpy + abz * bpz, d4 = acx * bpx + acy * bpy + acz * bpz;
    const double vc = d1 * d4 - d3 * d2;
    const double cpx = px - cx, cpy = py - cy, cpz = pz - cz;
    const double d5 = abx * cpx + aby * cpy + abz * cpz, d6 = acx * cpx + acy * cpy + acz * cpz;
    const double vb = d5 * d2 - d1 * d6;
    const double va = d3 * d6 - d5 * d4;
    const double v_ab = d1 / (d1 - d3), w_ac = d2 / (d2 - d6), w_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    const double denom = va + vb + vc;
    const double v_in = vb / denom, w_in = vc / denom;
    // Interior (or a degenerate triangle: a), then the regions in reverse priority order.
    const bool degenerate = !(std::abs(denom) > 0);
    double qx = degenerate ? ax : ax + abx * v_in + acx * w_in;
    double qy = degenerate ? ay : ay + aby * v_in + acy * w_in;
    double qz = degenerate ? az : az + abz * v_in + acz * w_in;
    const bool r_bc = va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0;
    qx = r_bc ? bx + w_bc * cbx : qx; qy = r_bc ? by + w_bc * cby : qy; qz = r_bc ? bz + w_bc * cbz : qz;
    const bool r_ac = vb <= 0 && d2 >= 0 && d6 <= 0;
    qx = r_ac ? ax + w_ac * acx : qx; qy = r_ac ? ay + w_ac * acy : qy; qz = r_ac ? az + w_ac * acz : qz;
    const bool r_c = d6 >= 0 && d5 <= d6;
    qx = r_c ? cx : qx; qy = r_c ? cy : qy; qz = r_c ? cz : qz;
    const bool r_ab = vc <= 0 && d1 >= 0 && d3 <= 0;
    qx = r_ab ? ax + v_ab * abx : qx; qy = r_ab ? ay + v_ab * aby : qy; qz = r_ab ? az + v_ab * abz : qz;
    const bool r_b = d3 >= 0 && d4 <= d3;
    qx = r_b ? bx : qx; qy = r_b ? by : qy; qz = r_b ? bz : qz;
    const bool r_a = d1 <= 0 && d2 <= 0;
    qx = r_a ? ax : qx; qy = r_a ? ay : qy; qz = r_a ? az : qz;
    const double dx = qx - px, dy = qy - py, dz = qz - pz;
    out[i] = dx * dx + dy * dy + dz * dz;
  }
}

void For(int threads, size_t n, const std::function<void(size_t)>& fn) {
  if (threads == 1 || n < 2) {
    for (size_t i = 0; i < n; ++i) fn(i);
  } else {
    GlobalPool().ParallelFor(n, [&](size_t i, int) { fn(i); });
  }
}

}  // namespace

double SdfOptions::ResolvedVoxel(double longest_side_m) const {
  if (voxel_m > 0) return voxel_m;
  const double want = gap_m > 0 ? gap_m / 2.0 : longest_side_m / 256.0;
  return std::clamp(want, min_voxel_m, max_voxel_m);
}

std::shared_ptr<const Sdf> Sdf::Build(const TriMesh& mesh, const SdfOptions& opt) {
  IWM_CHECK(mesh.num_faces() > 0, "assets.sdf: mesh '", mesh.name, "' is empty");
  IWM_CHECK(opt.band_m > 0 && opt.margin_m >= 0 && opt.min_voxel_m > 0 && opt.max_voxel_m >= opt.min_voxel_m,
            "assets.sdf: bad options for '", mesh.name, "' (", opt.Key(), ")");
  const double t0 = ClockSeconds();
  auto sdf = std::shared_ptr<Sdf>(new Sdf());
  Sdf& s = *sdf;
  s.name_ = mesh.name;
  const auto query_ptr = std::make_shared<const MeshQuery>(mesh);
  const MeshQuery& query = *query_ptr;
  const Aabb box = BoundingBox(mesh);
  double h = opt.ResolvedVoxel(box.size().maxCoeff());
  IWM_CHECK(std::isfinite(h) && h > 0, "assets.sdf: voxel must be > 0 (got ", h, ")");
  const Vector3d lo = box.lo - Vector3d::Constant(opt.margin_m);
  const Vector3d ext = box.size() + Vector3d::Constant(2 * opt.margin_m);
  const int threads = opt.threads;
  double bs = 0, half_diag = 0;
  int c0 = 0, c1 = 0, c2 = 0;
  std::vector<double> coarse_d;
  std::vector<int> fine_list;
  // Per block: the table of faces its exact cells name, and per exact cell (in cell order) its
  // candidate list as indices into that table. Merged into flat arrays afterwards.
  struct BlockLists {
    std::vector<int32_t> table;
    std::vector<uint32_t> cell_len;
    std::vector<uint16_t> idx;
    std::vector<int32_t> wcell;   // winding cells: rank among the block's exact cells
    std::vector<uint8_t> wref;    // reference point (WindingRef)
    std::vector<float> wval;      // winding number there
  };
  std::vector<BlockLists> lists;
  std::vector<Vector3d> tri_a(mesh.num_faces()), tri_b(mesh.num_faces()), tri_c(mesh.num_faces());
  for (int f = 0; f < mesh.num_faces(); ++f) {
    tri_a[f] = mesh.vertices.row(mesh.faces(f, 0)).transpose();
    tri_b[f] = mesh.vertices.row(mesh.faces(f, 1)).transpose();
    tri_c[f] = mesh.vertices.row(mesh.faces(f, 2)).transpose();
  }
  // Pass: choose the voxel, then build. The voxel grows when the field would not fit in
  // max_memory_mb: first (at most 4 times) by a rough estimate from the fine-block count, then
  // (at most 3 times) by the exact-cell lists measured on a sample of 1 in `stride` blocks,
  // whose results are kept when the voxel stands.
  for (int pass = 0;; ++pass) {
  for (int attempt = 0;; ++attempt) {
    bs = kBlock * h;
    for (int k = 0; k < 3; ++k) s.nb_[k] = std::max(1, static_cast<int>(std::ceil(ext[k] / bs)));
    const double cells = double(s.nb_[0]) * s.nb_[1] * s.nb_[2] * kBlockVals;
    IWM_CHECK(cells < 4e9, "assets.sdf: lattice too large for '", mesh.name, "' (voxel ", h, " m)");
    for (int k = 0; k < 3; ++k) s.origin_[k] = lo[k] - 0.5 * (s.nb_[k] * bs - ext[k]);
    s.h_ = h;
    s.inv_h_ = 1.0 / h;
    s.band_ = opt.band_m;
    half_diag = 0.5 * std::sqrt(3.0) * bs;

    // Coarse lattice at block corners.
    c0 = s.nb_[0] + 1; c1 = s.nb_[1] + 1; c2 = s.nb_[2] + 1;
    s.coarse_.assign(static_cast<size_t>(c0) * c1 * c2, 0.f);
    coarse_d.assign(s.coarse_.size(), 0.0);
    For(threads, static_cast<size_t>(c0) * c1, [&](size_t ij) {
      const int i = static_cast<int>(ij / c1), j = static_cast<int>(ij % c1);
      double prev = -1;
      Vector3d prev_p;
      for (int k = 0; k < c2; ++k) {
        const Vector3d p = s.origin_ + bs * Vector3d(i, j, k);
        const double hint = prev >= 0 ? prev + (p - prev_p).norm() : -1;
        const double d = query.SignedDistance(p, hint);
        coarse_d[(ij)*c2 + k] = d;
        prev = std::abs(d);
        prev_p = p;
      }
    });
    for (size_t i = 0; i < coarse_d.size(); ++i) s.coarse_[i] = static_cast<float>(coarse_d[i]);

    // Fine blocks: every block that may hold a point with |d| <= band. The field is
    // 1-Lipschitz, so |d| >= |d(centre)| - half_diag inside a block.
    s.block_.assign(static_cast<size_t>(s.nb_[0]) * s.nb_[1] * s.nb_[2], -1);
    std::vector<unsigned char> fine_flag(s.block_.size(), 0);
    For(threads, static_cast<size_t>(s.nb_[0]) * s.nb_[1], [&](size_t ij) {
      const int i = static_cast<int>(ij / s.nb_[1]), j = static_cast<int>(ij % s.nb_[1]);
      for (int k = 0; k < s.nb_[2]; ++k) {
        double m = 1e300;
        for (int c = 0; c < 8; ++c) {
          const int ii = i + (c >> 2), jj = j + ((c >> 1) & 1), kk = k + (c & 1);
          m = std::min(m, std::abs(coarse_d[(static_cast<size_t>(ii) * c1 + jj) * c2 + kk]));
        }
        if (m - 2 * half_diag > opt.band_m) continue;  // no corner is near: the centre cannot be
        const Vector3d centre = s.origin_ + bs * Vector3d(i + 0.5, j + 0.5, k + 0.5);
        const double dc = std::abs(query.SignedDistance(centre, m + half_diag));
        fine_flag[(static_cast<size_t>(i) * s.nb_[1] + j) * s.nb_[2] + k] = dc - half_diag <= opt.band_m;
      }
    });
    fine_list.clear();
    for (size_t b = 0; b < fine_flag.size(); ++b)
      if (fine_flag[b]) {
        s.block_[b] = static_cast<int32_t>(fine_list.size());
        fine_list.push_back(static_cast<int>(b));
      }

    // Per fine block: values, exact-cell bits, bases, and exact-cell lists (measured on the
    // AutoMate sockets: 300-600 bytes per block; 800 allowed).
    const double estimate_mb = (fine_list.size() * (kBlockVals * 2.0 + 64.0 + 12.0 + 800.0) + s.block_.size() * 4.0 +
                                s.coarse_.size() * 4.0 + mesh.num_faces() * 241.0) / 1e6;
    if (opt.max_memory_mb <= 0 || estimate_mb <= opt.max_memory_mb || attempt == 4) break;
    h *= std::pow(estimate_mb / opt.max_memory_mb, 0.4) * 1.02;
  }
  s.num_fine_ = static_cast<int>(fine_list.size());
  s.scale_ = (opt.band_m + 3 * half_diag) / 32000.0;
  s.fine_.assign(static_cast<size_t>(s.num_fine_) * kBlockVals, 0);
  s.exact_.assign(static_cast<size_t>(s.num_fine_) * 8, 0);
  lists.assign(fine_list.size(), BlockLists{});
  const double inv_scale = 1.0 / s.scale_;
  const bool balanced = query.balanced();
  const double cell_r = 0.5 * std::sqrt(3.0) * h;  // half diagonal of a cell
  const double t_blocks = ClockSeconds();
  if (std::getenv("IWM_SDF_TRACE")) std::fprintf(stderr, "sdf trace: lattice %.2f s, voxel %.4g, %zu fine blocks\n", t_blocks - t0, h, fine_list.size());
  const size_t nfine = fine_list.size();
  const size_t stride = std::max<size_t>(1, nfine / 256);
  std::vector<unsigned char> done(nfine, 0);
  auto process = [&](size_t fi) {
    const int b = fine_list[fi];
    const int bi = b / (s.nb_[1] * s.nb_[2]), bj = (b / s.nb_[2]) % s.nb_[1], bk = b % s.nb_[2];
    int16_t* out = &s.fine_[fi * kBlockVals];
    BlockLists& bl = lists[fi];
    std::vector<double> dv(kBlockVals);
    std::vector<unsigned char> interior(kBlockVals), feature_at(kBlockVals), suspect_at(kBlockVals);
    std::vector<int> face_at(kBlockVals), ball, sel;
    std::vector<std::pair<double, int>> ranked, near2;
    std::vector<double> dd;
    double prev = -1, prev_sign = 1;
    int prev_face = -1;
    Vector3d prev_p;
    // Per-thread marks (generation counters never repeat, so no reset is needed between cells,
    // blocks or builds): a face already in the cell's list; its index in the block's table.
    thread_local std::vector<uint64_t> stamp;
    thread_local std::vector<std::pair<uint64_t, int>> table_pos;
    thread_local uint64_t generation = 0;
    if (stamp.size() < static_cast<size_t>(mesh.num_faces())) {
      stamp.assign(mesh.num_faces(), 0);
      table_pos.assign(mesh.num_faces(), {0, 0});
    }
    const uint64_t block_gen = ++generation;
    for (int a = 0; a < kBlockPts; ++a)
      for (int c = 0; c < kBlockPts; ++c) {
        // Serpentine order keeps consecutive points adjacent, so the hint stays tight.
        for (int e0 = 0; e0 < kBlockPts; ++e0) {
          const int e = (c & 1) ? kBlockPts - 1 - e0 : e0;
          const Vector3d p = s.origin_ + h * Vector3d(bi * kBlock + a, bj * kBlock + c, bk * kBlock + e);
          double hint = prev >= 0 ? prev + (p - prev_p).norm() : -1;
          // The previous point's closest face bounds the distance more tightly (the search
          // then visits fewer leaves; the bound only prunes, so the result is the same).
          if (prev_face >= 0) {
            int feature;
            const double df = (ClosestOnTriangle(p, tri_a[prev_face], tri_b[prev_face], tri_c[prev_face], &feature) - p).norm();
            hint = std::min(hint, df);
          }
          // Inside the previous point's distance ball the sign cannot change: only the unsigned
          // distance is needed (no winding number even near defects).
          MeshQuery::Signed sc;
          if (balanced && prev > 0 && prev > (p - prev_p).norm() * (1 + 1e-9)) {
            const MeshQuery::Closest cl = query.ClosestPoint(p, hint * hint * (1 + 1e-9) + 1e-30);
            sc.d = std::sqrt(cl.dist2) * (prev_sign < 0 ? -1.0 : 1.0);
            sc.face = cl.face;
            sc.feature = cl.feature;
            const unsigned bits = query.SuspectBits(cl.face);
            sc.suspect = bits != 0;
          } else {
            sc = query.SignedClosest(p, hint);
          }
          prev_sign = sc.d;
          prev_face = sc.face;
          const double d = sc.d;
          prev = std::abs(d);
          prev_p = p;
          const int at = (a * kBlockPts + c) * kBlockPts + e;
          out[at] = static_cast<int16_t>(std::clamp(std::round(d * inv_scale), -32767.0, 32767.0));
          dv[at] = out[at] * s.scale_;
          interior[at] = sc.feature == 0;
          feature_at[at] = static_cast<unsigned char>(sc.feature);
          face_at[at] = sc.face;
          suspect_at[at] = sc.suspect;
        }
      }
    uint64_t* bits = &s.exact_[fi * 8];
    for (int a = 0; a < kBlock; ++a)
      for (int c = 0; c < kBlock; ++c)
        for (int e = 0; e < kBlock; ++e) {
          const int at0 = (a * kBlockPts + c) * kBlockPts + e;
          int at[8];
          for (int k = 0; k < 8; ++k) at[k] = at0 + (k >> 2) * kBlockPts * kBlockPts + ((k >> 1) & 1) * kBlockPts + (k & 1);
          // A cell near a sharp or defective feature, or whose corners see faces bent by more
          // than kSharpDeg, is exact. One whose corners all see the inside of one face is
          // trilinear (the field is linear there). The rest ("mixed": several faces of a
          // smooth piece, or a smooth edge) are measured.
          // A corner whose sign came from the winding number (a defect is near) makes the cell
          // exact, with the winding-number sign (below).
          bool mixed = false, feature_seen = false, same_feature = !interior[at0], defect = false;
          const Vector3d n0 = query.face_normal(face_at[at0]);
          double dmin = 1e300, cos_min = 1;
          for (int k = 0; k < 8; ++k) {
            mixed |= face_at[at[k]] != face_at[at0] || !interior[at[k]];
            feature_seen |= !interior[at[k]];
            same_feature &= face_at[at[k]] == face_at[at0] && feature_at[at[k]] == feature_at[at0];
            cos_min = std::min(cos_min, query.face_normal(face_at[at[k]]).dot(n0));
            dmin = std::min(dmin, std::abs(dv[at[k]]));
            defect |= suspect_at[at[k]] != 0;
          }
          // All corners see the inside of one face: the field is linear in the cell.
          // Where no corner is within cell_r of the surface, no surface crosses the cell and its
          // sign is every corner's: the defect does not matter.
          // (The bounds below still need every corner's faces to be clean: between a buried
          // face and the one it duplicates the field is a tent, not an envelope of planes.)
          const bool any_suspect = defect;
          if (balanced) defect &= dmin <= cell_r;  // (open meshes: w changes off the surface too)
          if (!mixed && !defect) continue;
          // Cells that hold no point within the band need no accuracy.
          if (dmin - cell_r > opt.band_m) continue;
          // Corners see the insides of faces bent by at most theta (and no edge or vertex):
          // the field is a lower envelope of planes whose gradients differ by <= theta, and the
          // trilinear interpolant errs by at most theta h sqrt(3) / 4.
          const double theta = 2 * std::acos(std::clamp(cos_min, -1.0, 1.0));
          // The bounds below hold only when the corners' faces are all that is near: a face
          // meeting the cell's sphere that no corner sees and that turns away from all they see
          // (a thin wall or slot inside the cell) voids them.
          const Vector3d centre =
              s.origin_ + h * Vector3d(bi * kBlock + a + 0.5, bj * kBlock + c + 0.5, bk * kBlock + e + 0.5);
          auto intruder = [&]() {
            ball.clear();
            query.FacesWithin(centre, cell_r, &ball);
            for (int f : ball) {
              bool parallel = false;
              for (int k = 0; k < 8 && !parallel; ++k)
                parallel = face_at[at[k]] == f || query.face_normal(face_at[at[k]]).dot(query.face_normal(f)) >= kCosSeen;
              if (!parallel) return true;
            }
            return false;
          };
          const bool bounded = !any_suspect && !intruder();
          if (bounded && !feature_seen && theta * h * 0.45 <= kCellTolerance) continue;
          // All corners see one edge (or vertex) from afar: the field is the distance to a line
          // (point), smooth with Hessian trace 1/rho (2/rho), rho >= dmin - cell_r, and the
          // trilinear interpolant errs by at most h^2 trace / 8.
          if (same_feature && bounded) {
            const double rho = dmin - cell_r;
            const double trace = (feature_at[at0] >= 4 ? 2.0 : 1.0) / std::max(rho, 1e-12);
            if (rho > 0 && h * h * trace / 8 <= kCellTolerance) continue;
          }
          // Every face that can be closest to some point x of the cell: d(x) <= |d(centre)| +
          // cell_r, and the closest face to x lies within d(x) + cell_r of the centre.
          // (One search gathers the faces within the largest radius this can need, with their
          // distances: the closest distance dc and the ball follow from it.)
          const double dc_bound2 = std::pow(dmin + cell_r, 2) * (1 + 1e-9) + 1e-30;
          near2.clear();
          query.FacesWithinDist2(centre, (std::sqrt(dc_bound2) + 2 * cell_r + 1e-12) * (1 + 1e-9), &near2);
          double dc2 = dc_bound2;
          for (const auto& [d2, f] : near2) dc2 = std::min(dc2, d2);
          const double dc = std::sqrt(dc2);
          const double r_ball = dc + 2 * cell_r + 1e-12, r_ball2 = r_ball * r_ball;
          // Sorted by distance to the centre, so a search from x (|x - centre| <= delta) stops
          // at the first face with dist(centre) - delta >= the best found.
          ranked.clear();
          for (const auto& [d2, f] : near2)
            if (d2 <= r_ball2) ranked.emplace_back(std::sqrt(d2), f);
          if (ranked.empty()) {
            const int f = face_at[at0];
            int feature;
            ranked.emplace_back((ClosestOnTriangle(centre, tri_a[f], tri_b[f], tri_c[f], &feature) - centre).norm(), f);
          }
          std::sort(ranked.begin(), ranked.end());
          auto nearest = [&](const Vector3d& x, int* arg) {
            const double delta = (x - centre).norm() * (1 + 1e-12);
            double best = 1e300;
            for (const auto& [dist_c, f] : ranked) {
              if (dist_c - delta > 0 && (dist_c - delta) * (dist_c - delta) >= best) break;
              int feature;
              const double d2 = (ClosestOnTriangle(x, tri_a[f], tri_b[f], tri_c[f], &feature) - x).squaredNorm();
              if (d2 < best) {
                best = d2;
                *arg = f;
              }
            }
            return std::sqrt(best);
          };
          // Corners on faces bent by more than 25 degrees near the surface: a kink crosses the
          // cell. Otherwise the interpolation error is measured at the centre, the 6 face
          // centres and 8 points near the corners (where a kink can clip the cell), against the
          // exact distance to the candidates.
          // Does the trilinear value at fractional position fr miss the exact distance?
          auto off_by = [&](const double* fr) {
            double v = 0;
            for (int k = 0; k < 8; ++k)
              v += dv[at[k]] * ((k >> 2) ? fr[0] : 1 - fr[0]) * (((k >> 1) & 1) ? fr[1] : 1 - fr[1]) *
                   ((k & 1) ? fr[2] : 1 - fr[2]);
            int arg;
            return std::abs(std::abs(v) - nearest(centre + h * Vector3d(fr[0] - 0.5, fr[1] - 0.5, fr[2] - 0.5), &arg)) >
                   kCellTolerance;
          };
          bool exact = defect || (theta > 25.0 * 3.14159265358979323846 / 180.0 && dmin - cell_r < 0.0005);
          if (!exact) {
            // The 15 points at once (SIMD lanes, as nearest() scans for each): exact when any misses.
            constexpr int kPts = 15;
            double px[kPts], py[kPts], pz[kPts], pdelta[kPts], pbest[kPts], p2[kPts], pv[kPts];
            bool pact[kPts];
            for (int m = 0; m < kPts; ++m) {
              double fr[3];
              if (m < 7) {
                static constexpr int kFace[7][3] = {{1, 1, 1}, {0, 1, 1}, {2, 1, 1}, {1, 0, 1}, {1, 2, 1}, {1, 1, 0}, {1, 1, 2}};
                for (int k = 0; k < 3; ++k) fr[k] = 0.5 * kFace[m][k];
              } else {
                for (int k = 0; k < 3; ++k) fr[k] = (((m - 7) >> (2 - k)) & 1) ? 0.8 : 0.2;
              }
              double v = 0;
              for (int k = 0; k < 8; ++k)
                v += dv[at[k]] * ((k >> 2) ? fr[0] : 1 - fr[0]) * (((k >> 1) & 1) ? fr[1] : 1 - fr[1]) *
                     ((k & 1) ? fr[2] : 1 - fr[2]);
              pv[m] = v;
              const Vector3d x = centre + h * Vector3d(fr[0] - 0.5, fr[1] - 0.5, fr[2] - 0.5);
              px[m] = x[0]; py[m] = x[1]; pz[m] = x[2];
              pdelta[m] = (x - centre).norm() * (1 + 1e-12);
              pbest[m] = 1e300;
              pact[m] = true;
            }
            for (const auto& [dist_c, f] : ranked) {
              bool any = false;
              for (int m = 0; m < kPts; ++m)
                if (pact[m]) {
                  if (dist_c - pdelta[m] > 0 && (dist_c - pdelta[m]) * (dist_c - pdelta[m]) >= pbest[m]) pact[m] = false;
                  else any = true;
                }
              if (!any) break;
              TriangleDist2Lanes(px, py, pz, kPts, tri_a[f], tri_b[f], tri_c[f], p2);
              for (int m = 0; m < kPts; ++m)
                if (pact[m] && p2[m] < pbest[m]) pbest[m] = p2[m];
            }
            for (int m = 0; m < kPts && !exact; ++m) exact = std::abs(std::abs(pv[m]) - std::sqrt(pbest[m])) > kCellTolerance;
          }
          // Faces no corner sees can still be closest inside the cell (small faces, thin walls:
          // at 0.4 mm voxels the 15 points above miss some): measured again where each of the
          // nearest such faces comes closest to the cell.
          for (size_t j = 0, extra = 0; j < ranked.size() && extra < 12 && !exact; ++j) {
            const int f = ranked[j].second;
            bool seen = false, parallel = false;
            for (int k = 0; k < 8; ++k) {
              seen |= face_at[at[k]] == f;
              parallel |= query.face_normal(face_at[at[k]]).dot(query.face_normal(f)) >= kCosSeen;
            }
            if (seen) continue;
            // A face that meets the cell's sphere and turns away from every face the corners
            // see (a thin wall, a sliver) bends the field inside the cell: exact.
            if (!parallel && ranked[j].first <= cell_r) {
              exact = true;
              break;
            }
            ++extra;
            int feature;
            const Vector3d q = ClosestOnTriangle(centre, tri_a[f], tri_b[f], tri_c[f], &feature);
            double fr[3];
            for (int k = 0; k < 3; ++k) fr[k] = std::clamp((q[k] - centre[k]) / h + 0.5, 0.02, 0.98);
            exact = off_by(fr);
          }
          if (!exact) continue;
          const int cell = (a * kBlock + c) * kBlock + e;
          bits[cell >> 6] |= uint64_t{1} << (cell & 63);
          // The cell's list: the faces closest to the points of a 4^3 grid over the cell (of
          // the candidates above), and those within h/16 of closest at one of them (they can win
          // between grid points), so that the list is short; plus the corners' own faces.
          sel.clear();
          const uint64_t stamp_id = ++generation;
          auto add = [&](int f) {
            if (stamp[f] != stamp_id) {
              stamp[f] = stamp_id;
              sel.push_back(f);
            }
          };
          for (int k = 0; k < 8; ++k) add(face_at[at[k]]);
          // All 64 points at once, face by face (SIMD lanes); each point scans the ranked faces
          // until the next cannot come within `tie` of its best, as a point-by-point scan would.
          const double tie = h / 16;
          const size_t nr = ranked.size();
          dd.resize(64 * nr);
          // gused: how many ranked faces a point scanned (-1 while it still scans); gfinal: its
          // best distance then.
          double gx[64], gy[64], gz[64], gdelta[64], gbest[64], gfinal[64], g2[64];
          int64_t gused[64];
          for (int m = 0; m < 64; ++m) {
            const Vector3d x = centre + h * (Vector3d(m >> 4, (m >> 2) & 3, m & 3) / 3.0 - Vector3d::Constant(0.5));
            gx[m] = x[0]; gy[m] = x[1]; gz[m] = x[2];
            gdelta[m] = (x - centre).norm() * (1 + 1e-12);
            gbest[m] = 1e300;
            gfinal[m] = 1e300;
            gused[m] = -1;
          }
          size_t scanned = 0;
          for (; scanned < nr; ++scanned) {
            const double rj = ranked[scanned].first;
            int64_t active = 0;
            for (int m = 0; m < 64; ++m) {
              const bool act = gused[m] < 0;
              const bool stop = act && rj - gdelta[m] > gbest[m] + tie;
              gused[m] = stop ? static_cast<int64_t>(scanned) : gused[m];
              gfinal[m] = stop ? gbest[m] : gfinal[m];
              active += act && !stop;
            }
            if (active == 0) break;
            const int f = ranked[scanned].second;
            TriangleDist2Lanes(gx, gy, gz, 64, tri_a[f], tri_b[f], tri_c[f], g2);
            double* row = &dd[scanned * 64];
            // (Eigen's packet sqrt: correctly rounded as std::sqrt, without its errno branch.)
            Eigen::Map<Eigen::Array<double, 64, 1>> row_map(row);
            row_map = Eigen::Map<const Eigen::Array<double, 64, 1>>(g2).sqrt();
            for (int m = 0; m < 64; ++m) gbest[m] = std::min(gbest[m], row[m]);
          }
          for (int m = 0; m < 64; ++m)
            if (gused[m] < 0) {
              gused[m] = static_cast<int64_t>(scanned);
              gfinal[m] = gbest[m];
            }
          // A face joins when it comes within `tie` of the best at some point that scanned it.
          for (size_t j = 0; j < scanned; ++j) {
            const double* row = &dd[j * 64];
            int64_t hit = 0;
            for (int m = 0; m < 64; ++m) hit += (static_cast<int64_t>(j) < gused[m]) & (row[m] <= gfinal[m] + tie);
            if (hit) add(ranked[j].second);
          }
          // Near a defect the sign comes from the winding number: its value at a reference point
          // of the cell plus the signed crossings of the segment from there to the query point
          // with the faces that meet the cell (all of them join the list).
          // (Elsewhere the corner whose distance ball holds the point gives the sign, and some
          // corner's does when no surface crosses the cell.)
          bool winding = defect;
          if (dmin <= cell_r || !balanced)
            for (int f : sel) winding |= query.SuspectBits(f) != 0;
          if (winding) {
            for (const auto& [dist_c, f] : ranked)
              if (dist_c <= cell_r * (1 + 1e-9) + 1e-15) add(f);
            int best_ref = 0;
            double best_clear = -1;
            for (int r = 0; r < kWindingRefs && best_clear < 0.05 * h; ++r) {
              int arg;
              const double clear = nearest(centre + h * WindingRef(r), &arg);
              if (clear > best_clear * 1.5) {  // prefer the centre unless another point is clearly freer
                best_clear = clear;
                best_ref = r;
              }
            }
            bl.wcell.push_back(static_cast<int32_t>(bl.cell_len.size()));
            bl.wref.push_back(static_cast<uint8_t>(best_ref));
            bl.wval.push_back(balanced ? static_cast<float>(query.WindingNumber(centre + h * WindingRef(best_ref))) : 0.f);
          }
          std::sort(sel.begin(), sel.end());
          for (int f : sel) {
            if (table_pos[f].first != block_gen) {
              IWM_CHECK(bl.table.size() < 65535, "assets.sdf: too many faces near one block of '", mesh.name, "'");
              table_pos[f] = {block_gen, static_cast<int>(bl.table.size())};
              bl.table.push_back(f);
            }
            bl.idx.push_back(static_cast<uint16_t>(table_pos[f].second));
          }
          bl.cell_len.push_back(static_cast<uint32_t>(sel.size()));
        }
  };
  if (opt.max_memory_mb > 0 && pass < 3) {
    const size_t ns = (nfine + stride - 1) / stride;
    For(threads, ns, [&](size_t i) { process(i * stride); });
    double bytes = 0;
    for (size_t i = 0; i < ns; ++i) {
      const BlockLists& l = lists[i * stride];
      bytes += l.table.size() * 4.0 + l.cell_len.size() * 4.0 + l.idx.size() * 2.0 + l.wcell.size() * 9.0;
      done[i * stride] = 1;
    }
    const double est = (nfine * (kBlockVals * 2.0 + 64 + 8 + bytes / std::max<size_t>(ns, 1)) + s.block_.size() * 4.0 +
                        s.coarse_.size() * 4.0 + mesh.num_faces() * (kTriStride * 8.0 + 1) +
                        (balanced ? 0.0 : static_cast<double>(query.MemoryBytes()))) / 1e6;
    if (std::getenv("IWM_SDF_TRACE"))
      std::fprintf(stderr, "sdf trace: pass %d voxel %.4g sample %zu blocks: estimate %.1f MB\n", pass, h, ns, est);
    if (est > opt.max_memory_mb * 0.99) {
      // Measured: memory goes as about h^-1.6 (fine blocks as h^-2, exact cells per block grow).
      h *= std::pow(est / (0.99 * opt.max_memory_mb), 0.65) * 1.01;
      continue;
    }
  }
  For(threads, nfine, [&](size_t fi) {
    if (!done[fi]) process(fi);
  });
  break;
  }  // pass
  s.list_begin_.assign(1, 0);
  s.xbase_.assign(s.num_fine_, 0);
  s.xoff_.assign(1, 0);
  s.xidx_.clear();
  s.wcell_.clear();
  s.wref_.clear();
  s.wval_.clear();
  for (int fi = 0; fi < s.num_fine_; ++fi) {
    BlockLists& l = lists[fi];
    s.xbase_[fi] = static_cast<int32_t>(s.xoff_.size() - 1);
    s.list_.insert(s.list_.end(), l.table.begin(), l.table.end());
    s.list_begin_.push_back(static_cast<int32_t>(s.list_.size()));
    for (size_t j = 0; j < l.wcell.size(); ++j) {
      s.wcell_.push_back(s.xbase_[fi] + l.wcell[j]);
      s.wref_.push_back(l.wref[j]);
      s.wval_.push_back(l.wval[j]);
    }
    for (uint32_t n : l.cell_len) s.xoff_.push_back(s.xoff_.back() + n);
    s.xidx_.insert(s.xidx_.end(), l.idx.begin(), l.idx.end());
    l = BlockLists{};
  }
  s.tri_.resize(static_cast<size_t>(mesh.num_faces()) * kTriStride);
  s.trusted_.resize(mesh.num_faces());
  for (int f = 0; f < mesh.num_faces(); ++f) {
    double* t = &s.tri_[static_cast<size_t>(kTriStride) * f];
    for (int c = 0; c < 3; ++c)
      for (int k = 0; k < 3; ++k) t[3 * c + k] = mesh.vertices(mesh.faces(f, c), k);
    for (int feature = 0; feature < 7; ++feature) {  // face, 3 edge and 3 vertex pseudo-normals
      const Vector3d n = query.FeatureNormal(f, feature);
      for (int k = 0; k < 3; ++k) t[9 + 3 * feature + k] = n[k];
    }
    s.trusted_[f] = query.SuspectBits(f);
  }
  if (!query.balanced()) s.open_winding_ = query_ptr;
  s.build_s_ = ClockSeconds() - t0;
  if (std::getenv("IWM_SDF_TRACE")) std::fprintf(stderr, "sdf trace: built in %.2f s, %.1f MB\n", s.build_s_, s.MemoryBytes() / 1e6);
  // The estimate above can undershoot (exact-cell lists vary): rebuild coarser if over the cap.
  const double cap = opt.max_memory_mb * 1e6;
  if (opt.max_memory_mb > 0 && static_cast<double>(s.MemoryBytes()) > cap && h < 4 * opt.max_voxel_m) {
    SdfOptions coarser = opt;
    coarser.voxel_m = h * std::pow(s.MemoryBytes() / cap, 0.5) * 1.02;
    auto again = std::const_pointer_cast<Sdf>(Build(mesh, coarser));
    again->build_s_ += s.build_s_;
    return again;
  }
  return sdf;
}

}  // namespace iwm::assets
