// One fine block of Sdf::Build (see sdf_build.h): its lattice values, the class of each cell
// (trilinear or exact) and the face lists of its exact cells. The steps, in order:
// SampleLattice (9^3 exact signed distances, serpentine, with the sign carried inside the
// previous point's distance ball), then per cell Classify (bounds, candidate faces, measured
// interpolation error), and for exact cells ListFaces (the 4^3 grid rule) and WindingCell.
#include <algorithm>
#include <cmath>
#include <limits>

#include "assets/sdf_build.h"
#include "assets/sdf_build_lanes.h"
#include "assets/sdf_internal.h"
#include "core/error.h"

namespace iwm::assets::sdf_build {
namespace {

using Eigen::Vector3d;
using sdf_internal::kWindingRefs;
using sdf_internal::WindingRef;
constexpr int kBlock = Sdf::kBlock, kBlockPts = Sdf::kBlockPts, kBlockVals = Sdf::kBlockVals;
// A cell whose trilinear interpolant errs by more than this (bounded analytically, or measured
// at 7 points against the exact distance) takes the exact path. 6 um keeps the measured maximum
// over dense random samples of all 90 AutoMate sockets under 0.02 mm (docs/assets.md).
constexpr double kCellTolerance = 6e-6;
// A face within a cell that no corner sees, at more than this angle to all the faces they see,
// makes the cell exact (cos 20 degrees).
constexpr double kCosSeen = 0.9397;
// Open meshes: a lattice point takes the side of the last evaluated winding number when the
// bound on how far w moved since leaves it farther than this from 0.5 (more than the
// hierarchical evaluation's error).
constexpr double kWindingMargin = 0.2;

// The winding numbers of pts, MeshQuery::kPacket per walk.
void WindingNumbersOf(const MeshQuery& q, const std::vector<Vector3d>& pts, std::vector<double>* w) {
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

// Value v of corner k (bit 2: x, bit 1: y, bit 0: z) times its trilinear weight at fractional
// position fr (multiplied in this order).
double Weighted(double v, int k, const double* fr) {
  return v * ((k >> 2) ? fr[0] : 1 - fr[0]) * (((k >> 1) & 1) ? fr[1] : 1 - fr[1]) * ((k & 1) ? fr[2] : 1 - fr[2]);
}

// The work on one block; its members are the block's samples and the current cell.
class BlockBuilder {
 public:
  BlockBuilder(const PreparedMesh& pm, const Lattice& lat, int block, double scale, double band, BlockOut out)
      : pm_(pm), q_(*pm.query), lat_(lat), scale_(scale), inv_scale_(1.0 / scale), band_(band), out_(out), h_(lat.h),
        cell_r_(0.5 * std::sqrt(3.0) * lat.h), balanced_(q_.balanced()) {
    bi_ = block / (lat.nb[1] * lat.nb[2]);
    bj_ = (block / lat.nb[2]) % lat.nb[1];
    bk_ = block % lat.nb[2];
  }

  void Run() {
    SampleLattice();
    // Per-thread marks (generation counters never repeat, so no reset is needed between cells,
    // blocks or builds): a face already in the cell's list; its index in the block's table.
    if (stamp_.size() < static_cast<size_t>(q_.num_faces())) {
      stamp_.assign(q_.num_faces(), 0);
      table_pos_.assign(q_.num_faces(), {0, 0});
      bound_pos_.assign(q_.num_faces(), {0, 0});
    }
    block_gen_ = ++generation_;
    SearchCells();
    for (int a = 0; a < kBlock; ++a)
      for (int c = 0; c < kBlock; ++c)
        for (int e = 0; e < kBlock; ++e) {
          SetCell(a, c, e);
          if (!Classify()) continue;
          const int cell = cell_;
          out_.exact_bits[cell >> 6] |= uint64_t{1} << (cell & 63);
          ListFaces();
          WindingCell();
          StoreList();
        }
    FinishWinding();
  }

 private:
  void SampleLattice();
  Vector3d LatticePoint(int a, int c, int e) const {
    return lat_.origin + h_ * Vector3d(bi_ * kBlock + a, bj_ * kBlock + c, bk_ * kBlock + e);
  }
  void SetCell(int a, int c, int e);
  // The current cell's corners as Classify reads them.
  struct Corners {
    bool mixed = false, feature_seen = false, same_feature = false, defect = false, any_suspect = false;
    double dmin = 1e300, cos_min = 1;
  };
  Corners ReadCorners() const;
  // Whether Classify searches the faces near the cell (not settled by its corners alone), and
  // the squared bound on the distance from its centre to the surface.
  bool Searched(const Corners& k) const { return (k.mixed || k.defect) && !(k.dmin - cell_r_ > band_); }
  double CentreBound2(const Corners& k) const { return std::pow(k.dmin + cell_r_, 2) * (1 + 1e-9) + 1e-30; }
  void SearchCells();
  bool Classify();
  double Nearest(const Vector3d& x) const;
  static constexpr int kMaxLanes = 16;
  void NearestLanes(const double* px, const double* py, const double* pz, const double* pdelta, bool* pact, int n,
                    double* pbest);
  bool Intruder();
  bool MeasuredOff();
  bool UnseenFacesOff();
  void ListFaces();
  void WindingCell();
  void FinishWinding();
  void StoreList();
  void Add(int f) {
    if (stamp_[f] != stamp_id_) {
      stamp_[f] = stamp_id_;
      sel_.push_back(f);
    }
  }
  // The face's bound (FaceBound), made once per block.
  const FaceBound& BoundOf(int f) {
    std::pair<uint64_t, int>& at = bound_pos_[f];
    if (at.first != block_gen_) {
      at = {block_gen_, static_cast<int>(bounds_.size())};
      bounds_.push_back(MakeFaceBound(MakeTriangleEdges(pm_.a[f], pm_.b[f], pm_.c[f])));
    }
    return bounds_[at.second];
  }
  void Dist2(int f, const double* xs, const double* ys, const double* zs, int n, double* out) const {
    TriangleDist2Lanes(xs, ys, zs, n, pm_.a[f], pm_.b[f], pm_.c[f], out);
  }
  double DistTo(int f, const Vector3d& x) const {
    int feature;
    return (ClosestOnTriangle(x, pm_.a[f], pm_.b[f], pm_.c[f], &feature) - x).norm();
  }

  const PreparedMesh& pm_;
  const MeshQuery& q_;
  const Lattice& lat_;
  const double scale_, inv_scale_, band_;
  const BlockOut out_;
  const double h_, cell_r_;
  const bool balanced_;
  int bi_ = 0, bj_ = 0, bk_ = 0;
  uint64_t block_gen_ = 0;
  // The block's lattice points: the quantised value in metres, the closest face and feature,
  // whether the sign came from the winding number.
  double dv_[kBlockVals];
  int face_at_[kBlockVals];
  MeshQuery::Closest closest_[kBlockVals];
  double w_at_[kBlockVals];  // closed meshes: the winding number where the sign needs it
  unsigned char interior_[kBlockVals], feature_at_[kBlockVals], suspect_at_[kBlockVals];
  // The current cell: its corners' lattice indices, centre, nearest corner distance, whether a
  // corner's sign came from the winding number, the candidate faces by distance to the centre.
  int at_[8], cell_ = 0;
  Vector3d centre_;
  double dmin_ = 0;
  bool defect_ = false;
  std::vector<int> sel_;
  std::vector<std::pair<double, int>> ranked_;
  std::vector<double> dd_;
  uint64_t stamp_id_ = 0;
  static thread_local std::vector<uint64_t> stamp_;
  // Winding numbers evaluated in batches: the points, where the results go, the results.
  static thread_local std::vector<Vector3d> wpts_, cell_wpts_;
  static thread_local std::vector<int> wslot_, cell_wslot_;
  static thread_local std::vector<double> wres_;
  // Per cell of the block (cell order) that Classify searches: the faces within the search
  // radius of its centre with their squared distances (SearchCells).
  static thread_local std::vector<std::pair<double, int>> near_[kBlock * kBlock * kBlock];
  static thread_local std::vector<std::pair<uint64_t, int>> table_pos_;
  static thread_local std::vector<std::pair<uint64_t, int>> bound_pos_;  // a face's slot in bounds_
  std::vector<FaceBound> bounds_;
  static thread_local uint64_t generation_;
};

thread_local std::vector<uint64_t> BlockBuilder::stamp_;
thread_local std::vector<Vector3d> BlockBuilder::wpts_, BlockBuilder::cell_wpts_;
thread_local std::vector<int> BlockBuilder::wslot_, BlockBuilder::cell_wslot_;
thread_local std::vector<double> BlockBuilder::wres_;
thread_local std::vector<std::pair<double, int>> BlockBuilder::near_[kBlock * kBlock * kBlock];
thread_local std::vector<std::pair<uint64_t, int>> BlockBuilder::table_pos_;
thread_local std::vector<std::pair<uint64_t, int>> BlockBuilder::bound_pos_;
thread_local uint64_t BlockBuilder::generation_ = 0;

void BlockBuilder::SampleLattice() {
  // The closest points first, a 2x2x2 tile of lattice points per walk (MeshQuery::ClosestPoints:
  // the faces one search per point finds), seeded with the previous tile's faces; the tiles
  // snake through the block so that the seeds are near. Tiles at the far faces repeat points.
  static_assert((kBlockPts - 1) % 2 == 0, "tiles start at 0, 2, ..., kBlockPts - 1");
  int seeds[MeshQuery::kPacket], num_seeds = 0, row = 0;
  for (int ta = 0; ta < kBlockPts; ta += 2)
    for (int tc0 = 0; tc0 < kBlockPts; tc0 += 2, ++row) {
      const int tc = (ta & 2) ? kBlockPts - 1 - tc0 : tc0;
      for (int te0 = 0; te0 < kBlockPts; te0 += 2) {
        const int te = (row & 1) ? kBlockPts - 1 - te0 : te0;
        double xs[MeshQuery::kPacket], ys[MeshQuery::kPacket], zs[MeshQuery::kPacket], unbounded[MeshQuery::kPacket];
        int at[MeshQuery::kPacket];
        for (int m = 0; m < MeshQuery::kPacket; ++m) {
          const int a = std::min(ta + (m >> 2), kBlockPts - 1), c = std::min(tc + ((m >> 1) & 1), kBlockPts - 1),
                    e = std::min(te + (m & 1), kBlockPts - 1);
          const Vector3d p = LatticePoint(a, c, e);
          xs[m] = p[0];
          ys[m] = p[1];
          zs[m] = p[2];
          unbounded[m] = 1e300;
          at[m] = (a * kBlockPts + c) * kBlockPts + e;
        }
        MeshQuery::Closest found[MeshQuery::kPacket];
        q_.ClosestPoints(xs, ys, zs, MeshQuery::kPacket, unbounded, seeds, num_seeds, found);
        num_seeds = 0;
        for (int m = 0; m < MeshQuery::kPacket; ++m) {
          closest_[at[m]] = found[m];
          if (std::find(seeds, seeds + num_seeds, found[m].face) == seeds + num_seeds) seeds[num_seeds++] = found[m].face;
        }
      }
    }
  // Then the signs, point by point in serpentine order (consecutive points adjacent). On a
  // closed mesh, which points take the winding number's sign is known from the distances alone
  // (those outside the previous point's ball whose closest feature's normal is not trusted):
  // their winding numbers are evaluated first, 8 per walk.
  std::fill(w_at_, w_at_ + kBlockVals, std::numeric_limits<double>::quiet_NaN());
  if (balanced_) {
    wpts_.clear();
    wslot_.clear();
    double prev = -1;
    Vector3d prev_p;
    for (int a = 0; a < kBlockPts; ++a)
      for (int c = 0; c < kBlockPts; ++c)
        for (int e0 = 0; e0 < kBlockPts; ++e0) {
          const int e = (c & 1) ? kBlockPts - 1 - e0 : e0;
          const Vector3d p = LatticePoint(a, c, e);
          const int at = (a * kBlockPts + c) * kBlockPts + e;
          const bool carried = prev > 0 && prev > (p - prev_p).norm() * (1 + 1e-9);
          if (!carried && q_.SignNeedsWinding(p, closest_[at])) {
            wpts_.push_back(p);
            wslot_.push_back(at);
          }
          prev = std::sqrt(closest_[at].dist2);
          prev_p = p;
        }
    WindingNumbersOf(q_, wpts_, &wres_);
    for (size_t i = 0; i < wslot_.size(); ++i) w_at_[wslot_[i]] = wres_[i];
  }
  double prev = -1, prev_sign = 1;
  double w_ref = std::numeric_limits<double>::quiet_NaN(), w_slack = 0;  // open meshes: last w, its bound
  Vector3d prev_p;
  for (int a = 0; a < kBlockPts; ++a)
    for (int c = 0; c < kBlockPts; ++c) {
      for (int e0 = 0; e0 < kBlockPts; ++e0) {
        const int e = (c & 1) ? kBlockPts - 1 - e0 : e0;
        const Vector3d p = LatticePoint(a, c, e);
        const int at = (a * kBlockPts + c) * kBlockPts + e;
        const MeshQuery::Closest& cl = closest_[at];
        // Inside the previous point's distance ball the sign cannot change: only the unsigned
        // distance is needed (no winding number even near defects).
        MeshQuery::Signed sc;
        if (balanced_ && prev > 0 && prev > (p - prev_p).norm() * (1 + 1e-9)) {
          sc.d = std::sqrt(cl.dist2) * (prev_sign < 0 ? -1.0 : 1.0);
          sc.face = cl.face;
          sc.feature = cl.feature;
          sc.suspect = q_.SuspectBits(cl.face) != 0;
        } else if (!balanced_) {
          // Open boundaries: w varies, but by at most the step times WindingGradientBound
          // inside the previous point's (surface-free) ball; the side of the last evaluated w
          // is carried while that bound keeps it clear of 0.5.
          const double step = (p - prev_p).norm();
          int side = 0;
          if (std::isfinite(w_ref) && prev > step * (1 + 1e-9)) {
            const double room = std::abs(w_ref - 0.5) - kWindingMargin - w_slack;
            w_slack += step * q_.WindingGradientBound(p, step, std::max(room, 0.0) / step);
            if (std::abs(w_ref - 0.5) - kWindingMargin - w_slack > 0) side = w_ref >= 0.5 ? 1 : -1;
          } else {
            w_ref = std::numeric_limits<double>::quiet_NaN();
          }
          sc = q_.Sign(p, cl, side);
          if (std::isfinite(sc.w)) {
            w_ref = sc.w;
            w_slack = 0;
          }
        } else {
          sc = q_.Sign(p, cl, 0, w_at_[at]);  // (w_at_ is set wherever Sign needs it)
        }
        prev_sign = sc.d;
        const double d = sc.d;
        prev = std::abs(d);
        prev_p = p;
        out_.values[at] = static_cast<int16_t>(std::clamp(std::round(d * inv_scale_), -32767.0, 32767.0));
        dv_[at] = out_.values[at] * scale_;
        interior_[at] = sc.feature == 0;
        feature_at_[at] = static_cast<unsigned char>(sc.feature);
        face_at_[at] = sc.face;
        suspect_at_[at] = sc.suspect;
      }
    }
}

void BlockBuilder::SetCell(int a, int c, int e) {
  cell_ = (a * kBlock + c) * kBlock + e;
  const int at0 = (a * kBlockPts + c) * kBlockPts + e;
  for (int k = 0; k < 8; ++k) at_[k] = at0 + (k >> 2) * kBlockPts * kBlockPts + ((k >> 1) & 1) * kBlockPts + (k & 1);
  centre_ = lat_.origin + h_ * Vector3d(bi_ * kBlock + a + 0.5, bj_ * kBlock + c + 0.5, bk_ * kBlock + e + 0.5);
}

// The exact distance from x (|x - centre| <= delta) to the candidates, scanned by distance to
// the centre until the next cannot beat the best.
double BlockBuilder::Nearest(const Vector3d& x) const {
  const double delta = (x - centre_).norm() * (1 + 1e-12);
  double best = 1e300;
  for (const auto& [dist_c, f] : ranked_) {
    if (dist_c - delta > 0 && (dist_c - delta) * (dist_c - delta) >= best) break;
    int feature;
    const double d2 = (ClosestOnTriangle(x, pm_.a[f], pm_.b[f], pm_.c[f], &feature) - x).squaredNorm();
    best = std::min(best, d2);
  }
  return std::sqrt(best);
}

// Nearest's scan for n points at once across SIMD lanes (n a multiple of 8, so that the kernel
// runs full vectors; points not active from the start pad): the squared distance pbest from
// each active point to the candidates, scanned until the next cannot beat its best.
void BlockBuilder::NearestLanes(const double* px, const double* py, const double* pz, const double* pdelta, bool* pact,
                                int n, double* pbest) {
  double p2[kMaxLanes];
  for (const auto& [dist_c, f] : ranked_) {
    bool any = false;
    for (int m = 0; m < n; ++m)
      if (pact[m]) {
        if (dist_c - pdelta[m] > 0 && (dist_c - pdelta[m]) * (dist_c - pdelta[m]) >= pbest[m]) pact[m] = false;
        else any = true;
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
      parallel = face_at_[at_[k]] == f || q_.face_normal(face_at_[at_[k]]).dot(q_.face_normal(f)) >= kCosSeen;
    if (!parallel) return true;
  }
  return false;
}

// The interpolation error measured at the centre, the 6 face centres and 8 points near the
// corners (where a kink can clip the cell), all 15 at once across SIMD lanes (NearestLanes; a
// 16th lane pads): true when any misses.
bool BlockBuilder::MeasuredOff() {
  constexpr int kPts = 15, kLanes = 16;
  double px[kLanes], py[kLanes], pz[kLanes], pdelta[kLanes], pbest[kLanes], pv[kLanes];
  bool pact[kLanes];
  for (int m = 0; m < kPts; ++m) {
    double fr[3];
    if (m < 7) {
      static constexpr int kFace[7][3] = {{1, 1, 1}, {0, 1, 1}, {2, 1, 1}, {1, 0, 1}, {1, 2, 1}, {1, 1, 0}, {1, 1, 2}};
      for (int k = 0; k < 3; ++k) fr[k] = 0.5 * kFace[m][k];
    } else {
      for (int k = 0; k < 3; ++k) fr[k] = (((m - 7) >> (2 - k)) & 1) ? 0.8 : 0.2;
    }
    double v = 0;
    for (int k = 0; k < 8; ++k) v += Weighted(dv_[at_[k]], k, fr);
    pv[m] = v;
    const Vector3d x = centre_ + h_ * Vector3d(fr[0] - 0.5, fr[1] - 0.5, fr[2] - 0.5);
    px[m] = x[0]; py[m] = x[1]; pz[m] = x[2];
    pdelta[m] = (x - centre_).norm() * (1 + 1e-12);
    pbest[m] = 1e300;
    pact[m] = true;
  }
  PadLanes(kPts, kLanes, px, py, pz, pdelta, pbest, pact);
  NearestLanes(px, py, pz, pdelta, pact, kLanes, pbest);
  for (int m = 0; m < kPts; ++m)
    if (std::abs(std::abs(pv[m]) - std::sqrt(pbest[m])) > kCellTolerance) return true;
  return false;
}

// Faces no corner sees can still be closest inside the cell (small faces, thin walls: at
// 0.4 mm voxels the 15 points miss some): measured again where each of the 12 nearest such
// faces comes closest to the cell, all at once (NearestLanes). True when the cell must be
// exact (whichever condition holds first: the answer is their "or").
bool BlockBuilder::UnseenFacesOff() {
  constexpr int kPts = 12, kLanes = 16;
  double px[kLanes], py[kLanes], pz[kLanes], pdelta[kLanes], pbest[kLanes], pv[kLanes];
  bool pact[kLanes];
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
    double v = 0;
    for (int k = 0; k < 8; ++k) v += Weighted(dv_[at_[k]], k, fr);
    pv[n] = v;
    const Vector3d x = centre_ + h_ * Vector3d(fr[0] - 0.5, fr[1] - 0.5, fr[2] - 0.5);
    px[n] = x[0]; py[n] = x[1]; pz[n] = x[2];
    pdelta[n] = (x - centre_).norm() * (1 + 1e-12);
    pbest[n] = 1e300;
    pact[n] = true;
    ++n;
  }
  if (n == 0) return false;
  const int lanes = n <= 8 ? 8 : kLanes;
  PadLanes(n, lanes, px, py, pz, pdelta, pbest, pact);
  NearestLanes(px, py, pz, pdelta, pact, lanes, pbest);
  for (int m = 0; m < n; ++m)
    if (std::abs(std::abs(pv[m]) - std::sqrt(pbest[m])) > kCellTolerance) return true;
  return false;
}

BlockBuilder::Corners BlockBuilder::ReadCorners() const {
  const int at0 = at_[0];
  Corners k;
  k.same_feature = !interior_[at0];
  const Vector3d n0 = q_.face_normal(face_at_[at0]);
  for (int c = 0; c < 8; ++c) {
    k.mixed |= face_at_[at_[c]] != face_at_[at0] || !interior_[at_[c]];
    k.feature_seen |= !interior_[at_[c]];
    k.same_feature &= face_at_[at_[c]] == face_at_[at0] && feature_at_[at_[c]] == feature_at_[at0];
    k.cos_min = std::min(k.cos_min, q_.face_normal(face_at_[at_[c]]).dot(n0));
    k.dmin = std::min(k.dmin, std::abs(dv_[at_[c]]));
    k.defect |= suspect_at_[at_[c]] != 0;
  }
  // All corners see the inside of one face: the field is linear in the cell. Where no corner
  // is within cell_r of the surface, no surface crosses the cell and its sign is every
  // corner's: the defect does not matter. (The bounds in Classify still need every corner's
  // faces to be clean: between a buried face and the one it duplicates the field is a tent,
  // not an envelope of planes.)
  k.any_suspect = k.defect;
  if (balanced_) k.defect &= k.dmin <= cell_r_;  // (open meshes: w changes off the surface too)
  return k;
}

// The face searches of the cells Classify will search, 8 cells per walk
// (MeshQuery::FacesWithinDist2s), 2x2x2 tiles of cells at a time: every face that can be
// closest to some point x of the cell. d(x) <= |d(centre)| + cell_r, and the closest face to x
// lies within d(x) + cell_r of the centre; one search gathers the faces within the largest
// radius this can need, with their distances (Classify takes the closest distance and the ball
// from them, Intruder the faces within cell_r).
void BlockBuilder::SearchCells() {
  constexpr int kPacket = MeshQuery::kPacket;
  double xs[kPacket], ys[kPacket], zs[kPacket], radius[kPacket];
  std::vector<std::pair<double, int>>* out[kPacket];
  int pending = 0;
  auto flush = [&]() {
    if (pending > 0) q_.FacesWithinDist2s(xs, ys, zs, pending, radius, out);
    pending = 0;
  };
  for (int ta = 0; ta < kBlock; ta += 2)
    for (int tc = 0; tc < kBlock; tc += 2)
      for (int te = 0; te < kBlock; te += 2)
        for (int m = 0; m < 8; ++m) {
          SetCell(ta + (m >> 2), tc + ((m >> 1) & 1), te + (m & 1));
          const Corners k = ReadCorners();
          if (!Searched(k)) continue;
          near_[cell_].clear();
          xs[pending] = centre_[0];
          ys[pending] = centre_[1];
          zs[pending] = centre_[2];
          radius[pending] = (std::sqrt(CentreBound2(k)) + 2 * cell_r_ + 1e-12) * (1 + 1e-9);
          out[pending] = &near_[cell_];
          if (++pending == kPacket) flush();
        }
  flush();
}

// True when the cell must be exact. Leaves the candidate faces in ranked_ (exact cells only).
bool BlockBuilder::Classify() {
  // A cell near a sharp or defective feature, or whose corners see faces bent by more than
  // kSharpDeg, is exact. One whose corners all see the inside of one face is trilinear (the
  // field is linear there). The rest ("mixed": several faces of a smooth piece, or a smooth
  // edge) are measured. A corner whose sign came from the winding number (a defect is near)
  // makes the cell exact, with the winding-number sign (WindingCell).
  const Corners k = ReadCorners();
  const int at0 = at_[0];
  const bool mixed = k.mixed, feature_seen = k.feature_seen, same_feature = k.same_feature, defect = k.defect,
             any_suspect = k.any_suspect;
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
  IWM_CHECK(Searched(k), "assets.sdf: cell ", cell_, " of a block of '", pm_.mesh->name, "' was not searched");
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
  if (defect || (theta > 25.0 * 3.14159265358979323846 / 180.0 && dmin - cell_r_ < 0.0005)) return true;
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
    const Vector3d x = centre_ + h_ * (Vector3d(2 * (o >> 2) + (l >> 2), 2 * ((o >> 1) & 1) + ((l >> 1) & 1),
                                                2 * (o & 1) + (l & 1)) / 3.0 - Vector3d::Constant(0.5));
    gx[m] = x[0]; gy[m] = x[1]; gz[m] = x[2];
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
    const Vector3d c = centre_ + h_ * (Vector3d(2 * (o >> 2) + 0.5, 2 * ((o >> 1) & 1) + 0.5, 2 * (o & 1) + 0.5) / 3.0 -
                                       Vector3d::Constant(0.5));
    ox[o] = c[0]; oy[o] = c[1]; oz[o] = c[2];
    orad[o] = orad1;
  }
  size_t scanned = 0;
  for (; scanned < nr; ++scanned) {
    if (StopScans(ranked_[scanned].first, tie, scanned, gdelta, gbest, gfinal, gused) == 0) break;
    const int f = ranked_[scanned].second;
    if (HasAvx512())
      FacePointsAvx512(gx, gy, gz, gused, scanned > 0 ? &BoundOf(f) : nullptr, tie, pm_.a[f], pm_.b[f], pm_.c[f],
                       &dd_[scanned * 64], gbest);
    else
      FaceOctants(gx, gy, gz, gused, ox, oy, oz, orad, scanned > 0, tie, pm_.a[f], pm_.b[f], pm_.c[f],
                  &dd_[scanned * 64], gbest);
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
  for (size_t i = 0; i < cell_wslot_.size(); ++i) out_.lists->wval[cell_wslot_[i]] = static_cast<float>(wres_[i]);
  cell_wpts_.clear();
  cell_wslot_.clear();
}

// Appends the cell's list (sorted faces, as indices into the block's table).
void BlockBuilder::StoreList() {
  BlockLists& bl = *out_.lists;
  std::sort(sel_.begin(), sel_.end());
  for (int f : sel_) {
    if (table_pos_[f].first != block_gen_) {
      IWM_CHECK(bl.table.size() < 65535, "assets.sdf: too many faces near one block of '", pm_.mesh->name, "'");
      table_pos_[f] = {block_gen_, static_cast<int>(bl.table.size())};
      bl.table.push_back(f);
    }
    bl.idx.push_back(static_cast<uint16_t>(table_pos_[f].second));
  }
  bl.cell_len.push_back(static_cast<uint32_t>(sel_.size()));
}

}  // namespace

void BuildFineBlock(const PreparedMesh& pm, const Lattice& lat, int block, double scale, double band, BlockOut out) {
  BlockBuilder(pm, lat, block, scale, band, out).Run();
}

}  // namespace iwm::assets::sdf_build
