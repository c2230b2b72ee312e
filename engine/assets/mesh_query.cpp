#include "assets/mesh_query.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <numeric>

#include "core/error.h"

namespace iwm::assets {
namespace {

using Eigen::Vector3d;
constexpr double kInv4Pi = 0.25 / 3.14159265358979323846;
constexpr double kFourPi = 4 * 3.14159265358979323846;
constexpr double kBeta = 2.0;       // far-field acceptance: distance > kBeta * radius
constexpr int kLeafSize = 4;

double BoxDist2(const Vector3d& p, const Vector3d& lo, const Vector3d& hi) {
  double d2 = 0;
  for (int k = 0; k < 3; ++k) {
    const double e = std::max({lo[k] - p[k], 0.0, p[k] - hi[k]});
    d2 += e * e;
  }
  return d2;
}

// Whether a box at squared distance box_d2 may hold a face at or below best_d2 (see
// NearestVisitor::Open).
inline bool OpensAt(double box_d2, double best_d2) { return box_d2 <= best_d2 * (1 + 1e-9) + 1e-30; }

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
      1.0 + z * (-1.0 / 3 + z * (1.0 / 5 + z * (-1.0 / 7 + z * (1.0 / 9 + z * (-1.0 / 11 + z * (1.0 / 13 + z * (
      -1.0 / 15 + z * (1.0 / 17 + z * (-1.0 / 19 + z * (1.0 / 21 + z * (-1.0 / 23 + z * (1.0 / 25))))))))))));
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
  const double la = std::sqrt(ax * ax + ay * ay + az * az), lb = std::sqrt(bx * bx + by * by + bz * bz),
               lc = std::sqrt(cx * cx + cy * cy + cz * cz);
  const double num = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx);
  const double ab = ax * bx + ay * by + az * bz, bc = bx * cx + by * cy + bz * cz, ca = cx * ax + cy * ay + cz * az;
  const double den = la * lb * lc + ab * lc + bc * la + ca * lb;
  return 2.0 * Atan2Lanes(num, den);
}

// Does segment pq cross triangle abc (touching within tol counts)? Coplanar segments do not
// (the coplanar case is tested separately).
bool SegmentHitsTriangle(const Vector3d& p, const Vector3d& q, const Vector3d& a, const Vector3d& b,
                         const Vector3d& c, double tol) {
  const Vector3d n = (b - a).cross(c - a);
  const double len = n.norm();
  if (!(len > 0)) return false;
  const Vector3d u = n / len;
  const double dp = u.dot(p - a), dq = u.dot(q - a);
  if ((dp > tol && dq > tol) || (dp < -tol && dq < -tol)) return false;
  if (std::abs(dp) <= tol && std::abs(dq) <= tol) return false;
  const double t = std::abs(dp - dq) > 0 ? std::clamp(dp / (dp - dq), 0.0, 1.0) : 0.0;
  const Vector3d x = p + t * (q - p);
  // Inside (within tol of) the triangle: x on the inner side of each edge.
  const Vector3d* v[3] = {&a, &b, &c};
  for (int e = 0; e < 3; ++e) {
    const Vector3d& s0 = *v[e];
    const Vector3d& s1 = *v[(e + 1) % 3];
    const Vector3d edge = s1 - s0;
    const Vector3d inward = u.cross(edge).normalized();
    if (inward.dot(x - s0) < -tol) return false;
  }
  return true;
}

// Do two coplanar triangles overlap in more than a tol-wide sliver (separating axes in their
// plane, normal u)?
bool CoplanarOverlap(const Vector3d* t1, const Vector3d* t2, const Vector3d& u, double tol) {
  for (const Vector3d* t : {t1, t2})
    for (int e = 0; e < 3; ++e) {
      const Vector3d axis = u.cross(t[(e + 1) % 3] - t[e]).normalized();
      double lo1 = 1e300, hi1 = -1e300, lo2 = 1e300, hi2 = -1e300;
      for (int k = 0; k < 3; ++k) {
        lo1 = std::min(lo1, axis.dot(t1[k])); hi1 = std::max(hi1, axis.dot(t1[k]));
        lo2 = std::min(lo2, axis.dot(t2[k])); hi2 = std::max(hi2, axis.dot(t2[k]));
      }
      if (std::min(hi1, hi2) - std::max(lo1, lo2) <= tol) return false;
    }
  return true;
}

// Two faces that share no vertex intersect, touch, or overlap (coincident sheets).
bool FacesMeet(const Vector3d* t1, const Vector3d* t2, double tol) {
  const Vector3d n1 = (t1[1] - t1[0]).cross(t1[2] - t1[0]);
  const Vector3d n2 = (t2[1] - t2[0]).cross(t2[2] - t2[0]);
  const double l1 = n1.norm(), l2 = n2.norm();
  if (!(l1 > 0) || !(l2 > 0)) return false;
  const Vector3d u1 = n1 / l1;
  bool coplanar = true;
  for (int k = 0; k < 3; ++k) coplanar &= std::abs(u1.dot(t2[k] - t1[0])) <= tol;
  if (coplanar) return CoplanarOverlap(t1, t2, u1, tol);
  for (int e = 0; e < 3; ++e) {
    if (SegmentHitsTriangle(t1[e], t1[(e + 1) % 3], t2[0], t2[1], t2[2], tol)) return true;
    if (SegmentHitsTriangle(t2[e], t2[(e + 1) % 3], t1[0], t1[1], t1[2], tol)) return true;
  }
  return false;
}

// TriangleDist2Lanes' loop, inlined into the packet walks' clones.
__attribute__((always_inline)) inline void TriDist2(const double* xs, const double* ys, const double* zs, int n,
                                                    const Vector3d& a, const Vector3d& b, const Vector3d& c,
                                                    double* out) {
  const TriangleEdges t = MakeTriangleEdges(a, b, c);
  for (int i = 0; i < n; ++i) out[i] = TriangleDist2At(t, xs[i], ys[i], zs[i]);
}

}  // namespace

Vector3d ClosestOnTriangle(const Vector3d& p, const Vector3d& a, const Vector3d& b,
                           const Vector3d& c, int* feature) {
  return ClosestOnTriangleInline(p, a, b, c, feature);
}

__attribute__((target_clones("avx512f", "default")))
void TriangleDist2Lanes(const double* xs, const double* ys, const double* zs, int n, const Vector3d& a,
                        const Vector3d& b, const Vector3d& c, double* out) {
  TriDist2(xs, ys, zs, n, a, b, c, out);
}

MeshQuery::MeshQuery(const TriMesh& mesh) {
  const int nf = mesh.num_faces(), nv = mesh.num_vertices();
  IWM_CHECK(nf > 0, "MeshQuery: mesh '", mesh.name, "' has no faces");
  faces_.resize(static_cast<size_t>(nf) * 3);
  tri_.resize(nf);
  face_normal_.resize(nf);
  auto V = [&](int i) { return Vector3d(mesh.vertices(i, 0), mesh.vertices(i, 1), mesh.vertices(i, 2)); };
  for (int f = 0; f < nf; ++f) {
    for (int c = 0; c < 3; ++c) {
      const int v = mesh.faces(f, c);
      IWM_CHECK(v >= 0 && v < nv, "MeshQuery: mesh '", mesh.name, "' face ", f, " has vertex index ",
                v, " (expected 0..", nv - 1, ")");
      faces_[3 * f + c] = v;
    }
    tri_[f] = Tri{V(mesh.faces(f, 0)), V(mesh.faces(f, 1)), V(mesh.faces(f, 2)), f};
    const Vector3d n = (tri_[f].b - tri_[f].a).cross(tri_[f].c - tri_[f].a);
    const double len = n.norm();
    face_normal_[f] = len > 0 ? Vector3d(n / len) : Vector3d::Zero();
  }
  lo_ = mesh.vertices.colwise().minCoeff().transpose();
  hi_ = mesh.vertices.colwise().maxCoeff().transpose();

  // Edge adjacency: an edge is good when exactly two faces use it in opposite directions.
  std::map<std::pair<int, int>, std::vector<int>> edges;  // value: face*3+edge, sign in direction
  for (int f = 0; f < nf; ++f)
    for (int e = 0; e < 3; ++e) {
      const int a = faces_[3 * f + e], b = faces_[3 * f + (e + 1) % 3];
      edges[{std::min(a, b), std::max(a, b)}].push_back(a < b ? (3 * f + e + 1) : -(3 * f + e + 1));
    }
  std::vector<unsigned char> vertex_bad(nv, 0), vertex_sharp(nv, 0);
  std::vector<unsigned char> edge_bad(static_cast<size_t>(nf) * 3, 0), edge_sharp(static_cast<size_t>(nf) * 3, 0);
  const double cos_sharp = std::cos(kSharpDeg * 3.14159265358979323846 / 180.0);
  edge_normal_.assign(static_cast<size_t>(nf) * 3, Vector3d::Zero());
  for (const auto& [key, uses] : edges) {
    bool good = uses.size() == 2 && ((uses[0] > 0) != (uses[1] > 0));
    int net = 0;
    for (int u : uses) net += u > 0 ? 1 : -1;
    balanced_ &= net == 0;
    if (net != 0) {
      const Vector3d a = V(key.first), b = V(key.second);
      boundary_.push_back(BoundaryEdge{a, b, std::abs(net) * (b - a).norm()});
    }
    // A knife edge (faces folded back by more than ~100 degrees): the pseudo-normal is short and
    // the two face planes disagree right beside it, so the sign there comes from the winding
    // number.
    if (good && face_normal_[(std::abs(uses[0]) - 1) / 3].dot(face_normal_[(std::abs(uses[1]) - 1) / 3]) < -0.2)
      good = false;
    Vector3d n = Vector3d::Zero();
    for (int u : uses) n += face_normal_[(std::abs(u) - 1) / 3];
    const bool sharp = !good || face_normal_[(std::abs(uses[0]) - 1) / 3].dot(
                                    face_normal_[(std::abs(uses[1]) - 1) / 3]) < cos_sharp;
    for (int u : uses) {
      const int fe = std::abs(u) - 1;
      edge_normal_[fe] = n;
      edge_bad[fe] = !good;
      edge_sharp[fe] = sharp;
    }
    if (!good) vertex_bad[key.first] = vertex_bad[key.second] = 1;
    if (sharp) vertex_sharp[key.first] = vertex_sharp[key.second] = 1;
  }
  vertex_normal_.assign(nv, Vector3d::Zero());
  for (int f = 0; f < nf; ++f)
    for (int c = 0; c < 3; ++c) {
      const Vector3d p = V(faces_[3 * f + c]);
      const Vector3d e1 = V(faces_[3 * f + (c + 1) % 3]) - p, e2 = V(faces_[3 * f + (c + 2) % 3]) - p;
      const double l1 = e1.norm(), l2 = e2.norm();
      if (l1 <= 0 || l2 <= 0) continue;
      const double ang = std::acos(std::clamp(e1.dot(e2) / (l1 * l2), -1.0, 1.0));
      vertex_normal_[faces_[3 * f + c]] += ang * face_normal_[f];
    }

  // BVH over triangles.
  nodes_.reserve(2 * static_cast<size_t>(nf) / kLeafSize + 2);
  Build(0, nf);
  face_tri_.resize(nf);
  for (int i = 0; i < nf; ++i) face_tri_[tri_[i].face] = i;
  boundary_.shrink_to_fit();
  if (!boundary_.empty()) BuildBoundary(0, static_cast<int>(boundary_.size()));
  bnodes_.shrink_to_fit();

  // Buried or inconsistently oriented faces: winding number does not step from < 0.5 outside
  // to >= 0.5 inside across the face.
  std::vector<unsigned char> face_bad(nf, 0);
  const double eps = 1e-7 + 1e-9 * (hi_ - lo_).norm();
  {
    // Four faces (eight points) per WindingNumbers call.
    double xs[kPacket], ys[kPacket], zs[kPacket], w[kPacket];
    int pending[kPacket / 2], np = 0;
    auto flush = [&]() {
      if (np == 0) return;
      WindingNumbers(xs, ys, zs, 2 * np, w);
      for (int k = 0; k < np; ++k)
        if (!(w[2 * k] < 0.5 && w[2 * k + 1] >= 0.5)) face_bad[pending[k]] = 1;
      np = 0;
    };
    for (const Tri& t : tri_) {
      const Vector3d n = face_normal_[t.face];
      if (n.squaredNorm() == 0) { face_bad[t.face] = 1; continue; }
      const Vector3d c = (t.a + t.b + t.c) / 3.0;
      const Vector3d out = c + eps * n, in = c - eps * n;
      xs[2 * np] = out[0]; ys[2 * np] = out[1]; zs[2 * np] = out[2];
      xs[2 * np + 1] = in[0]; ys[2 * np + 1] = in[1]; zs[2 * np + 1] = in[2];
      pending[np++] = t.face;
      if (np == kPacket / 2) flush();
    }
    flush();
  }
  // Faces that cross, touch or coincide with a face they share no vertex with (overlapping
  // pieces, coincident sheets, self-intersections): the pseudo-normal of either may point the
  // wrong way near the contact.
  {
    const double tol = 1e-7 + 1e-8 * (hi_ - lo_).norm();
    std::vector<int> stack;
    for (const Tri& t : tri_) {
      const Vector3d t1[3] = {t.a, t.b, t.c};
      const Vector3d lo = t.a.cwiseMin(t.b).cwiseMin(t.c) - Vector3d::Constant(tol);
      const Vector3d hi = t.a.cwiseMax(t.b).cwiseMax(t.c) + Vector3d::Constant(tol);
      stack.assign(1, 0);
      while (!stack.empty()) {
        const Node& n = nodes_[stack.back()];
        stack.pop_back();
        if ((n.lo.array() > hi.array()).any() || (n.hi.array() < lo.array()).any()) continue;
        if (n.left >= 0) {
          stack.push_back(n.left);
          stack.push_back(n.right);
          continue;
        }
        for (int i = n.begin; i < n.end; ++i) {
          const Tri& o = tri_[i];
          if (o.face <= t.face) continue;
          bool shared = false;
          for (int x = 0; x < 3; ++x)
            for (int y = 0; y < 3; ++y) shared |= faces_[3 * t.face + x] == faces_[3 * o.face + y];
          if (shared) continue;
          const Vector3d t2[3] = {o.a, o.b, o.c};
          if (FacesMeet(t1, t2, tol)) face_bad[t.face] = face_bad[o.face] = 1;
        }
      }
    }
  }
  for (int f = 0; f < nf; ++f)
    if (face_bad[f])
      for (int c = 0; c < 3; ++c) vertex_bad[faces_[3 * f + c]] = 1;
  face_sharp_.assign(nf, 0);
  for (int f = 0; f < nf; ++f) {
    unsigned char bits = 0;
    for (int e = 0; e < 3; ++e)
      if (edge_sharp[3 * f + e]) bits |= 1 << (1 + e);
    for (int c = 0; c < 3; ++c)
      if (vertex_sharp[faces_[3 * f + c]]) bits |= 1 << (4 + c);
    face_sharp_[f] = bits;
  }
  face_suspect_.assign(nf, 0);
  for (int f = 0; f < nf; ++f) {
    unsigned char bits = face_bad[f] ? 1 : 0;
    for (int e = 0; e < 3; ++e)
      if (edge_bad[3 * f + e]) bits |= 1 << (1 + e);
    for (int c = 0; c < 3; ++c)
      if (vertex_bad[faces_[3 * f + c]]) bits |= 1 << (4 + c);
    face_suspect_[f] = bits;
  }
}

int MeshQuery::Build(int begin, int end) {
  const int id = static_cast<int>(nodes_.size());
  nodes_.emplace_back();
  Node node;
  node.lo = Vector3d::Constant(1e300);
  node.hi = Vector3d::Constant(-1e300);
  Vector3d clo = node.lo, chi = node.hi;
  node.centroid.setZero();
  node.normal_area.setZero();
  double area_sum = 0;
  for (int i = begin; i < end; ++i) {
    const Tri& t = tri_[i];
    for (const Vector3d* v : {&t.a, &t.b, &t.c}) {
      node.lo = node.lo.cwiseMin(*v);
      node.hi = node.hi.cwiseMax(*v);
    }
    const Vector3d c = (t.a + t.b + t.c) / 3.0;
    clo = clo.cwiseMin(c);
    chi = chi.cwiseMax(c);
    const Vector3d n = 0.5 * (t.b - t.a).cross(t.c - t.a);
    const double area = n.norm();
    node.normal_area += n;
    node.centroid += area * c;
    area_sum += area;
  }
  node.centroid = area_sum > 0 ? Vector3d(node.centroid / area_sum) : Vector3d(0.5 * (node.lo + node.hi));
  node.radius = 0;
  for (int i = begin; i < end; ++i)
    for (const Vector3d* v : {&tri_[i].a, &tri_[i].b, &tri_[i].c})
      node.radius = std::max(node.radius, (*v - node.centroid).norm());
  node.begin = begin;
  node.end = end;
  if (end - begin > kLeafSize) {
    int axis = 0;
    const Vector3d ext = chi - clo;
    if (ext[1] > ext[axis]) axis = 1;
    if (ext[2] > ext[axis]) axis = 2;
    const int mid = (begin + end) / 2;
    std::nth_element(tri_.begin() + begin, tri_.begin() + mid, tri_.begin() + end,
                     [axis](const Tri& x, const Tri& y) {
                       const double cx = x.a[axis] + x.b[axis] + x.c[axis];
                       const double cy = y.a[axis] + y.b[axis] + y.c[axis];
                       return cx < cy || (cx == cy && x.face < y.face);
                     });
    node.left = Build(begin, mid);
    node.right = Build(mid, end);
  }
  nodes_[id] = node;
  return id;
}

// The BVH walk that ClosestPoint and FacesWithinDist2 share. The visitor says which boxes to
// open (Open(box_dist2): the squared distance from p to the box), takes every triangle of an
// opened leaf with its closest point (Take), and orders the walk: kNearestFirst visits the
// nearer child first and prunes a child at push time by its box distance (as a
// closest-point search does); otherwise left then right are pushed (the right child is
// visited first) and pruned when popped.
template <class Visitor>
void MeshQuery::Walk(const Vector3d& p, Visitor& v) const {
  int stack[128];
  int sp = 0;
  stack[sp++] = 0;
  while (sp > 0) {
    const Node& n = nodes_[stack[--sp]];
    if (!v.Open(BoxDist2(p, n.lo, n.hi))) continue;
    if (n.left < 0) {
      for (int i = n.begin; i < n.end; ++i) {
        const Tri& t = tri_[i];
        int feature;
        const Vector3d q = ClosestOnTriangle(p, t.a, t.b, t.c, &feature);
        v.Take(t.face, q, SquaredDistance(q, p), feature);
      }
      continue;
    }
    if constexpr (Visitor::kNearestFirst) {
      const double dl = BoxDist2(p, nodes_[n.left].lo, nodes_[n.left].hi);
      const double dr = BoxDist2(p, nodes_[n.right].lo, nodes_[n.right].hi);
      // Push the farther child first so the nearer one is searched first.
      if (dl < dr) {
        if (v.Open(dr)) stack[sp++] = n.right;
        if (v.Open(dl)) stack[sp++] = n.left;
      } else {
        if (v.Open(dl)) stack[sp++] = n.left;
        if (v.Open(dr)) stack[sp++] = n.right;
      }
    } else {
      stack[sp++] = n.left;
      stack[sp++] = n.right;
    }
  }
}

namespace {
struct NearestVisitor {  // ClosestPoint
  static constexpr bool kNearestFirst = true;
  MeshQuery::Closest best;
  // A box at the best distance is opened too (with room for rounding: a face on a box's side,
  // common on CAD meshes, can measure an ulp closer than its box), so that a face at that
  // distance with a smaller index is always seen: the result is the (distance, face) minimum,
  // whatever the order of the walk (the packet walk, ClosestPoints, finds the same).
  bool Open(double box_d2) const { return OpensAt(box_d2, best.dist2); }
  void Take(int face, const Vector3d& q, double d2, int feature) {
    if (d2 < best.dist2 || (d2 == best.dist2 && best.face >= 0 && face < best.face)) {
      best.dist2 = d2;
      best.point = q;
      best.face = face;
      best.feature = feature;
    }
  }
};

struct WithinVisitor {  // FacesWithinDist2
  static constexpr bool kNearestFirst = false;
  double r2;
  std::vector<std::pair<double, int>>* out;
  bool Open(double box_d2) const { return OpensAt(box_d2, r2); }  // (rounding: see NearestVisitor)
  void Take(int face, const Vector3d&, double d2, int) {
    if (d2 <= r2) out->emplace_back(d2, face);
  }
};
}  // namespace

MeshQuery::Closest MeshQuery::ClosestPoint(const Vector3d& p, double max_dist2) const {
  NearestVisitor v;
  v.best.dist2 = max_dist2;
  Walk(p, v);
  if (v.best.face < 0) v.best.dist2 = max_dist2;
  return v.best;
}

void MeshQuery::ClosestPoints(const double* xs, const double* ys, const double* zs, int n, const double* max_dist2,
                              const int* seeds, int num_seeds, Closest* out) const {
  IWM_CHECK(n >= 1 && n <= kPacket, "MeshQuery::ClosestPoints: ", n, " points (expected 1..", kPacket, ")");
  for (int s = 0; s < num_seeds; ++s)
    IWM_CHECK(seeds[s] >= 0 && seeds[s] < num_faces(), "MeshQuery::ClosestPoints: seed face ", seeds[s],
              " (expected 0..", num_faces() - 1, ")");
  ClosestPacket(xs, ys, zs, n, max_dist2, seeds, num_seeds, out);
}

// The walk of ClosestPoint for 8 lanes at once (lanes past n repeat point 0): a box is opened
// while any lane may find a face at or below its best there, children are visited nearer
// (summed over the lanes) first, and every opened leaf's triangles are measured in all lanes
// (TriDist2, the bits of ClosestOnTriangle). Each lane keeps its (distance, face) minimum, as
// NearestVisitor does, so each result is ClosestPoint's.
__attribute__((target_clones("avx512f", "default")))
void MeshQuery::ClosestPacket(const double* xs0, const double* ys0, const double* zs0, int n, const double* max_dist2,
                              const int* seeds, int num_seeds, Closest* out) const {
  alignas(64) double xs[kPacket], ys[kPacket], zs[kPacket], best[kPacket], d2[kPacket], bl[kPacket], br[kPacket];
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
  auto BoxLanes = [&](const Vector3d& lo, const Vector3d& hi, double* o) {
    for (int m = 0; m < kPacket; ++m) {
      const double ex = std::max(std::max(lo[0] - xs[m], 0.0), xs[m] - hi[0]);
      const double ey = std::max(std::max(lo[1] - ys[m], 0.0), ys[m] - hi[1]);
      const double ez = std::max(std::max(lo[2] - zs[m], 0.0), zs[m] - hi[2]);
      o[m] = ex * ex + ey * ey + ez * ez;
    }
    return o;
  };
  auto box = [&](const Node& nd, double* o) { BoxLanes(nd.lo, nd.hi, o); };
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
        if (!opens(BoxLanes(lo, hi, bl))) continue;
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

void MeshQuery::FacesWithinDist2s(const double* xs, const double* ys, const double* zs, int n, const double* radius,
                                  std::vector<std::pair<double, int>>* const* out) const {
  IWM_CHECK(n >= 1 && n <= kPacket, "MeshQuery::FacesWithinDist2s: ", n, " points (expected 1..", kPacket, ")");
  WithinPacket(xs, ys, zs, n, radius, out);
}

// The walk of FacesWithinDist2 for 8 lanes at once (lanes past n take nothing): the same
// depth-first order, a box opened while any lane's ball may reach it, and each lane's faces
// appended in the order its own walk would append them.
__attribute__((target_clones("avx512f", "default")))
void MeshQuery::WithinPacket(const double* xs0, const double* ys0, const double* zs0, int n, const double* radius,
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
    bool open = false;
    for (int m = 0; m < kPacket; ++m) {
      const double ex = std::max(std::max(nd.lo[0] - xs[m], 0.0), xs[m] - nd.hi[0]);
      const double ey = std::max(std::max(nd.lo[1] - ys[m], 0.0), ys[m] - nd.hi[1]);
      const double ez = std::max(std::max(nd.lo[2] - zs[m], 0.0), zs[m] - nd.hi[2]);
      bd[m] = ex * ex + ey * ey + ez * ez;
      open |= OpensAt(bd[m], r2[m]);
    }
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

void MeshQuery::FacesWithin(const Vector3d& p, double radius, std::vector<int>* out) const {
  thread_local std::vector<std::pair<double, int>> found;
  found.clear();
  FacesWithinDist2(p, radius, &found);
  for (const auto& [d2, f] : found) out->push_back(f);
}

void MeshQuery::FacesWithinDist2(const Vector3d& p, double radius, std::vector<std::pair<double, int>>* out) const {
  WithinVisitor v{radius * radius, out};
  Walk(p, v);
}

int MeshQuery::BuildBoundary(int begin, int end) {
  const int id = static_cast<int>(bnodes_.size());
  bnodes_.emplace_back();
  BoundaryNode node;
  node.lo = Vector3d::Constant(1e300);
  node.hi = Vector3d::Constant(-1e300);
  node.weight = 0;
  for (int i = begin; i < end; ++i) {
    const BoundaryEdge& e = boundary_[i];
    node.lo = node.lo.cwiseMin(e.a).cwiseMin(e.b);
    node.hi = node.hi.cwiseMax(e.a).cwiseMax(e.b);
    node.weight += e.weight;
  }
  node.begin = begin;
  node.end = end;
  if (end - begin > kLeafSize) {
    int axis = 0;
    const Vector3d ext = node.hi - node.lo;
    if (ext[1] > ext[axis]) axis = 1;
    if (ext[2] > ext[axis]) axis = 2;
    const int mid = (begin + end) / 2;
    std::nth_element(boundary_.begin() + begin, boundary_.begin() + mid, boundary_.begin() + end,
                     [axis](const BoundaryEdge& x, const BoundaryEdge& y) { return x.a[axis] + x.b[axis] < y.a[axis] + y.b[axis]; });
    node.left = BuildBoundary(begin, mid);
    node.right = BuildBoundary(mid, end);
  }
  bnodes_[id] = node;
  return id;
}

double MeshQuery::WindingGradientBound(const Vector3d& p, double r, double limit) const {
  if (boundary_.empty()) return 0;
  constexpr double kInf = std::numeric_limits<double>::infinity();
  // |grad w(x)| <= 1/(4 pi) sum over boundary edges of |net| * length / dist(x, edge)^2, and
  // dist(x, edge) >= dist(p, edge's box) - r for x in the ball.
  double sum = 0;
  const double cap = limit * kFourPi;
  int stack[128];
  int sp = 0;
  stack[sp++] = 0;
  while (sp > 0) {
    const BoundaryNode& n = bnodes_[stack[--sp]];
    const double d = std::sqrt(BoxDist2(p, n.lo, n.hi)) - r;
    if (n.left < 0) {
      for (int i = n.begin; i < n.end; ++i) {
        const BoundaryEdge& e = boundary_[i];
        const Vector3d ab = e.b - e.a;
        const double len2 = ab.squaredNorm();
        const double t = len2 > 0 ? std::clamp((p - e.a).dot(ab) / len2, 0.0, 1.0) : 0.0;
        const double de = (e.a + t * ab - p).norm() - r;
        if (!(de > 0)) return kInf;
        sum += e.weight / (de * de);
      }
    } else if (d > 0 && d >= 2 * (n.hi - n.lo).norm()) {
      sum += n.weight / (d * d);
    } else {
      stack[sp++] = n.left;
      stack[sp++] = n.right;
    }
    if (sum > cap) return kInf;
  }
  return sum / kFourPi;
}

double MeshQuery::UnsignedDistance(const Vector3d& p) const { return std::sqrt(ClosestPoint(p).dist2); }

Vector3d MeshQuery::PseudoNormal(const Closest& c) const {
  if (c.feature == 0) return face_normal_[c.face];
  if (c.feature <= 3) return edge_normal_[3 * c.face + c.feature - 1];
  return vertex_normal_[faces_[3 * c.face + c.feature - 4]];
}

bool MeshQuery::Suspect(const Closest& c) const {
  // Any defect bit: next to an open or non-manifold edge w can disagree with the normal even
  // at points closest to the inside of a face touching it.
  return face_suspect_[c.face] != 0;
}

MeshQuery::Signed MeshQuery::SignedClosest(const Vector3d& p, double hint_dist, int known_side) const {
  double bound = 1e300;
  if (hint_dist >= 0) bound = hint_dist * hint_dist * (1 + 1e-9) + 1e-30;
  Closest c = ClosestPoint(p, bound);
  if (c.face < 0) c = ClosestPoint(p);
  return Sign(p, c, known_side);
}

// The pseudo-normal's side of p (closest point c, d > 0): +1 inside, -1 outside, 0 when the
// sign must come from the winding number (a defect, or local evidence that disagrees).
int MeshQuery::NormalSide(const Vector3d& p, const Closest& c, double d) const {
  if (Suspect(c)) return 0;
  // The pseudo-normal is exact on a clean mesh; real meshes have folds and near-degenerate
  // fans where it is not, so it is trusted only when the local evidence agrees: for an edge,
  // both face planes on the same side; for a vertex, a clear angle to its normal.
  const Vector3d r = p - c.point;
  const Vector3d pn = PseudoNormal(c);
  const double s = r.dot(pn);
  bool fallback = s == 0;
  if (c.feature >= 1 && c.feature <= 3) {
    const double s0 = r.dot(face_normal_[c.face]);
    const double s1 = r.dot(pn - face_normal_[c.face]);  // the other face's normal (manifold edge)
    fallback |= (s0 < 0) != (s1 < 0);
  } else if (c.feature >= 4) {
    fallback |= std::abs(s) < 0.5 * d * pn.norm();
  }
  if (fallback) return 0;
  return s < 0 ? 1 : -1;
}

bool MeshQuery::SignNeedsWinding(const Vector3d& p, const Closest& c) const {
  const double d = std::sqrt(c.dist2);
  return d != 0 && NormalSide(p, c, d) == 0;
}

MeshQuery::Signed MeshQuery::Sign(const Vector3d& p, const Closest& c, int known_side, double w) const {
  IWM_CHECK(c.face >= 0 && c.face < num_faces(), "MeshQuery::Sign: no closest face (", c.face, ")");
  Signed out;
  out.face = c.face;
  out.feature = c.feature;
  out.d = std::sqrt(c.dist2);
  if (out.d == 0) return out;
  const int side = NormalSide(p, c, out.d);
  bool inside = side > 0;
  if (side == 0) {
    out.suspect = true;
    if (known_side != 0) {
      inside = known_side > 0;
    } else {
      out.w = std::isnan(w) ? WindingNumber(p) : w;
      inside = out.w >= 0.5;
    }
  }
  if (inside) out.d = -out.d;
  return out;
}

double MeshQuery::SignedDistance(const Vector3d& p, double hint_dist) const {
  return SignedClosest(p, hint_dist).d;
}

// The far-field (dipole) term of a node at p, and whether p is far enough for it (dist > kBeta
// * radius); written out per coordinate so that WindingLanes computes the same bits.
inline bool FarField(const Eigen::Vector3d& centroid, const Eigen::Vector3d& normal_area, double radius, double px,
                     double py, double pz, double* value) {
  const double rx = centroid[0] - px, ry = centroid[1] - py, rz = centroid[2] - pz;
  const double dist = std::sqrt(rx * rx + ry * ry + rz * rz);
  *value = (normal_area[0] * rx + normal_area[1] * ry + normal_area[2] * rz) / (dist * dist * dist) * kInv4Pi;
  return dist > kBeta * radius;
}

// The winding number of the lanes in `lanes` (bit m: point m) at once, hierarchically: a node
// whose centroid is far (> kBeta * radius) contributes its dipole, a near leaf its triangles'
// solid angles, a near inner node its children's sum. WindingNumber is one lane of this, so
// the two give the same bits.
void MeshQuery::WindingLanes(int id, const double* xs, const double* ys, const double* zs, unsigned lanes,
                             double* out) const {
  const Node& n = nodes_[id];
  double far[kPacket];
  bool is_far[kPacket];
  for (int m = 0; m < kPacket; ++m)  // all lanes (vectorized), then the active ones taken
    is_far[m] = FarField(n.centroid, n.normal_area, n.radius, xs[m], ys[m], zs[m], &far[m]);
  unsigned near = 0;
  for (int m = 0; m < kPacket; ++m) {
    if (!((lanes >> m) & 1)) continue;
    if (is_far[m]) out[m] = far[m];
    else near |= 1u << m;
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

void MeshQuery::WindingNumbers(const double* xs, const double* ys, const double* zs, int n, double* out) const {
  IWM_CHECK(n >= 1 && n <= kPacket, "MeshQuery::WindingNumbers: ", n, " points (expected 1..", kPacket, ")");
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

size_t MeshQuery::MemoryBytes() const {
  return sizeof(*this) + tri_.capacity() * sizeof(Tri) + nodes_.capacity() * sizeof(Node) +
         (face_normal_.capacity() + vertex_normal_.capacity() + edge_normal_.capacity()) * sizeof(Eigen::Vector3d) +
         (faces_.capacity() + face_tri_.capacity()) * sizeof(int) + face_sharp_.capacity() + face_suspect_.capacity() +
         boundary_.capacity() * sizeof(BoundaryEdge) + bnodes_.capacity() * sizeof(BoundaryNode);
}

int MeshQuery::num_suspect_faces() const {
  return static_cast<int>(std::count_if(face_suspect_.begin(), face_suspect_.end(),
                                        [](unsigned char b) { return b != 0; }));
}

}  // namespace iwm::assets
