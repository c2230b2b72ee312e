// Simple triangle-mesh primitives for tests, benchmarks, stand-in robot parts (fingers,
// hand, table) and standalone scenes. Faces are counter-clockwise seen from outside.
// Owner: render engineer. Threading: pure functions. Units: metres.
#pragma once

#include "assets/mesh.h"

namespace iwm::render {

// Axis-aligned box centred at the origin, each face split into subdivisions^2 quads.
assets::TriMesh MakeBox(const Eigen::Vector3d& size, int subdivisions = 1);

// Rectangle in the z = 0 plane centred at the origin, normal +z, (subdivisions^2 quads).
assets::TriMesh MakePlane(double size_x, double size_y, int subdivisions = 1);

// Cylinder along z, base at z = 0, top at z = height, closed by two fans.
assets::TriMesh MakeCylinder(double radius, double height, int segments = 32);

// A socket-like block: size.x by size.y footprint, base at z = 0, top at z = size.z, with
// a round blind hole of the given radius and depth drilled down from the top centre.
assets::TriMesh MakeBlockWithHole(const Eigen::Vector3d& size, double hole_radius,
                                  double hole_depth, int segments = 48);

// Concatenates meshes (no welding); the name is the first one's.
assets::TriMesh Concat(const assets::TriMesh& a, const assets::TriMesh& b);

// Applies x -> R x + p to every vertex.
assets::TriMesh Transformed(const assets::TriMesh& mesh, const Eigen::Matrix3d& R,
                            const Eigen::Vector3d& p);

}  // namespace iwm::render
