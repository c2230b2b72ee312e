// BlockBuilder's steps before classification (sdf_build_block.h): SampleLattice (the 9^3
// lattice's closest points 8 per walk, then the signs in serpentine order), ReadCorners (a
// cell's corners as Classify reads them) and SearchCells (the face searches of the cells
// Classify will search, 8 per walk).
#include <algorithm>
#include <cmath>
#include <limits>

#include "assets/sdf_build_block.h"
#include "core/error.h"

namespace iwm::assets::sdf_build {

using Eigen::Vector3d;

namespace {

// The order in which SampleLattice walks the 9^3 lattice points, 8 at a time: the 64 whole
// 2x2x2 tiles of points 0..7 (snaking, so that consecutive tiles are neighbours), then the
// points on the far faces (index 8 on an axis) in strips two points wide: 92 walks, none of
// them repeating a point (tiles over all 9^3 would take 125, a quarter of their lanes repeats).
struct LatticeOrder {
  int at[Sdf::kBlockVals];
  LatticeOrder() {
    constexpr int n = Sdf::kBlockPts, last = n - 1;
    static_assert(last % 2 == 0, "the far face is what the 2x2x2 tiles leave");
    int k = 0, row = 0;
    auto add = [&](int a, int c, int e) { at[k++] = (a * n + c) * n + e; };
    for (int ta = 0; ta < last; ta += 2)
      for (int tc0 = 0; tc0 < last; tc0 += 2, ++row) {
        const int tc = (ta & 2) ? last - 2 - tc0 : tc0;
        for (int te0 = 0; te0 < last; te0 += 2) {
          const int te = (row & 1) ? last - 2 - te0 : te0;
          for (int m = 0; m < 8; ++m) add(ta + (m >> 2), tc + ((m >> 1) & 1), te + (m & 1));
        }
      }
    for (int c = 0; c < n; c += 2)  // a = last, all c and e
      for (int e = 0; e < n; ++e)
        for (int dc = 0; dc < 2 && c + dc < n; ++dc) add(last, c + dc, e);
    for (int a = 0; a < last; a += 2)  // c = last, a < last
      for (int e = 0; e < n; ++e)
        for (int da = 0; da < 2; ++da) add(a + da, last, e);
    for (int a = 0; a < last; a += 2)  // e = last, a and c < last
      for (int c = 0; c < last; ++c)
        for (int da = 0; da < 2; ++da) add(a + da, c, last);
    IWM_CHECK(k == Sdf::kBlockVals, "assets.sdf: the lattice order covers ", k, " of ",
              Sdf::kBlockVals, " points");
  }
};

}  // namespace

void BlockBuilder::SampleLattice() {
  // The closest points first, 8 lattice points per walk (MeshQuery::ClosestPoints: the faces
  // one search per point finds) in LatticeOrder, seeded with the previous walk's faces.
  static const LatticeOrder order;
  int seeds[MeshQuery::kPacket], num_seeds = 0;
  for (int k0 = 0; k0 < kBlockVals; k0 += MeshQuery::kPacket) {
    const int n = std::min(MeshQuery::kPacket, kBlockVals - k0);
    double xs[MeshQuery::kPacket], ys[MeshQuery::kPacket], zs[MeshQuery::kPacket],
        unbounded[MeshQuery::kPacket];
    for (int m = 0; m < n; ++m) {
      const int at = order.at[k0 + m];
      const Vector3d p =
          LatticePoint(at / (kBlockPts * kBlockPts), (at / kBlockPts) % kBlockPts, at % kBlockPts);
      xs[m] = p[0];
      ys[m] = p[1];
      zs[m] = p[2];
      unbounded[m] = 1e300;
    }
    MeshQuery::Closest found[MeshQuery::kPacket];
    q_.ClosestPoints(xs, ys, zs, n, unbounded, seeds, num_seeds, found);
    num_seeds = 0;
    for (int m = 0; m < n; ++m) {
      closest_[order.at[k0 + m]] = found[m];
      if (std::find(seeds, seeds + num_seeds, found[m].face) == seeds + num_seeds)
        seeds[num_seeds++] = found[m].face;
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
  double w_ref = std::numeric_limits<double>::quiet_NaN(),
         w_slack = 0;  // open meshes: last w, its bound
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
        out_.values[at] =
            static_cast<int16_t>(std::clamp(std::round(d * inv_scale_), -32767.0, 32767.0));
        dv_[at] = out_.values[at] * scale_;
        interior_[at] = sc.feature == 0;
        feature_at_[at] = static_cast<unsigned char>(sc.feature);
        face_at_[at] = sc.face;
        suspect_at_[at] = sc.suspect;
      }
    }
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

// Every cell's corners (corners_, for Classify), then the face searches of the cells Classify
// will search, 8 cells per walk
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
          const Corners& k = corners_[cell_] = ReadCorners();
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

}  // namespace iwm::assets::sdf_build
