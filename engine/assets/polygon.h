// 2-D polygons for the procedural generator: deterministic sine and cosine, regular and
// parametric outlines, mitred offsets, and ear-clipping triangulation of a polygon with holes.
// Owner: assets (generator). Free functions, thread-safe. Units: metres.
// Determinism: this file is compiled with -ffp-contract=off and uses only +, -, *, / and
// sqrt (IEEE-exact) - no libm transcendental - so the same inputs give the same bits on every
// x86-64 machine and -march level. Polygons are counter-clockwise, without repeated closing
// vertex.
#pragma once

#include <array>
#include <vector>

namespace iwm::assets::poly {

struct P2 {
  double x = 0, y = 0;
};
using Polygon = std::vector<P2>;
using Tri = std::array<int, 3>;

constexpr double kPi = 3.14159265358979323846;

// sin and cos of a (radians, any range) by range reduction and Taylor series (error < 1e-15).
void SinCos(double a, double* s, double* c);

double SignedArea(const Polygon& p);
// A regular n-gon with the given apothem (centre-to-edge distance), first edge normal at
// angle phase, centred at (cx, cy).
Polygon RegularPolygon(int n, double apothem, double phase = 0, double cx = 0, double cy = 0);
// Moves every edge outward (d > 0) or inward (d < 0) by |d| along its normal and intersects
// neighbouring edges (a mitred offset): edges stay parallel at exactly distance |d|.
Polygon MitreOffset(const Polygon& p, double d);
Polygon Translate(const Polygon& p, double dx, double dy);

// Triangulates the region inside outer and outside every hole (holes clockwise or not; they
// are re-oriented). Returns triangles as indices into the concatenation outer + holes...,
// counter-clockwise. Throws iwm::Error when the input is not a simple polygon with disjoint holes.
std::vector<Tri> Triangulate(const Polygon& outer, const std::vector<Polygon>& holes);

}  // namespace iwm::assets::poly
