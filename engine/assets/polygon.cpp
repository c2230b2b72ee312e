#include "assets/polygon.h"

#include <algorithm>
#include <cmath>
#include <list>

#include "core/error.h"

namespace iwm::assets::poly {
namespace {

double Cross(const P2& o, const P2& a, const P2& b) {
  return (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x);
}
double Cross2(double ax, double ay, double bx, double by) { return ax * by - ay * bx; }
bool Same(const P2& a, const P2& b) { return a.x == b.x && a.y == b.y; }

// Proper or touching intersection of segments ab and cd, ignoring shared endpoints.
bool SegmentsIntersect(const P2& a, const P2& b, const P2& c, const P2& d) {
  if (Same(a, c) || Same(a, d) || Same(b, c) || Same(b, d)) return false;
  const double d1 = Cross(c, d, a), d2 = Cross(c, d, b), d3 = Cross(a, b, c), d4 = Cross(a, b, d);
  if (((d1 > 0 && d2 < 0) || (d1 < 0 && d2 > 0)) && ((d3 > 0 && d4 < 0) || (d3 < 0 && d4 > 0)))
    return true;
  auto on = [](const P2& p, const P2& q, const P2& r) {  // r on segment pq (collinear assumed)
    return std::min(p.x, q.x) <= r.x && r.x <= std::max(p.x, q.x) && std::min(p.y, q.y) <= r.y &&
           r.y <= std::max(p.y, q.y);
  };
  if (d1 == 0 && on(c, d, a)) return true;
  if (d2 == 0 && on(c, d, b)) return true;
  if (d3 == 0 && on(a, b, c)) return true;
  if (d4 == 0 && on(a, b, d)) return true;
  return false;
}

bool InTriangleOrOnEdge(const P2& p, const P2& a, const P2& b, const P2& c) {
  return Cross(a, b, p) >= 0 && Cross(b, c, p) >= 0 && Cross(c, a, p) >= 0;
}

}  // namespace

void SinCos(double a, double* s, double* c) {
  // Reduce to r in [-pi/4, pi/4] and a quadrant q.
  const double half_pi = kPi / 2;
  const double qd = std::nearbyint(a / half_pi);
  const double r = a - qd * half_pi;
  const long q = static_cast<long>(qd) & 3;
  const double r2 = r * r;
  // Taylor series to degree 17/16: |error| < 1e-16 on [-pi/4, pi/4].
  double sn = 1.0 / 355687428096000.0;  // 1/17!
  sn = sn * -r2 + 1.0 / 1307674368000.0;
  sn = sn * -r2 + 1.0 / 6227020800.0;
  sn = sn * -r2 + 1.0 / 39916800.0;
  sn = sn * -r2 + 1.0 / 362880.0;
  sn = sn * -r2 + 1.0 / 5040.0;
  sn = sn * -r2 + 1.0 / 120.0;
  sn = sn * -r2 + 1.0 / 6.0;
  sn = r - r * r2 * sn;
  double cs = 1.0 / 20922789888000.0;  // 1/16!
  cs = cs * -r2 + 1.0 / 87178291200.0;
  cs = cs * -r2 + 1.0 / 479001600.0;
  cs = cs * -r2 + 1.0 / 3628800.0;
  cs = cs * -r2 + 1.0 / 40320.0;
  cs = cs * -r2 + 1.0 / 720.0;
  cs = cs * -r2 + 1.0 / 24.0;
  cs = cs * -r2 + 0.5;
  cs = 1.0 - r2 * cs;
  switch (q) {
    case 0:
      *s = sn;
      *c = cs;
      break;
    case 1:
      *s = cs;
      *c = -sn;
      break;
    case 2:
      *s = -sn;
      *c = -cs;
      break;
    default:
      *s = -cs;
      *c = sn;
      break;
  }
}

double SignedArea(const Polygon& p) {
  double a = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    const P2& u = p[i];
    const P2& v = p[(i + 1) % p.size()];
    a += u.x * v.y - v.x * u.y;
  }
  return 0.5 * a;
}

Polygon RegularPolygon(int n, double apothem, double phase, double cx, double cy) {
  IWM_CHECK(n >= 3 && apothem > 0, "assets.generate: bad regular polygon (n ", n, ", apothem ",
            apothem, ")");
  double s, c;
  SinCos(kPi / n, &s, &c);
  const double radius = apothem / c;
  Polygon p(n);
  for (int i = 0; i < n; ++i) {
    double si, ci;
    SinCos(phase + (2 * i - 1) * kPi / n, &si, &ci);  // vertices straddle the edge normals
    p[i] = P2{cx + radius * ci, cy + radius * si};
  }
  return p;
}

Polygon MitreOffset(const Polygon& p, double d) {
  const size_t n = p.size();
  Polygon out(n);
  for (size_t i = 0; i < n; ++i) {
    const P2& a = p[(i + n - 1) % n];
    const P2& b = p[i];
    const P2& c = p[(i + 1) % n];
    // Outward unit normals of edges ab and bc (CCW polygon: outward is to the right).
    double e1x = b.x - a.x, e1y = b.y - a.y, e2x = c.x - b.x, e2y = c.y - b.y;
    const double l1 = std::sqrt(e1x * e1x + e1y * e1y), l2 = std::sqrt(e2x * e2x + e2y * e2y);
    e1x /= l1;
    e1y /= l1;
    e2x /= l2;
    e2y /= l2;
    const double n1x = e1y, n1y = -e1x, n2x = e2y, n2y = -e2x;
    const double den = 1.0 + (n1x * n2x + n1y * n2y);
    IWM_CHECK(den > 1e-6, "assets.generate: polygon folds back at a vertex (offset impossible)");
    // Mitre vector m with m.n1 = m.n2 = d: m = d (n1 + n2) / (1 + n1.n2).
    out[i] = P2{b.x + d * (n1x + n2x) / den, b.y + d * (n1y + n2y) / den};
  }
  return out;
}

Polygon Translate(const Polygon& p, double dx, double dy) {
  Polygon q = p;
  for (P2& v : q) {
    v.x += dx;
    v.y += dy;
  }
  return q;
}

std::vector<Tri> Triangulate(const Polygon& outer, const std::vector<Polygon>& holes) {
  std::vector<P2> pts(outer.begin(), outer.end());
  std::vector<int> ring;
  const bool outer_ccw = SignedArea(outer) > 0;
  for (size_t i = 0; i < outer.size(); ++i)
    ring.push_back(static_cast<int>(outer_ccw ? i : outer.size() - 1 - i));
  struct HoleRef {
    std::vector<int> idx;
    double max_x;
  };
  std::vector<HoleRef> hs;
  for (const Polygon& h : holes) {
    const int base = static_cast<int>(pts.size());
    pts.insert(pts.end(), h.begin(), h.end());
    HoleRef r;
    const bool ccw = SignedArea(h) > 0;  // holes must run clockwise in the merged ring
    for (size_t i = 0; i < h.size(); ++i)
      r.idx.push_back(base + static_cast<int>(ccw ? h.size() - 1 - i : i));
    r.max_x = -1e300;
    for (const P2& p : h) r.max_x = std::max(r.max_x, p.x);
    hs.push_back(r);
  }
  std::sort(hs.begin(), hs.end(),
            [](const HoleRef& a, const HoleRef& b) { return a.max_x > b.max_x; });
  for (size_t hi = 0; hi < hs.size(); ++hi) {
    const std::vector<int>& h = hs[hi].idx;
    // Try hole vertices from the rightmost leftwards until one sees a vertex of the ring.
    std::vector<int> order(h.size());
    for (size_t i = 0; i < h.size(); ++i) order[i] = static_cast<int>(i);
    std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
      return pts[h[a]].x > pts[h[b]].x || (pts[h[a]].x == pts[h[b]].x && pts[h[a]].y < pts[h[b]].y);
    });
    int best = -1, mi = -1;
    const int n = static_cast<int>(ring.size());
    for (int cand : order) {
      const P2 M = pts[h[cand]];
      double best_d = 1e300;
      for (int k = 0; k < n; ++k) {
        const P2 P = pts[ring[k]];
        const double dd = (P.x - M.x) * (P.x - M.x) + (P.y - M.y) * (P.y - M.y);
        if (dd >= best_d) continue;
        const P2 A = pts[ring[(k + n - 1) % n]], B = pts[ring[(k + 1) % n]];
        const double vx = M.x - P.x, vy = M.y - P.y;
        const bool convex = Cross(A, P, B) > 0;
        const double cb = Cross2(B.x - P.x, B.y - P.y, vx, vy),
                     ca = Cross2(vx, vy, A.x - P.x, A.y - P.y);
        const bool in_cone = convex ? (cb > 0 && ca > 0)
                                    : !(Cross2(A.x - P.x, A.y - P.y, vx, vy) >= 0 &&
                                        Cross2(vx, vy, B.x - P.x, B.y - P.y) >= 0);
        if (!in_cone) continue;
        bool clear = true;
        for (int e = 0; e < n && clear; ++e)
          clear = !SegmentsIntersect(P, M, pts[ring[e]], pts[ring[(e + 1) % n]]);
        for (size_t hj = hi; hj < hs.size() && clear; ++hj) {
          const std::vector<int>& o = hs[hj].idx;
          for (size_t e = 0; e < o.size() && clear; ++e)
            clear = !SegmentsIntersect(P, M, pts[o[e]], pts[o[(e + 1) % o.size()]]);
        }
        if (clear) {
          best = k;
          best_d = dd;
        }
      }
      if (best >= 0) {
        mi = cand;
        break;
      }
    }
    IWM_CHECK(
        best >= 0,
        "assets.generate: cannot bridge a hole into its outline (holes overlap the outline?)");
    std::vector<int> merged(ring.begin(), ring.begin() + best + 1);
    for (size_t i = 0; i <= h.size(); ++i) merged.push_back(h[(mi + i) % h.size()]);
    merged.push_back(ring[best]);
    merged.insert(merged.end(), ring.begin() + best + 1, ring.end());
    ring = std::move(merged);
  }
  // Ear clipping.
  std::vector<Tri> tris;
  std::list<int> L(ring.begin(), ring.end());
  auto next = [&](std::list<int>::iterator it) {
    ++it;
    return it == L.end() ? L.begin() : it;
  };
  auto prev = [&](std::list<int>::iterator it) {
    return it == L.begin() ? std::prev(L.end()) : std::prev(it);
  };
  int guard = 0;
  while (L.size() > 3) {
    bool clipped = false;
    for (auto it = L.begin(); it != L.end(); ++it) {
      const auto ia = prev(it), ic = next(it);
      const P2 A = pts[*ia], B = pts[*it], C = pts[*ic];
      if (Cross(A, B, C) <= 0) continue;
      bool ear = true;
      for (auto jt = L.begin(); jt != L.end() && ear; ++jt) {
        if (jt == ia || jt == it || jt == ic) continue;
        const P2 Q = pts[*jt];
        if (Same(Q, A) || Same(Q, B) || Same(Q, C)) continue;
        if (InTriangleOrOnEdge(Q, A, B, C)) ear = false;
      }
      if (!ear) continue;
      tris.push_back({*ia, *it, *ic});
      L.erase(it);
      clipped = true;
      break;
    }
    if (!clipped) {
      // What is left may be a zero-area slit where two bridges meet: nothing to cover.
      double area2 = 0;
      for (auto it = L.begin(); it != L.end(); ++it) {
        const P2 a = pts[*it], b = pts[*next(it)];
        area2 += a.x * b.y - b.x * a.y;
      }
      double scale = 0;
      for (int i : L) scale = std::max({scale, std::abs(pts[i].x), std::abs(pts[i].y)});
      if (std::abs(area2) <= 1e-12 * scale * scale) break;
    }
    IWM_CHECK(clipped && ++guard < 1000000, "assets.generate: polygon triangulation failed (",
              L.size(), " vertices left; self-intersecting outline?)");
  }
  if (L.size() == 3) {  // (more than 3 left only for a zero-area slit)
    auto it = L.begin();
    const int a = *it++, b = *it++, c = *it;
    if (Cross(pts[a], pts[b], pts[c]) > 0) tris.push_back({a, b, c});
  }
  return tris;
}

}  // namespace iwm::assets::poly
