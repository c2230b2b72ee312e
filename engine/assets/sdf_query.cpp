// The SDF's queries: trilinear samples, exact cells (candidate faces, winding cells) and
// the small accessors. The batched Query is in sdf_query_batch.cpp, the build in sdf.cpp, files
// in sdf_io.cpp.
#include <algorithm>
#include <cmath>
#include <cstring>

#include "assets/mesh_query.h"
#include "assets/sdf.h"
#include "assets/sdf_internal.h"
#include "core/error.h"

namespace iwm::assets {
namespace {
// The 8 corner values of the cell whose first corner is p (x stride sx, y stride sy).
template <class T>
inline void CellCorners(const T* p, int sx, int sy, double* v) {
  v[0] = p[0];
  v[1] = p[1];
  v[2] = p[sy];
  v[3] = p[sy + 1];
  v[4] = p[sx];
  v[5] = p[sx + 1];
  v[6] = p[sx + sy];
  v[7] = p[sx + sy + 1];
}
}  // namespace

using Eigen::Vector3d;
using sdf_internal::SegmentCrossing;
using sdf_internal::WindingRef;

// Exact inlines ClosestOnTriangleInline (mesh_query.h): the out-of-line ClosestOnTriangle
// call spilled every register of Exact around each listed face; same expressions, same bits.

Eigen::Vector3d Sdf::extent() const { return kBlock * h_ * Vector3d(nb_[0], nb_[1], nb_[2]); }

size_t Sdf::MemoryBytes() const {
  return sizeof(Sdf) + block_.size() * sizeof(int32_t) + coarse_.size() * sizeof(float) +
         fine_.size() * sizeof(int16_t) + xbase_.size() * 4 + xoff_.size() * 4 + xidx_.size() * 2 +
         list_begin_.size() * 4 + list_.size() * 4 + tri_.size() * sizeof(double) +
         trusted_.size() + exact_.size() * 8 + wcell_.size() * 4 + wref_.size() + wval_.size() * 4 +
         (open_winding_ ? open_winding_->MemoryBytes() : 0);
}

int Sdf::ExactRank(int fb, int cell) const {
  const uint64_t* w = &exact_[static_cast<size_t>(fb) * 8];
  int rank = xbase_[fb];
  for (int k = 0; k < (cell >> 6); ++k) rank += __builtin_popcountll(w[k]);
  return rank + __builtin_popcountll(w[cell >> 6] & ((uint64_t{1} << (cell & 63)) - 1));
}

double Sdf::Exact(const double* x, int fb, int cell, const double* corner, const double* frac,
                  double trilinear, double* g) const {
  const int rank = ExactRank(fb, cell);
  const int32_t* table = &list_[list_begin_[fb]];
  const uint16_t* idx = &xidx_[xoff_[rank]];
  const int n = static_cast<int>(xoff_[rank + 1] - xoff_[rank]);
  double best = 1e300;
  int best_face = -1, best_feature = 0;
  Vector3d best_q;
  const Vector3d p(x[0], x[1], x[2]);
  constexpr int kKeep = 64;
  double d2s[kKeep];
  for (int k = 0; k < n; ++k) {
    const int f = table[idx[k]];
    const double* t = &tri_[kTriStride * static_cast<size_t>(f)];
    int feature;
    const Vector3d q =
        ClosestOnTriangleInline(p, Vector3d(t[0], t[1], t[2]), Vector3d(t[3], t[4], t[5]),
                                Vector3d(t[6], t[7], t[8]), &feature);
    const double d2 = (q - p).squaredNorm();
    if (k < kKeep) d2s[k] = d2;
    if (d2 < best) {
      best = d2;
      best_face = f;
      best_feature = feature;
      best_q = q;
    }
  }
  if (best_face < 0) return trilinear;
  const double u = std::sqrt(best);
  const double* t = &tri_[kTriStride * static_cast<size_t>(best_face)];
  const Vector3d n0(t[9], t[10], t[11]);
  // Sign from the closest feature's pseudo-normal (exact on a clean mesh), checked as
  // MeshQuery does. Near defects: from a corner whose (exact) distance ball holds the point,
  // since the sign cannot change inside it; else from the lattice.
  double sign = trilinear < 0 ? -1.0 : 1.0;
  // Every face tied for closest (coincident sheets, touching pieces) must agree.
  bool known = false;
  // A winding cell: w(p) = w(reference) + the signed crossings of the segment reference -> p
  // (entering a face from its front adds 1); inside where w >= 0.5. It overrides the
  // pseudo-normal, which near a defect can disagree with w even inside a trusted face.
  const auto wit =
      wcell_.empty() ? wcell_.end() : std::lower_bound(wcell_.begin(), wcell_.end(), rank);
  if (wit != wcell_.end() && *wit == rank) {
    const size_t j = static_cast<size_t>(wit - wcell_.begin());
    const Vector3d ref =
        p + h_ * (Vector3d(0.5 - frac[0], 0.5 - frac[1], 0.5 - frac[2]) + WindingRef(wref_[j]));
    double wn = wval_[j];
    if (open_winding_) {
      wn = open_winding_->WindingNumber(p);  // open boundaries: w is not piecewise constant
    } else {
      for (int k = 0; k < n; ++k) {
        const double* tf = &tri_[kTriStride * static_cast<size_t>(table[idx[k]])];
        wn += SegmentCrossing(ref, p, tf);
      }
    }
    sign = wn >= 0.5 ? -1.0 : 1.0;
    known = true;
  }
  const double tie2 = best * (1 + 1e-9) + 1e-24;
  bool tied_ok = !known, tied_seen = false;
  for (int k = 0; k < n && tied_ok; ++k) {
    if (k < kKeep && d2s[k] > tie2) continue;
    const int f = table[idx[k]];
    int feature = best_feature;
    Vector3d q = best_q;
    const double* tf = &tri_[kTriStride * static_cast<size_t>(f)];
    if (f != best_face) {
      q = ClosestOnTriangleInline(p, Vector3d(tf[0], tf[1], tf[2]), Vector3d(tf[3], tf[4], tf[5]),
                                  Vector3d(tf[6], tf[7], tf[8]), &feature);
      if ((q - p).squaredNorm() > tie2) continue;
    }
    const uint8_t suspect = trusted_[f];
    bool ok = suspect == 0;  // a face touching a defect anywhere: w may not follow its normal
    double s_f = 0;
    if (ok) {
      const Vector3d r = p - q;
      const Vector3d nf(tf[9], tf[10], tf[11]);
      const Vector3d pn(tf[9 + 3 * feature], tf[10 + 3 * feature], tf[11 + 3 * feature]);
      const double sd = r.dot(pn);
      ok = sd != 0;
      if (feature >= 1 && feature <= 3)
        ok &= (r.dot(nf) < 0) == (r.dot(pn - nf) < 0);
      else if (feature >= 4)
        ok &= std::abs(sd) >= 0.5 * u * pn.norm();
      s_f = sd < 0 ? -1.0 : 1.0;
    }
    if (!ok || (tied_seen && s_f != sign)) {
      tied_ok = false;
      break;
    }
    sign = s_f;
    tied_seen = true;
  }
  if (!known && tied_ok && tied_seen) known = true;
  if (!known) {
    sign = trilinear < 0 ? -1.0 : 1.0;
    // The corner whose distance ball holds the point with the widest margin (on a clean mesh
    // all such corners agree; where pieces overlap or sheets coincide they may not).
    double margin = 0;
    for (int k = 0; k < 8; ++k) {
      const Vector3d off((((k >> 2) & 1) - frac[0]) * h_, (((k >> 1) & 1) - frac[1]) * h_,
                         ((k & 1) - frac[2]) * h_);
      const double m = std::abs(corner[k]) - off.norm();
      if (m > margin) {
        margin = m;
        sign = corner[k] < 0 ? -1.0 : 1.0;
      }
    }
  }
  if (g) {
    Vector3d dir = u > 1e-12 ? Vector3d((p - best_q) * (sign / u)) : n0;
    g[0] = dir[0];
    g[1] = dir[1];
    g[2] = dir[2];
  }
  return sign * u;
}

double Sdf::Sample(double x_in, double y_in, double z_in, double* g) const {
  const double x = x_in, y = y_in, z = z_in;
  if (std::isnan(x) || std::isnan(y) || std::isnan(z)) {  // no cell to look up: NaN out
    if (g) g[0] = g[1] = g[2] = std::nan("");
    return std::nan("");
  }
  const double u[3] = {(x - origin_[0]) * inv_h_, (y - origin_[1]) * inv_h_,
                       (z - origin_[2]) * inv_h_};
  double cu[3], out[3];
  int ci[3];
  double f[3];
  bool outside = false;
  for (int k = 0; k < 3; ++k) {
    const double n = nb_[k] * kBlock;
    const double c = std::clamp(u[k], 0.0, n * (1 - 1e-12));
    out[k] = (u[k] - c) * h_;
    outside |= out[k] != 0;
    cu[k] = c;
    ci[k] = std::min(static_cast<int>(c), nb_[k] * kBlock - 1);
    f[k] = c - ci[k];
  }
  const int bi = ci[0] >> 3, bj = ci[1] >> 3, bk = ci[2] >> 3;
  const int32_t fb = block_[(bi * nb_[1] + bj) * nb_[2] + bk];
  double v[8];
  double cell_size;
  int exact_cell = -1;
  if (fb >= 0) {
    const int16_t* base = &fine_[static_cast<size_t>(fb) * kBlockVals];
    const int li = ci[0] & 7, lj = ci[1] & 7, lk = ci[2] & 7;
    const int16_t* p = base + (li * kBlockPts + lj) * kBlockPts + lk;
    constexpr int sx = kBlockPts * kBlockPts, sy = kBlockPts;
    CellCorners(p, sx, sy, v);
    for (double& e : v) e *= scale_;
    cell_size = h_;
    const int cell = (li * kBlock + lj) * kBlock + lk;
    if ((exact_[static_cast<size_t>(fb) * 8 + (cell >> 6)] >> (cell & 63)) & 1) exact_cell = cell;
  } else {
    const int c1 = nb_[1] + 1, c2 = nb_[2] + 1;
    const float* p = &coarse_[(static_cast<size_t>(bi) * c1 + bj) * c2 + bk];
    const int sx = c1 * c2, sy = c2;
    CellCorners(p, sx, sy, v);
    for (int k = 0; k < 3; ++k) f[k] = (cu[k] - (ci[k] & ~7)) / kBlock;
    cell_size = kBlock * h_;
  }
  // v index bits: x (4), y (2), z (1).
  const double fx = f[0], fy = f[1], fz = f[2];
  const double gx = 1 - fx, gy = 1 - fy, gz = 1 - fz;
  const double y00 = v[0] * gz + v[1] * fz, y01 = v[2] * gz + v[3] * fz;
  const double y10 = v[4] * gz + v[5] * fz, y11 = v[6] * gz + v[7] * fz;
  const double x0 = y00 * gy + y01 * fy, x1 = y10 * gy + y11 * fy;
  double val = x0 * gx + x1 * fx;
  if (g) {
    const double inv = 1.0 / cell_size;
    g[0] = (x1 - x0) * inv;
    g[1] = ((y01 - y00) * gx + (y11 - y10) * fx) * inv;
    const double z00 = v[1] - v[0], z01 = v[3] - v[2], z10 = v[5] - v[4], z11 = v[7] - v[6];
    g[2] = ((z00 * gy + z01 * fy) * gx + (z10 * gy + z11 * fy) * fx) * inv;
  }
  if (exact_cell >= 0 && !outside) {
    const double xs[3] = {x_in, y_in, z_in};
    return Exact(xs, fb, exact_cell, v, f, val, g);
  }
  if (outside) {
    const double o = std::sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2]);
    val += o;
    if (g)
      for (int k = 0; k < 3; ++k) g[k] = out[k] / o;
  }
  return val;
}

const void* Sdf::BlockEntry(const double* p) const {
  int b[3];
  for (int k = 0; k < 3; ++k) {
    const double u = (p[k] - origin_[k]) * inv_h_;
    b[k] = ClampCell(u, nb_[k] * kBlock) >> 3;
  }
  return &block_[(b[0] * nb_[1] + b[1]) * nb_[2] + b[2]];
}

int64_t Sdf::CountExact(const double* points, int64_t n) const {
  int64_t count = 0;
  for (int64_t i = 0; i < n; ++i) {
    int c[3];
    bool inside = true;
    for (int k = 0; k < 3; ++k) {
      const double u = (points[3 * i + k] - origin_[k]) * inv_h_;
      inside &= u >= 0 && u < nb_[k] * kBlock;
      c[k] = ClampCell(u, nb_[k] * kBlock);
    }
    const int32_t fb = block_[((c[0] >> 3) * nb_[1] + (c[1] >> 3)) * nb_[2] + (c[2] >> 3)];
    if (!inside || fb < 0) continue;
    const int cell = ((c[0] & 7) * kBlock + (c[1] & 7)) * kBlock + (c[2] & 7);
    count += (exact_[static_cast<size_t>(fb) * 8 + (cell >> 6)] >> (cell & 63)) & 1;
  }
  return count;
}

double Sdf::Value(const Vector3d& p) const { return Sample(p[0], p[1], p[2], nullptr); }

double Sdf::ValueAndGradient(const Vector3d& p, Vector3d* grad) const {
  double g[3];
  const double v = Sample(p[0], p[1], p[2], g);
  *grad = Vector3d(g[0], g[1], g[2]);
  return v;
}

}  // namespace iwm::assets
