// One fine block of Sdf::Build (see sdf_build.h): its lattice values, the class of each cell
// (trilinear or exact) and the face lists of its exact cells. The steps, in order:
// SampleLattice (9^3 exact signed distances, serpentine, with the sign carried inside the
// previous point's distance ball), then per cell Classify (bounds, candidate faces, measured
// interpolation error), and for exact cells ListFaces (the 4^3 grid rule) and WindingCell.
#include "assets/sdf_build_block.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "assets/sdf_internal.h"
#include "core/error.h"

namespace iwm::assets::sdf_build {

using Eigen::Vector3d;
using sdf_internal::kWindingRefs;
using sdf_internal::WindingRef;

// The winding numbers of pts, MeshQuery::kPacket per walk.
void WindingNumbersOf(const MeshQuery& q, const std::vector<Vector3d>& pts,
                      std::vector<double>* w) {
  w->resize(pts.size());
  for (size_t i = 0; i < pts.size(); i += MeshQuery::kPacket) {
    const int n = static_cast<int>(std::min<size_t>(MeshQuery::kPacket, pts.size() - i));
    double xs[MeshQuery::kPacket], ys[MeshQuery::kPacket], zs[MeshQuery::kPacket];
    for (int m = 0; m < n; ++m) {
      xs[m] = pts[i + m][0];
      ys[m] = pts[i + m][1];
      zs[m] = pts[i + m][2];
    }
    q.WindingNumbers(xs, ys, zs, n, &(*w)[i]);
  }
}

thread_local std::vector<uint64_t> BlockBuilder::stamp_;
thread_local std::vector<Vector3d> BlockBuilder::wpts_, BlockBuilder::cell_wpts_;
thread_local std::vector<int> BlockBuilder::wslot_, BlockBuilder::cell_wslot_;
thread_local std::vector<double> BlockBuilder::wres_;
thread_local std::vector<std::pair<double, int>> BlockBuilder::near_[kBlock * kBlock * kBlock];
thread_local std::vector<std::pair<uint64_t, int>> BlockBuilder::table_pos_;
thread_local std::vector<std::pair<uint64_t, int>> BlockBuilder::bound_pos_;
thread_local uint64_t BlockBuilder::generation_ = 0;

void BlockBuilder::SetCell(int a, int c, int e) {
  cell_ = (a * kBlock + c) * kBlock + e;
  const int at0 = (a * kBlockPts + c) * kBlockPts + e;
  for (int k = 0; k < 8; ++k)
    at_[k] = at0 + (k >> 2) * kBlockPts * kBlockPts + ((k >> 1) & 1) * kBlockPts + (k & 1);
  centre_ = lat_.origin +
            h_ * Vector3d(bi_ * kBlock + a + 0.5, bj_ * kBlock + c + 0.5, bk_ * kBlock + e + 0.5);
}

// The exact distance from x (|x - centre| <= delta) to the candidates, scanned by distance to
// the centre until the next cannot beat the best.
double BlockBuilder::Nearest(const Vector3d& x) const {
  const double delta = (x - centre_).norm() * (1 + 1e-12);
  double best = 1e300;
  for (const auto& [dist_c, f] : ranked_) {
    if (dist_c - delta > 0 && (dist_c - delta) * (dist_c - delta) >= best) break;
    int feature;
    const double d2 =
        (ClosestOnTriangle(x, pm_.a[f], pm_.b[f], pm_.c[f], &feature) - x).squaredNorm();
    best = std::min(best, d2);
  }
  return std::sqrt(best);
}

// Nearest's scan for n points at once across SIMD lanes (n a multiple of 8, so that the kernel
// runs full vectors; points not active from the start pad): the squared distance pbest from
// each active point to the candidates, scanned until the next cannot beat its best.
void BlockBuilder::NearestLanes(const double* px, const double* py, const double* pz,
                                const double* pdelta, bool* pact, int n, double* pbest) {
  double p2[kMaxLanes];
  for (const auto& [dist_c, f] : ranked_) {
    bool any = false;
    for (int m = 0; m < n; ++m)
      if (pact[m]) {
        if (dist_c - pdelta[m] > 0 && (dist_c - pdelta[m]) * (dist_c - pdelta[m]) >= pbest[m])
          pact[m] = false;
        else
          any = true;
      }
    if (!any) break;
    if (HasAvx512()) {
      NearestStepAvx512(px, py, pz, pact, n, BoundOf(f), pm_.a[f], pm_.b[f], pm_.c[f], pbest);
      continue;
    }
    Dist2(f, px, py, pz, n, p2);
    for (int m = 0; m < n; ++m)
      if (pact[m] && p2[m] < pbest[m]) pbest[m] = p2[m];
  }
}

// A face meeting the cell's sphere that no corner sees and that turns away from all they see
// (a thin wall or slot inside the cell) voids the analytic bounds.
bool BlockBuilder::Intruder() {
  const double r2 = cell_r_ * cell_r_;  // (the faces FacesWithin(centre, cell_r) finds)
  for (const auto& [d2, f] : near_[cell_]) {
    if (!(d2 <= r2)) continue;
    bool parallel = false;
    for (int k = 0; k < 8 && !parallel; ++k)
      parallel = face_at_[at_[k]] == f ||
                 q_.face_normal(face_at_[at_[k]]).dot(q_.face_normal(f)) >= kCosSeen;
    if (!parallel) return true;
  }
  return false;
}

// Probe m at fractional position fr of the cell: the trilinear value there and the point.
void BlockBuilder::SetProbe(int m, const double* fr, Probes* pr) const {
  double v = 0;
  for (int k = 0; k < 8; ++k) v += Weighted(dv_[at_[k]], k, fr);
  pr->v[m] = v;
  const Vector3d x = centre_ + h_ * Vector3d(fr[0] - 0.5, fr[1] - 0.5, fr[2] - 0.5);
  pr->x[m] = x[0];
  pr->y[m] = x[1];
  pr->z[m] = x[2];
  pr->delta[m] = (x - centre_).norm() * (1 + 1e-12);
  pr->best[m] = 1e300;
  pr->act[m] = true;
}

// Whether the trilinear value misses the exact distance at any of the n probes (measured in
// `lanes` lanes, the rest padded).
bool BlockBuilder::ProbesOff(int n, int lanes, Probes* pr) {
  PadLanes(n, lanes, pr->x, pr->y, pr->z, pr->delta, pr->best, pr->act);
  NearestLanes(pr->x, pr->y, pr->z, pr->delta, pr->act, lanes, pr->best);
  for (int m = 0; m < n; ++m)
    if (std::abs(std::abs(pr->v[m]) - std::sqrt(pr->best[m])) > kCellTolerance) return true;
  return false;
}

// The interpolation error measured at the centre, the 6 face centres and 8 points near the
// corners (where a kink can clip the cell), all 15 at once across SIMD lanes (NearestLanes; a
// 16th lane pads): true when any misses.
bool BlockBuilder::MeasuredOff() {
  constexpr int kPts = 15;
  Probes pr;
  for (int m = 0; m < kPts; ++m) {
    double fr[3];
    if (m < 7) {
      static constexpr int kFace[7][3] = {{1, 1, 1}, {0, 1, 1}, {2, 1, 1}, {1, 0, 1},
                                          {1, 2, 1}, {1, 1, 0}, {1, 1, 2}};
      for (int k = 0; k < 3; ++k) fr[k] = 0.5 * kFace[m][k];
    } else {
      for (int k = 0; k < 3; ++k) fr[k] = (((m - 7) >> (2 - k)) & 1) ? 0.8 : 0.2;
    }
    SetProbe(m, fr, &pr);
  }
  return ProbesOff(kPts, Probes::kLanes, &pr);
}

// Faces no corner sees can still be closest inside the cell (small faces, thin walls: at
// 0.4 mm voxels the 15 points miss some): measured again where each of the 12 nearest such
// faces comes closest to the cell, all at once (NearestLanes). True when the cell must be
// exact (whichever condition holds first: the answer is their "or").
bool BlockBuilder::UnseenFacesOff() {
  constexpr int kPts = 12;
  Probes pr;
  int n = 0;
  for (size_t j = 0; j < ranked_.size() && n < kPts; ++j) {
    const int f = ranked_[j].second;
    bool seen = false, parallel = false;
    for (int k = 0; k < 8; ++k) {
      seen |= face_at_[at_[k]] == f;
      parallel |= q_.face_normal(face_at_[at_[k]]).dot(q_.face_normal(f)) >= kCosSeen;
    }
    if (seen) continue;
    // A face that meets the cell's sphere and turns away from every face the corners see (a
    // thin wall, a sliver) bends the field inside the cell: exact.
    if (!parallel && ranked_[j].first <= cell_r_) return true;
    int feature;
    const Vector3d q = ClosestOnTriangle(centre_, pm_.a[f], pm_.b[f], pm_.c[f], &feature);
    double fr[3];
    for (int k = 0; k < 3; ++k) fr[k] = std::clamp((q[k] - centre_[k]) / h_ + 0.5, 0.02, 0.98);
    SetProbe(n++, fr, &pr);
  }
  if (n == 0) return false;
  return ProbesOff(n, n <= 8 ? 8 : Probes::kLanes, &pr);
}

// True when the cell must be exact. Leaves the candidate faces in ranked_ (exact cells only).
bool BlockBuilder::Classify() {
  // A cell near a sharp or defective feature, or whose corners see faces bent by more than
  // kSharpDeg, is exact. One whose corners all see the inside of one face is trilinear (the
  // field is linear there). The rest ("mixed": several faces of a smooth piece, or a smooth
  // edge) are measured. A corner whose sign came from the winding number (a defect is near)
  // makes the cell exact, with the winding-number sign (WindingCell).
  const Corners& k = corners_[cell_];  // (read by SearchCells)
  const int at0 = at_[0];
  const bool mixed = k.mixed, feature_seen = k.feature_seen, same_feature = k.same_feature,
             defect = k.defect, any_suspect = k.any_suspect;
  const double dmin = k.dmin, cos_min = k.cos_min;
  dmin_ = dmin;
  defect_ = defect;
  if (!mixed && !defect) return false;
  // Cells that hold no point within the band need no accuracy.
  if (dmin - cell_r_ > band_) return false;
  // Corners see the insides of faces bent by at most theta (and no edge or vertex): the field
  // is a lower envelope of planes whose gradients differ by <= theta, and the trilinear
  // interpolant errs by at most theta h sqrt(3) / 4 - when the corners' faces are all that is
  // near (no Intruder).
  const double theta = 2 * std::acos(std::clamp(cos_min, -1.0, 1.0));
  const bool bounded = !any_suspect && !Intruder();
  if (bounded && !feature_seen && theta * h_ * 0.45 <= kCellTolerance) return false;
  // All corners see one edge (or vertex) from afar: the field is the distance to a line
  // (point), smooth with Hessian trace 1/rho (2/rho), rho >= dmin - cell_r, and the trilinear
  // interpolant errs by at most h^2 trace / 8.
  if (same_feature && bounded) {
    const double rho = dmin - cell_r_;
    const double trace = (feature_at_[at0] >= 4 ? 2.0 : 1.0) / std::max(rho, 1e-12);
    if (rho > 0 && h_ * h_ * trace / 8 <= kCellTolerance) return false;
  }
  // The faces that can be closest to some point of the cell (SearchCells).
  IWM_CHECK(Searched(k), "assets.sdf: cell ", cell_, " of a block of '", pm_.mesh->name,
            "' was not searched");
  const std::vector<std::pair<double, int>>& near2 = near_[cell_];
  const double dc_bound2 = CentreBound2(k);
  double dc2 = dc_bound2;
  for (const auto& [d2, f] : near2) dc2 = std::min(dc2, d2);
  const double dc = std::sqrt(dc2);
  const double r_ball = dc + 2 * cell_r_ + 1e-12, r_ball2 = r_ball * r_ball;
  // Sorted by distance to the centre, so a search from x (|x - centre| <= delta) stops at the
  // first face with dist(centre) - delta >= the best found.
  ranked_.clear();
  for (const auto& [d2, f] : near2)
    if (d2 <= r_ball2) ranked_.emplace_back(std::sqrt(d2), f);
  if (ranked_.empty()) ranked_.emplace_back(DistTo(face_at_[at0], centre_), face_at_[at0]);
  std::sort(ranked_.begin(), ranked_.end());
  // Corners on faces bent by more than 25 degrees near the surface: a kink crosses the cell.
  // Otherwise the interpolation error is measured.
  if (defect || (theta > 25.0 * 3.14159265358979323846 / 180.0 && dmin - cell_r_ < 0.0005))
    return true;
  return MeasuredOff() || UnseenFacesOff();
}

// The exact cell's list: the faces closest to the points of a 4^3 grid over the cell (of the
// candidates), and those within h/16 of closest at one of them (they can win between grid
// points), so that the list is short; plus the corners' own faces.
void BlockBuilder::ListFaces() {
  sel_.clear();
  stamp_id_ = ++generation_;
  for (int k = 0; k < 8; ++k) Add(face_at_[at_[k]]);
  // All 64 points at once, face by face (SIMD lanes); each point scans the ranked faces until
  // the next cannot come within `tie` of its best, as a point-by-point scan would.
  const double tie = h_ / 16;
  const size_t nr = ranked_.size();
  dd_.resize(64 * nr);
  // The points octant-major (point m: octant m >> 3, corner m & 7 of it; the order does not
  // change the result). gused: how many ranked faces a point scanned (-1 while it still
  // scans); gfinal: its best distance then.
  double gx[64], gy[64], gz[64], gdelta[64], gbest[64], gfinal[64];
  int64_t gused[64];
  double ox[8], oy[8], oz[8], orad[8];
  for (int m = 0; m < 64; ++m) {
    const int o = m >> 3, l = m & 7;
    const Vector3d x =
        centre_ + h_ * (Vector3d(2 * (o >> 2) + (l >> 2), 2 * ((o >> 1) & 1) + ((l >> 1) & 1),
                                 2 * (o & 1) + (l & 1)) /
                            3.0 -
                        Vector3d::Constant(0.5));
    gx[m] = x[0];
    gy[m] = x[1];
    gz[m] = x[2];
    gdelta[m] = (x - centre_).norm() * (1 + 1e-12);
    gbest[m] = 1e300;
    gfinal[m] = 1e300;
    gused[m] = -1;
  }
  // Octant centres and radius (h sqrt(3) / 6): the distance to a face at an octant's point is
  // at least its distance at the centre minus the radius (1-Lipschitz); the radius holds a
  // margin for rounding (far above it, far below tie: it hardly costs a skip).
  const double orad1 = h_ * (std::sqrt(3.0) / 6) * (1 + 1e-9) + 1e-9;
  for (int o = 0; o < 8; ++o) {
    const Vector3d c =
        centre_ +
        h_ * (Vector3d(2 * (o >> 2) + 0.5, 2 * ((o >> 1) & 1) + 0.5, 2 * (o & 1) + 0.5) / 3.0 -
              Vector3d::Constant(0.5));
    ox[o] = c[0];
    oy[o] = c[1];
    oz[o] = c[2];
    orad[o] = orad1;
  }
  size_t scanned = 0;
  for (; scanned < nr; ++scanned) {
    if (StopScans(ranked_[scanned].first, tie, scanned, gdelta, gbest, gfinal, gused) == 0) break;
    const int f = ranked_[scanned].second;
    if (HasAvx512())
      FacePointsAvx512(gx, gy, gz, gused, scanned > 0 ? &BoundOf(f) : nullptr, tie, pm_.a[f],
                       pm_.b[f], pm_.c[f], &dd_[scanned * 64], gbest);
    else
      FaceOctants(gx, gy, gz, gused, ox, oy, oz, orad, scanned > 0, tie, pm_.a[f], pm_.b[f],
                  pm_.c[f], &dd_[scanned * 64], gbest);
  }
  for (int m = 0; m < 64; ++m)
    if (gused[m] < 0) {
      gused[m] = static_cast<int64_t>(scanned);
      gfinal[m] = gbest[m];
    }
  // A face joins when it comes within `tie` of the best at some point that scanned it.
  for (size_t j = 0; j < scanned; ++j)
    if (TieHits(&dd_[j * 64], static_cast<int64_t>(j), gused, gfinal, tie)) Add(ranked_[j].second);
}

// Near a defect the sign comes from the winding number: its value at a reference point of the
// cell plus the signed crossings of the segment from there to the query point with the faces
// that meet the cell (all of them join the list). (Elsewhere the corner whose distance ball
// holds the point gives the sign, and some corner's does when no surface crosses the cell.)
void BlockBuilder::WindingCell() {
  bool winding = defect_;
  if (dmin_ <= cell_r_ || !balanced_)
    for (int f : sel_) winding |= q_.SuspectBits(f) != 0;
  if (!winding) return;
  for (const auto& [dist_c, f] : ranked_)
    if (dist_c <= cell_r_ * (1 + 1e-9) + 1e-15) Add(f);
  int best_ref = 0;
  double best_clear = -1;
  for (int r = 0; r < kWindingRefs && best_clear < 0.05 * h_; ++r) {
    const double clear = Nearest(centre_ + h_ * WindingRef(r));
    if (clear > best_clear * 1.5) {  // prefer the centre unless another point is clearly freer
      best_clear = clear;
      best_ref = r;
    }
  }
  BlockLists& bl = *out_.lists;
  bl.wcell.push_back(static_cast<int32_t>(bl.cell_len.size()));
  bl.wref.push_back(static_cast<uint8_t>(best_ref));
  bl.wval.push_back(0.f);
  if (balanced_) {  // evaluated with the block's other cells' (FinishWinding)
    cell_wpts_.push_back(centre_ + h_ * WindingRef(best_ref));
    cell_wslot_.push_back(static_cast<int>(bl.wval.size() - 1));
  }
}

// The winding numbers of the block's winding cells (closed meshes), 8 per walk.
void BlockBuilder::FinishWinding() {
  WindingNumbersOf(q_, cell_wpts_, &wres_);
  for (size_t i = 0; i < cell_wslot_.size(); ++i)
    out_.lists->wval[cell_wslot_[i]] = static_cast<float>(wres_[i]);
  cell_wpts_.clear();
  cell_wslot_.clear();
}

// Appends the cell's list (sorted faces, as indices into the block's table).
void BlockBuilder::StoreList() {
  BlockLists& bl = *out_.lists;
  std::sort(sel_.begin(), sel_.end());
  for (int f : sel_) {
    if (table_pos_[f].first != block_gen_) {
      IWM_CHECK(bl.table.size() < 65535, "assets.sdf: too many faces near one block of '",
                pm_.mesh->name, "'");
      table_pos_[f] = {block_gen_, static_cast<int>(bl.table.size())};
      bl.table.push_back(f);
    }
    bl.idx.push_back(static_cast<uint16_t>(table_pos_[f].second));
  }
  bl.cell_len.push_back(static_cast<uint32_t>(sel_.size()));
}

void BuildFineBlock(const PreparedMesh& pm, const Lattice& lat, int block, double scale,
                    double band, BlockOut out) {
  BlockBuilder(pm, lat, block, scale, band, out).Run();
}

}  // namespace iwm::assets::sdf_build
