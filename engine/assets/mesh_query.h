// MeshQuery: exact geometric queries on a triangle mesh through a bounding volume hierarchy:
// closest point, unsigned and signed distance, and the generalized winding number.
// Owner: whoever builds it (Sdf, Assembly, tests). Immutable after construction; all const
// methods are thread-safe. Units: those of the mesh (metres).
//
// Sign. For a closed, consistently oriented mesh the sign of the angle-weighted pseudo-normal
// at the closest feature (Baerentzen & Aanaes 2005) is exact and cheap. Real meshes have
// open boundaries, non-manifold edges and overlapping pieces, where that rule fails; there
// the sign comes from the generalized winding number w (Jacobson et al. 2013; inside where
// w >= 0.5), evaluated hierarchically (Barill et al. 2018: far clusters by their area-weighted
// normal dipole, near triangles exactly by their solid angle). A face is "suspect" when it
// touches a boundary or non-manifold edge, an edge whose two faces disagree in orientation or
// fold back by more than ~100 degrees (a knife edge), when it crosses, touches or overlaps a
// face it shares no vertex with (overlapping pieces, coincident sheets; found through the
// BVH), or when w just outside and just inside it does not go from < 0.5 to >= 0.5 (a face
// buried in another piece); points whose closest feature is suspect take the winding-number
// sign.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <limits>
#include <memory>
#include <vector>

#include "assets/mesh.h"

namespace iwm::assets {

class MeshQuery {
 public:
  explicit MeshQuery(const TriMesh& mesh);

  struct Closest {
    double dist2 = 0;       // squared distance
    Eigen::Vector3d point;  // closest point on the mesh
    int face = -1;          // index into the mesh's faces
    int feature = 0;        // 0 face interior, 1..3 edge (v0v1, v1v2, v2v0), 4..6 vertex v0..v2
  };
  // Closest point within sqrt(max_dist2); face = -1 when nothing is that close.
  Closest ClosestPoint(const Eigen::Vector3d& p, double max_dist2 = 1e300) const;
  double UnsignedDistance(const Eigen::Vector3d& p) const;
  // Appends to out every face whose exact distance to p is <= radius (each face once, in BVH
  // order). Used to build conservative candidate lists (Sdf).
  void FacesWithin(const Eigen::Vector3d& p, double radius, std::vector<int>* out) const;
  // As FacesWithin, with each face's squared distance to p: (dist2, face) pairs.
  void FacesWithinDist2(const Eigen::Vector3d& p, double radius,
                        std::vector<std::pair<double, int>>* out) const;
  // Negative inside. hint_dist >= 0 is an upper bound on |d| (speeds up the search).
  double SignedDistance(const Eigen::Vector3d& p, double hint_dist = -1) const;
  // Signed distance with the closest face and feature (see Closest); suspect is true when the
  // sign came from the winding number (the closest feature touches a defect).
  struct Signed {
    double d = 0;
    int face = -1;
    int feature = 0;
    bool suspect = false;
    double w =
        std::numeric_limits<double>::quiet_NaN();  // the winding number when it was evaluated
  };
  // known_side: +1 (-1) when the caller knows that w(p) >= 0.5 (< 0.5) with a margin that covers
  // the hierarchical approximation; then that side is taken where w would be evaluated.
  Signed SignedClosest(const Eigen::Vector3d& p, double hint_dist = -1, int known_side = 0) const;
  // The sign step of SignedClosest alone, for p's closest point c (c.face >= 0). w, when not
  // NaN, is WindingNumber(p), evaluated beforehand (WindingNumbers).
  Signed Sign(const Eigen::Vector3d& p, const Closest& c, int known_side = 0,
              double w = std::numeric_limits<double>::quiet_NaN()) const;
  // Whether Sign(p, c) (no known side) evaluates the winding number.
  bool SignNeedsWinding(const Eigen::Vector3d& p, const Closest& c) const;
  // Packet queries: up to kPacket points (xs, ys, zs) in one walk of the hierarchy, each
  // answered bit for bit as its one-point query would be (the walks open a box while any point
  // may need it; the SDF build's lattice and cells come in such groups of neighbours).
  static constexpr int kPacket = 8;
  // The walks' box test: may a box at squared distance box_d2 hold a face at or below best_d2?
  // With room for rounding (a face on a box's side can measure an ulp closer than its box).
  static bool OpensAt(double box_d2, double best_d2) {
    return box_d2 <= best_d2 * (1 + 1e-9) + 1e-30;
  }
  // out[m] is ClosestPoint(p_m, max_dist2[m]). seeds (original face indices, may be empty) are
  // measured first; they only tighten the search.
  void ClosestPoints(const double* xs, const double* ys, const double* zs, int n,
                     const double* max_dist2, const int* seeds, int num_seeds, Closest* out) const;
  // out[m] receives what FacesWithinDist2(p_m, radius[m], out[m]) appends, in the same order.
  void FacesWithinDist2s(const double* xs, const double* ys, const double* zs, int n,
                         const double* radius,
                         std::vector<std::pair<double, int>>* const* out) const;
  // An upper bound on |grad w| over the ball of radius r around p, which must hold no point of
  // the surface: by the Biot-Savart form of the solid angle's gradient only the boundary (edges
  // used unequally often in the two directions) contributes, 1/(4 pi) * |net| * length /
  // distance^2 per edge. 0 on balanced meshes; infinity when a boundary edge is within r of p
  // or the bound exceeds limit.
  double WindingGradientBound(const Eigen::Vector3d& p, double r, double limit = 1e300) const;
  // True when the sign of points whose closest point lies inside face f may be read from
  // f's normal (f touches no defect).
  bool FaceTrusted(int f) const { return face_suspect_[f] == 0; }
  // Why a face is suspect: bit 0 the face itself, bits 1..3 its edges, 4..6 its vertices (as
  // Closest::feature). The sign of a point closest to any feature of the face is read from
  // the pseudo-normal only when no bit is set (beside an open edge w can disagree with the
  // normal even inside the face); otherwise it comes from the winding number.
  unsigned char SuspectBits(int f) const { return face_suspect_[f]; }
  const Eigen::Vector3d& face_normal(int f) const { return face_normal_[f]; }
  // True when the feature (as in Closest) is an edge whose faces meet at more than
  // kSharpDeg, a defective edge, or a vertex on such an edge: the distance field bends
  // sharply near it.
  bool FeatureSharp(int face, int feature) const {
    return feature != 0 && ((face_sharp_[face] >> feature) & 1);
  }
  static constexpr double kSharpDeg = 8.0;
  // Angle-weighted pseudo-normal of a feature (0 face, 1..3 edges, 4..6 vertices) of a face.
  Eigen::Vector3d FeatureNormal(int face, int feature) const {
    Closest c;
    c.face = face;
    c.feature = feature;
    return PseudoNormal(c);
  }
  // Generalized winding number (about 1 inside a closed outward mesh, 0 outside).
  double WindingNumber(const Eigen::Vector3d& p) const;
  // WindingNumber of n <= kPacket points at once (one walk of the hierarchy; WindingNumber is
  // its one-point case, so the bits are the same).
  void WindingNumbers(const double* xs, const double* ys, const double* zs, int n,
                      double* out) const;
  double WindingNumberExact(const Eigen::Vector3d& p) const;
  bool Inside(const Eigen::Vector3d& p) const { return WindingNumber(p) >= 0.5; }

  // True when every edge is used as often in one direction as in the other (closed, possibly
  // overlapping or non-manifold): then w is integer-valued and changes only across faces, so
  // the sign is constant inside any ball free of the surface. Open boundaries make w vary
  // smoothly (the 0.5 level spans the hole).
  bool balanced() const { return balanced_; }
  int num_faces() const { return static_cast<int>(tri_.size()); }
  size_t MemoryBytes() const;
  int num_suspect_faces() const;
  const Eigen::Vector3d& lo() const { return lo_; }
  const Eigen::Vector3d& hi() const { return hi_; }

 private:
  struct Tri {
    Eigen::Vector3d a, b, c;
    int face;  // original face index
  };
  struct Node {
    Eigen::Vector3d lo, hi;       // bounds
    Eigen::Vector3d centroid;     // area-weighted centre (winding-number dipole)
    Eigen::Vector3d normal_area;  // sum of area * unit normal
    double radius;                // max distance from centroid to any vertex below
    int left = -1, right = -1;    // children (internal) or -1
    int begin = 0, end = 0;       // triangle range (leaves)
  };
  int Build(int begin, int end);
  int BuildBoundary(int begin, int end);
  void ClosestPacket(const double* xs, const double* ys, const double* zs, int n,
                     const double* max_dist2, const int* seeds, int num_seeds, Closest* out) const;
  void WithinPacket(const double* xs, const double* ys, const double* zs, int n,
                    const double* radius, std::vector<std::pair<double, int>>* const* out) const;
  template <class Visitor>
  void Walk(const Eigen::Vector3d& p,
            Visitor& v) const;  // the BVH walk of ClosestPoint / FacesWithinDist2
  void WindingLanes(int node, const double* xs, const double* ys, const double* zs, unsigned lanes,
                    double* out) const;
  int NormalSide(const Eigen::Vector3d& p, const Closest& c, double d) const;
  Eigen::Vector3d PseudoNormal(const Closest& c) const;
  bool Suspect(const Closest& c) const;

  std::vector<Tri> tri_;  // in BVH order
  struct BoundaryEdge {
    Eigen::Vector3d a, b;
    double weight;  // |net uses| * length
  };
  struct BoundaryNode {
    Eigen::Vector3d lo, hi;
    double weight;  // sum below
    int left = -1, right = -1, begin = 0, end = 0;
  };
  std::vector<BoundaryEdge> boundary_;  // unbalanced edges, in hierarchy order
  std::vector<BoundaryNode> bnodes_;
  std::vector<Node> nodes_;
  std::vector<Eigen::Vector3d> face_normal_;    // per original face, unit (area-weighted raw)
  std::vector<Eigen::Vector3d> vertex_normal_;  // angle-weighted, per vertex
  std::vector<Eigen::Vector3d> edge_normal_;    // per face x 3 edges
  std::vector<int> faces_;                      // original faces (3 per face)
  std::vector<int> face_tri_;                   // original face -> its index in tri_
  std::vector<unsigned char> face_sharp_;       // bits 1..3 edges, 4..6 vertices
  std::vector<unsigned char> face_suspect_;  // per face: bit 0 face, bits 1..3 edges, 4..6 vertices
  Eigen::Vector3d lo_, hi_;
  bool balanced_ = true;
};

// Exact closest point on triangle abc to p (Ericson, Real-Time Collision Detection 5.1.5).
// feature as in MeshQuery::Closest. ClosestOnTriangle is the out-of-line call (the SDF build's
// lists and the BVH walk); ClosestOnTriangleInline the same expressions for hot loops that
// must keep their registers (the SDF's exact query path): both give the same bits. The
// arithmetic is written out per coordinate (no Eigen reductions, whose summation order is its
// own), so that TriangleDist2Lanes, the same expressions across SIMD lanes, rounds alike: the
// packet walk (MeshQuery::ClosestPoints) and the scalar walk find the same faces.
Eigen::Vector3d ClosestOnTriangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                  const Eigen::Vector3d& b, const Eigen::Vector3d& c, int* feature);

inline Eigen::Vector3d ClosestOnTriangleInline(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                               const Eigen::Vector3d& b, const Eigen::Vector3d& c,
                                               int* feature) {
  const double ax = a[0], ay = a[1], az = a[2], bx = b[0], by = b[1], bz = b[2], cx = c[0],
               cy = c[1], cz = c[2];
  const double px = p[0], py = p[1], pz = p[2];
  const double abx = bx - ax, aby = by - ay, abz = bz - az, acx = cx - ax, acy = cy - ay,
               acz = cz - az;
  const double apx = px - ax, apy = py - ay, apz = pz - az;
  const double d1 = abx * apx + aby * apy + abz * apz, d2 = acx * apx + acy * apy + acz * apz;
  if (d1 <= 0 && d2 <= 0) {
    *feature = 4;
    return a;
  }
  const double bpx = px - bx, bpy = py - by, bpz = pz - bz;
  const double d3 = abx * bpx + aby * bpy + abz * bpz, d4 = acx * bpx + acy * bpy + acz * bpz;
  if (d3 >= 0 && d4 <= d3) {
    *feature = 5;
    return b;
  }
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    *feature = 1;
    const double v = d1 / (d1 - d3);
    return Eigen::Vector3d(ax + v * abx, ay + v * aby, az + v * abz);
  }
  const double cpx = px - cx, cpy = py - cy, cpz = pz - cz;
  const double d5 = abx * cpx + aby * cpy + abz * cpz, d6 = acx * cpx + acy * cpy + acz * cpz;
  if (d6 >= 0 && d5 <= d6) {
    *feature = 6;
    return c;
  }
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    *feature = 3;
    const double w = d2 / (d2 - d6);
    return Eigen::Vector3d(ax + w * acx, ay + w * acy, az + w * acz);
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    *feature = 2;
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return Eigen::Vector3d(bx + w * (cx - bx), by + w * (cy - by), bz + w * (cz - bz));
  }
  const double denom = va + vb + vc;
  if (!(std::abs(denom) > 0)) {  // degenerate triangle: nearest of its vertices
    *feature = 4;
    return a;
  }
  *feature = 0;
  const double v = vb / denom, w = vc / denom;
  return Eigen::Vector3d(ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w);
}

// Triangle abc as the branch-free distance kernel reads it: corners and edges.
struct TriangleEdges {
  double ax, ay, az, bx, by, bz, cx, cy, cz, abx, aby, abz, acx, acy, acz, cbx, cby, cbz;
};
inline TriangleEdges MakeTriangleEdges(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                       const Eigen::Vector3d& c) {
  TriangleEdges t;
  t.ax = a[0];
  t.ay = a[1];
  t.az = a[2];
  t.bx = b[0];
  t.by = b[1];
  t.bz = b[2];
  t.cx = c[0];
  t.cy = c[1];
  t.cz = c[2];
  t.abx = t.bx - t.ax;
  t.aby = t.by - t.ay;
  t.abz = t.bz - t.az;
  t.acx = t.cx - t.ax;
  t.acy = t.cy - t.ay;
  t.acz = t.cz - t.az;
  t.cbx = t.cx - t.bx;
  t.cby = t.cy - t.by;
  t.cbz = t.cz - t.bz;
  return t;
}

// The squared distance from (px, py, pz) to t: the regions of ClosestOnTriangle tested in the
// same order with the same expressions, branch-free so that the compiler runs it across SIMD
// lanes; SquaredDistance(ClosestOnTriangle(p, ...), p) bit for bit. Always inlined (the same
// expressions, so the same fused multiply-adds wherever it is called).
__attribute__((always_inline)) inline double TriangleDist2At(const TriangleEdges& t, double px,
                                                             double py, double pz) {
  const double ax = t.ax, ay = t.ay, az = t.az, bx = t.bx, by = t.by, bz = t.bz, cx = t.cx,
               cy = t.cy, cz = t.cz;
  const double abx = t.abx, aby = t.aby, abz = t.abz, acx = t.acx, acy = t.acy, acz = t.acz;
  const double cbx = t.cbx, cby = t.cby, cbz = t.cbz;
  const double apx = px - ax, apy = py - ay, apz = pz - az;
  const double d1 = abx * apx + aby * apy + abz * apz, d2 = acx * apx + acy * apy + acz * apz;
  const double bpx = px - bx, bpy = py - by, bpz = pz - bz;
  const double d3 = abx * bpx + aby * bpy + abz * bpz, d4 = acx * bpx + acy * bpy + acz * bpz;
  const double vc = d1 * d4 - d3 * d2;
  const double cpx = px - cx, cpy = py - cy, cpz = pz - cz;
  const double d5 = abx * cpx + aby * cpy + abz * cpz, d6 = acx * cpx + acy * cpy + acz * cpz;
  const double vb = d5 * d2 - d1 * d6;
  const double va = d3 * d6 - d5 * d4;
  const double v_ab = d1 / (d1 - d3), w_ac = d2 / (d2 - d6),
               w_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6));
  const double denom = va + vb + vc;
  const double v_in = vb / denom, w_in = vc / denom;
  // Interior (or a degenerate triangle: a), then the regions in reverse priority order.
  const bool degenerate = !(std::abs(denom) > 0);
  double qx = degenerate ? ax : ax + abx * v_in + acx * w_in;
  double qy = degenerate ? ay : ay + aby * v_in + acy * w_in;
  double qz = degenerate ? az : az + abz * v_in + acz * w_in;
  const bool r_bc = va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0;
  qx = r_bc ? bx + w_bc * cbx : qx;
  qy = r_bc ? by + w_bc * cby : qy;
  qz = r_bc ? bz + w_bc * cbz : qz;
  const bool r_ac = vb <= 0 && d2 >= 0 && d6 <= 0;
  qx = r_ac ? ax + w_ac * acx : qx;
  qy = r_ac ? ay + w_ac * acy : qy;
  qz = r_ac ? az + w_ac * acz : qz;
  const bool r_c = d6 >= 0 && d5 <= d6;
  qx = r_c ? cx : qx;
  qy = r_c ? cy : qy;
  qz = r_c ? cz : qz;
  const bool r_ab = vc <= 0 && d1 >= 0 && d3 <= 0;
  qx = r_ab ? ax + v_ab * abx : qx;
  qy = r_ab ? ay + v_ab * aby : qy;
  qz = r_ab ? az + v_ab * abz : qz;
  const bool r_b = d3 >= 0 && d4 <= d3;
  qx = r_b ? bx : qx;
  qy = r_b ? by : qy;
  qz = r_b ? bz : qz;
  const bool r_a = d1 <= 0 && d2 <= 0;
  qx = r_a ? ax : qx;
  qy = r_a ? ay : qy;
  qz = r_a ? az : qz;
  const double dx = qx - px, dy = qy - py, dz = qz - pz;
  return dx * dx + dy * dy + dz * dz;
}

// Squared distances from n points (xs, ys, zs) to triangle abc, branch-free across SIMD lanes
// (cloned for AVX-512, chosen at load time): the regions of ClosestOnTriangle tested in the same
// order with the same expressions, so each is SquaredDistance(ClosestOnTriangle(p, ...), p) bit
// for bit.
void TriangleDist2Lanes(const double* xs, const double* ys, const double* zs, int n,
                        const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                        const Eigen::Vector3d& c, double* out);

// |q - p|^2, summed as TriangleDist2Lanes sums it.
inline double SquaredDistance(const Eigen::Vector3d& q, const Eigen::Vector3d& p) {
  const double dx = q[0] - p[0], dy = q[1] - p[1], dz = q[2] - p[2];
  return dx * dx + dy * dy + dz * dz;
}

}  // namespace iwm::assets
