// Surface point sampling: area-weighted, evenly spread points with outward normals, and
// points along sharp feature edges (where contact concentrates on a plug's bottom rim).
// Owner: assets. Free functions, thread-safe on distinct Rngs. Units: metres; frame: mesh.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <vector>

#include "assets/mesh.h"
#include "core/rng.h"

namespace iwm::assets {

using Points = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;

struct SurfaceSamples {
  Points points;   // n x 3
  Points normals;  // n x 3, unit, outward (the face normal; edge points: mean of both faces)
  std::vector<int> faces;  // face each point lies on (edge points: the first of the two faces)
  int num() const { return static_cast<int>(points.rows()); }
};

// n points spread evenly over the surface: 6n area-weighted random candidates (seeded by rng),
// thinned by farthest-point selection, so no two points cluster. Deterministic for a given
// mesh, n and rng state. Throws on n < 1 or a mesh without area.
SurfaceSamples SampleSurface(const TriMesh& mesh, int n, Rng& rng);

// Points along every edge whose dihedral angle exceeds min_angle_deg (and along open
// boundaries), about spacing_m apart, plus the vertices at the ends of such edges.
SurfaceSamples SampleSharpEdges(const TriMesh& mesh, double spacing_m, double min_angle_deg = 30.0);

// Concatenates samples (surface then edges).
SurfaceSamples Concat(const SurfaceSamples& a, const SurfaceSamples& b);

}  // namespace iwm::assets
