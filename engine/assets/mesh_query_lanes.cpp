// MeshQuery's packet queries (up to kPacket points per walk, across SIMD lanes), its winding
// numbers (WindingNumber is the one-point case of WindingNumbers) and the branch-free
// point-triangle kernel's lane loop. Builds with -fno-math-errno (CMakeLists.txt): the square
// roots run across lanes.
#include <algorithm>
#include <cmath>
#include <cstdint>

#include "assets/mesh_query.h"
#include "core/error.h"

namespace iwm::assets {
namespace {

using Eigen::Vector3d;
constexpr double kInv4Pi = 0.25 / 3.14159265358979323846;
constexpr double kBeta = 2.0;  // far-field acceptance: distance > kBeta * radius

// atan2(y, x), branch-free so that it runs across SIMD lanes (libm's does not), within a few
// ulp: |t| = min/max of |x|, |y| is reduced to |u| <= tan(pi/16) around tan(k pi/8), k = 0..2,
// and atan(u) summed from its series to u^25 (the next term is below 1e-20). Signs and zeros
// as std::atan2 (atan2(+-0, -x) = +-pi) except atan2(+-0, -0), +-0 here. (Written so that GCC
// vectorizes it: std::signbit keeps the lane loop scalar.)
inline double Atan2Lanes(double y, double x) {
  constexpr double kPi = 3.14159265358979323846;
  constexpr double kTan1 = 0.19891236737965800691;  // tan(pi/16)
  constexpr double kTan2 = 0.41421356237309504880;  // tan(pi/8)
  constexpr double kTan3 = 0.66817863791929891999;  // tan(3 pi/16)
  const double ax = std::abs(x), ay = std::abs(y);
  const bool swap = ay > ax;
  const double hi = swap ? ay : ax, lo = swap ? ax : ay;
  const double t = lo / (hi > 0 ? hi : 1.0);  // (0 / 0 is 0; the division runs in every lane)
  const bool k1 = t > kTan1 && t <= kTan3, k2 = t > kTan3;
  const double c = k2 ? 1.0 : (k1 ? kTan2 : 0.0);
  const double base = k2 ? 0.25 * kPi : (k1 ? 0.125 * kPi : 0.0);
  const double u = (t - c) / (1 + t * c), z = u * u;
  // Horner in z: the sum over k = 0..12 of (-1)^k z^k / (2k + 1) (spelled out: a loop here
  // keeps the caller's lane loop from vectorizing).
  const double poly =
      1.0 +
      z * (-1.0 / 3 +
           z * (1.0 / 5 +
                z * (-1.0 / 7 +
                     z * (1.0 / 9 +
                          z * (-1.0 / 11 +
                               z * (1.0 / 13 +
                                    z * (-1.0 / 15 +
                                         z * (1.0 / 17 +
                                              z * (-1.0 / 19 +
                                                   z * (1.0 / 21 +
                                                        z * (-1.0 / 23 + z * (1.0 / 25))))))))))));
  double r = base + u * poly;
  r = swap ? 0.5 * kPi - r : r;
  r = x < 0 ? kPi - r : r;
  return std::copysign(r, y);
}

// The signed solid angle of triangle ABC seen from p (Van Oosterom and Strackee), written out
// per coordinate for SIMD lanes.
inline double SolidAngle(double px, double py, double pz, const TriangleEdges& t) {
  const double ax = t.ax - px, ay = t.ay - py, az = t.az - pz;
  const double bx = t.bx - px, by = t.by - py, bz = t.bz - pz;
  const double cx = t.cx - px, cy = t.cy - py, cz = t.cz - pz;
  const double la = std::sqrt(ax * ax + ay * ay + az * az),
               lb = std::sqrt(bx * bx + by * by + bz * bz),
               lc = std::sqrt(cx * cx + cy * cy + cz * cz);
  const double num = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx);
  const double ab = ax * bx + ay * by + az * bz, bc = bx * cx + by * cy + bz * cz,
               ca = cx * ax + cy * ay + cz * az;
  const double den = la * lb * lc + ab * lc + bc * la + ca * lb;
  return 2.0 * Atan2Lanes(num, den);
}

// TriangleDist2Lanes' loop, inlined into the packet walks' clones.
__attribute__((always_inline)) inline void TriDist2(const double* xs, const double* ys,
                                                    const double* zs, int n, const Vector3d& a,
                                                    const Vector3d& b, const Vector3d& c,
                                                    double* out) {
  const TriangleEdges t = MakeTriangleEdges(a, b, c);
  for (int i = 0; i < n; ++i) out[i] = TriangleDist2At(t, xs[i], ys[i], zs[i]);
}

// Squared distances from the kPacket points (xs, ys, zs) to the box [lo, hi] (0 inside).
inline void BoxDist2Lanes(const double* xs, const double* ys, const double* zs, const Vector3d& lo,
                          const Vector3d& hi, double* out) {
  for (int m = 0; m < MeshQuery::kPacket; ++m) {
    const double ex = std::max(std::max(lo[0] - xs[m], 0.0), xs[m] - hi[0]);
    const double ey = std::max(std::max(lo[1] - ys[m], 0.0), ys[m] - hi[1]);
    const double ez = std::max(std::max(lo[2] - zs[m], 0.0), zs[m] - hi[2]);
    out[m] = ex * ex + ey * ey + ez * ez;
  }
}

}  // namespace

__attribute__((target_clones("avx512f", "default"))) void TriangleDist2Lanes(
    const double* xs, const double* ys, const double* zs, int n, const Vector3d& a,
    const Vector3d& b, const Vector3d& c, double* out) {
  TriDist2(xs, ys, zs, n, a, b, c, out);
}

void MeshQuery::ClosestPoints(const double* xs, const double* ys, const double* zs, int n,
                              const double* max_dist2, const int* seeds, int num_seeds,
                              Closest* out) const {
  IWM_CHECK(n >= 1 && n <= kPacket, "MeshQuery::ClosestPoints: ", n, " points (expected 1..",
            kPacket, ")");
  for (int s = 0; s < num_seeds; ++s)
    IWM_CHECK(seeds[s] >= 0 && seeds[s] < num_faces(), "MeshQuery::ClosestPoints: seed face ",
              seeds[s], " (expected 0..", num_faces() - 1, ")");
  ClosestPacket(xs, ys, zs, n, max_dist2, seeds, num_seeds, out);
}

// The walk of ClosestPoint for 8 lanes at once (lanes past n repeat point 0): a box is opened
// while any lane may find a face at or below its best there, children are visited nearer
// (summed over the lanes) first, and every opened leaf's triangles are measured in all lanes
// (TriDist2, the bits of ClosestOnTriangle). Each lane keeps its (distance, face) minimum, as
// NearestVisitor does, so each result is ClosestPoint's.
__attribute__((target_clones("avx512f", "default"))) void MeshQuery::ClosestPacket(
    const double* xs0, const double* ys0, const double* zs0, int n, const double* max_dist2,
    const int* seeds, int num_seeds, Closest* out) const {
  alignas(64) double xs[kPacket], ys[kPacket], zs[kPacket], best[kPacket], d2[kPacket], bl[kPacket],
      br[kPacket];
  alignas(64) int64_t bf[kPacket];
  for (int m = 0; m < kPacket; ++m) {
    const int src = m < n ? m : 0;
    xs[m] = xs0[src];
    ys[m] = ys0[src];
    zs[m] = zs0[src];
    best[m] = max_dist2[src];
    bf[m] = -1;
  }
  auto take = [&](int64_t face) {
    for (int m = 0; m < kPacket; ++m) {
      const bool t = d2[m] < best[m] || (d2[m] == best[m] && bf[m] >= 0 && face < bf[m]);
      best[m] = t ? d2[m] : best[m];
      bf[m] = t ? face : bf[m];
    }
  };
  auto box = [&](const Node& nd, double* o) { BoxDist2Lanes(xs, ys, zs, nd.lo, nd.hi, o); };
  auto opens = [&](const double* o) {
    bool any = false;
    for (int m = 0; m < kPacket; ++m) any |= OpensAt(o[m], best[m]);
    return any;
  };
  auto sum = [](const double* o) {
    double s = 0;
    for (int m = 0; m < kPacket; ++m) s += o[m];
    return s;
  };
  for (int s = 0; s < num_seeds; ++s) {
    const Tri& t = tri_[face_tri_[seeds[s]]];
    TriDist2(xs, ys, zs, kPacket, t.a, t.b, t.c, d2);
    take(t.face);
  }
  int stack[128];
  int sp = 0;
  stack[sp++] = 0;
  while (sp > 0) {
    const Node& nd = nodes_[stack[--sp]];
    box(nd, bl);
    if (!opens(bl)) continue;
    if (nd.left < 0) {
      for (int i = nd.begin; i < nd.end; ++i) {
        const Tri& t = tri_[i];
        // The triangle's own box first: no lane can reach it, no lane can take it.
        const Vector3d lo = t.a.cwiseMin(t.b).cwiseMin(t.c), hi = t.a.cwiseMax(t.b).cwiseMax(t.c);
        BoxDist2Lanes(xs, ys, zs, lo, hi, bl);
        if (!opens(bl)) continue;
        TriDist2(xs, ys, zs, kPacket, t.a, t.b, t.c, d2);
        take(t.face);
      }
      continue;
    }
    box(nodes_[nd.left], bl);
    box(nodes_[nd.right], br);
    const bool ol = opens(bl), orr = opens(br);
    if (sum(bl) < sum(br)) {
      if (orr) stack[sp++] = nd.right;
      if (ol) stack[sp++] = nd.left;
    } else {
      if (ol) stack[sp++] = nd.left;
      if (orr) stack[sp++] = nd.right;
    }
  }
  for (int m = 0; m < n; ++m) {
    Closest& c = out[m];
    c = Closest{};
    c.dist2 = max_dist2[m];
    if (bf[m] < 0) continue;
    const Tri& t = tri_[face_tri_[bf[m]]];
    c.point = ClosestOnTriangle(Vector3d(xs[m], ys[m], zs[m]), t.a, t.b, t.c, &c.feature);
    c.dist2 = best[m];
    c.face = static_cast<int>(bf[m]);
  }
}

void MeshQuery::FacesWithinDist2s(const double* xs, const double* ys, const double* zs, int n,
                                  const double* radius,
                                  std::vector<std::pair<double, int>>* const* out) const {
  IWM_CHECK(n >= 1 && n <= kPacket, "MeshQuery::FacesWithinDist2s: ", n, " points (expected 1..",
            kPacket, ")");
  WithinPacket(xs, ys, zs, n, radius, out);
}

// The walk of FacesWithinDist2 for 8 lanes at once (lanes past n take nothing): the same
// depth-first order, a box opened while any lane's ball may reach it, and each lane's faces
// appended in the order its own walk would append them.
__attribute__((target_clones("avx512f", "default"))) void MeshQuery::WithinPacket(
    const double* xs0, const double* ys0, const double* zs0, int n, const double* radius,
    std::vector<std::pair<double, int>>* const* out) const {
  alignas(64) double xs[kPacket], ys[kPacket], zs[kPacket], r2[kPacket], d2[kPacket], bd[kPacket];
  for (int m = 0; m < kPacket; ++m) {
    const int src = m < n ? m : 0;
    xs[m] = xs0[src];
    ys[m] = ys0[src];
    zs[m] = zs0[src];
    r2[m] = m < n ? radius[m] * radius[m] : -1.0;
  }
  int stack[128];
  int sp = 0;
  stack[sp++] = 0;
  while (sp > 0) {
    const Node& nd = nodes_[stack[--sp]];
    BoxDist2Lanes(xs, ys, zs, nd.lo, nd.hi, bd);
    bool open = false;
    for (int m = 0; m < kPacket; ++m) open |= OpensAt(bd[m], r2[m]);
    if (!open) continue;
    if (nd.left < 0) {
      for (int i = nd.begin; i < nd.end; ++i) {
        const Tri& t = tri_[i];
        TriDist2(xs, ys, zs, kPacket, t.a, t.b, t.c, d2);
        for (int m = 0; m < n; ++m)
          if (d2[m] <= r2[m]) out[m]->emplace_back(d2[m], t.face);
      }
      continue;
    }
    stack[sp++] = nd.left;
    stack[sp++] = nd.right;
  }
}

// The far-field (dipole) term of a node at p, and whether p is far enough for it (dist > kBeta
// * radius); written out per coordinate so that WindingLanes computes the same bits.
inline bool FarField(const Eigen::Vector3d& centroid, const Eigen::Vector3d& normal_area,
                     double radius, double px, double py, double pz, double* value) {
  const double rx = centroid[0] - px, ry = centroid[1] - py, rz = centroid[2] - pz;
  const double dist = std::sqrt(rx * rx + ry * ry + rz * rz);
  *value = (normal_area[0] * rx + normal_area[1] * ry + normal_area[2] * rz) /
           (dist * dist * dist) * kInv4Pi;
  return dist > kBeta * radius;
}

// The winding number of the lanes in `lanes` (bit m: point m) at once, hierarchically: a node
// whose centroid is far (> kBeta * radius) contributes its dipole, a near leaf its triangles'
// solid angles, a near inner node its children's sum. WindingNumber is one lane of this, so
// the two give the same bits.
void MeshQuery::WindingLanes(int id, const double* xs, const double* ys, const double* zs,
                             unsigned lanes, double* out) const {
  const Node& n = nodes_[id];
  double far[kPacket];
  bool is_far[kPacket];
  for (int m = 0; m < kPacket; ++m)  // all lanes (vectorized), then the active ones taken
    is_far[m] = FarField(n.centroid, n.normal_area, n.radius, xs[m], ys[m], zs[m], &far[m]);
  unsigned near = 0;
  for (int m = 0; m < kPacket; ++m) {
    if (!((lanes >> m) & 1)) continue;
    if (is_far[m])
      out[m] = far[m];
    else
      near |= 1u << m;
  }
  if (near == 0) return;
  if (n.left < 0) {
    double w[kPacket] = {};
    double px[kPacket], py[kPacket], pz[kPacket];
    std::copy(xs, xs + kPacket, px);
    std::copy(ys, ys + kPacket, py);
    std::copy(zs, zs + kPacket, pz);
    for (int i = n.begin; i < n.end; ++i) {
      const TriangleEdges t = MakeTriangleEdges(tri_[i].a, tri_[i].b, tri_[i].c);
      for (int m = 0; m < kPacket; ++m) w[m] += SolidAngle(px[m], py[m], pz[m], t);
    }
    for (int m = 0; m < kPacket; ++m)
      if ((near >> m) & 1) out[m] = w[m] * kInv4Pi;
    return;
  }
  double l[kPacket], r[kPacket];
  WindingLanes(n.left, xs, ys, zs, near, l);
  WindingLanes(n.right, xs, ys, zs, near, r);
  for (int m = 0; m < kPacket; ++m)
    if ((near >> m) & 1) out[m] = l[m] + r[m];
}

void MeshQuery::WindingNumbers(const double* xs, const double* ys, const double* zs, int n,
                               double* out) const {
  IWM_CHECK(n >= 1 && n <= kPacket, "MeshQuery::WindingNumbers: ", n, " points (expected 1..",
            kPacket, ")");
  double x[kPacket], y[kPacket], z[kPacket], w[kPacket];
  for (int m = 0; m < kPacket; ++m) {  // lanes past n repeat point 0 (and are not kept)
    x[m] = xs[m < n ? m : 0];
    y[m] = ys[m < n ? m : 0];
    z[m] = zs[m < n ? m : 0];
  }
  WindingLanes(0, x, y, z, (1u << n) - 1, w);
  for (int m = 0; m < n; ++m) out[m] = w[m];
}

double MeshQuery::WindingNumber(const Vector3d& p) const {
  double w;
  WindingNumbers(&p[0], &p[1], &p[2], 1, &w);
  return w;
}

double MeshQuery::WindingNumberExact(const Vector3d& p) const {
  double w = 0;
  for (const Tri& t : tri_) w += SolidAngle(p[0], p[1], p[2], MakeTriangleEdges(t.a, t.b, t.c));
  return w * kInv4Pi;
}

}  // namespace iwm::assets
