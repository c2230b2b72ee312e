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
constexpr double kFourPi = 4 * 3.14159265358979323846;
constexpr int kLeafSize = 4;

double BoxDist2(const Vector3d& p, const Vector3d& lo, const Vector3d& hi) {
  double d2 = 0;
  for (int k = 0; k < 3; ++k) {
    const double e = std::max({lo[k] - p[k], 0.0, p[k] - hi[k]});
    d2 += e * e;
  }
  return d2;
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
        lo1 = std::min(lo1, axis.dot(t1[k]));
        hi1 = std::max(hi1, axis.dot(t1[k]));
        lo2 = std::min(lo2, axis.dot(t2[k]));
        hi2 = std::max(hi2, axis.dot(t2[k]));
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

}  // namespace

Vector3d ClosestOnTriangle(const Vector3d& p, const Vector3d& a, const Vector3d& b,
                           const Vector3d& c, int* feature) {
  return ClosestOnTriangleInline(p, a, b, c, feature);
}

MeshQuery::MeshQuery(const TriMesh& mesh) {
  const int nf = mesh.num_faces(), nv = mesh.num_vertices();
  IWM_CHECK(nf > 0, "MeshQuery: mesh '", mesh.name, "' has no faces");
  faces_.resize(static_cast<size_t>(nf) * 3);
  tri_.resize(nf);
  face_normal_.resize(nf);
  auto V = [&](int i) {
    return Vector3d(mesh.vertices(i, 0), mesh.vertices(i, 1), mesh.vertices(i, 2));
  };
  for (int f = 0; f < nf; ++f) {
    for (int c = 0; c < 3; ++c) {
      const int v = mesh.faces(f, c);
      IWM_CHECK(v >= 0 && v < nv, "MeshQuery: mesh '", mesh.name, "' face ", f,
                " has vertex index ", v, " (expected 0..", nv - 1, ")");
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
  std::vector<unsigned char> edge_bad(static_cast<size_t>(nf) * 3, 0),
      edge_sharp(static_cast<size_t>(nf) * 3, 0);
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
    if (good && face_normal_[(std::abs(uses[0]) - 1) / 3].dot(
                    face_normal_[(std::abs(uses[1]) - 1) / 3]) < -0.2)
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
      const Vector3d e1 = V(faces_[3 * f + (c + 1) % 3]) - p,
                     e2 = V(faces_[3 * f + (c + 2) % 3]) - p;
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
      if (n.squaredNorm() == 0) {
        face_bad[t.face] = 1;
        continue;
      }
      const Vector3d c = (t.a + t.b + t.c) / 3.0;
      const Vector3d out = c + eps * n, in = c - eps * n;
      xs[2 * np] = out[0];
      ys[2 * np] = out[1];
      zs[2 * np] = out[2];
      xs[2 * np + 1] = in[0];
      ys[2 * np + 1] = in[1];
      zs[2 * np + 1] = in[2];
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
  node.centroid =
      area_sum > 0 ? Vector3d(node.centroid / area_sum) : Vector3d(0.5 * (node.lo + node.hi));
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
  bool Open(double box_d2) const { return MeshQuery::OpensAt(box_d2, best.dist2); }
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
  bool Open(double box_d2) const {
    return MeshQuery::OpensAt(box_d2, r2);
  }  // (rounding: see NearestVisitor)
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

void MeshQuery::FacesWithin(const Vector3d& p, double radius, std::vector<int>* out) const {
  thread_local std::vector<std::pair<double, int>> found;
  found.clear();
  FacesWithinDist2(p, radius, &found);
  for (const auto& [d2, f] : found) out->push_back(f);
}

void MeshQuery::FacesWithinDist2(const Vector3d& p, double radius,
                                 std::vector<std::pair<double, int>>* out) const {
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
                     [axis](const BoundaryEdge& x, const BoundaryEdge& y) {
                       return x.a[axis] + x.b[axis] < y.a[axis] + y.b[axis];
                     });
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

double MeshQuery::UnsignedDistance(const Vector3d& p) const {
  return std::sqrt(ClosestPoint(p).dist2);
}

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

MeshQuery::Signed MeshQuery::SignedClosest(const Vector3d& p, double hint_dist,
                                           int known_side) const {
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

MeshQuery::Signed MeshQuery::Sign(const Vector3d& p, const Closest& c, int known_side,
                                  double w) const {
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

size_t MeshQuery::MemoryBytes() const {
  return sizeof(*this) + tri_.capacity() * sizeof(Tri) + nodes_.capacity() * sizeof(Node) +
         (face_normal_.capacity() + vertex_normal_.capacity() + edge_normal_.capacity()) *
             sizeof(Eigen::Vector3d) +
         (faces_.capacity() + face_tri_.capacity()) * sizeof(int) + face_sharp_.capacity() +
         face_suspect_.capacity() + boundary_.capacity() * sizeof(BoundaryEdge) +
         bnodes_.capacity() * sizeof(BoundaryNode);
}

int MeshQuery::num_suspect_faces() const {
  return static_cast<int>(std::count_if(face_suspect_.begin(), face_suspect_.end(),
                                        [](unsigned char b) { return b != 0; }));
}

}  // namespace iwm::assets
