// Mass properties and simple measures of a closed triangle mesh. Owner: assets.
// Free functions, thread-safe. Units: metres, kilograms, kg m^2; frame: the mesh's own.
// Volume, centre of mass and inertia come from the divergence theorem over signed
// tetrahedra (exact for a closed, outward mesh; Mirtich 1996, Eberly's formulation).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "assets/mesh.h"

namespace iwm::assets {

struct Aabb {
  Eigen::Vector3d lo = Eigen::Vector3d::Zero(), hi = Eigen::Vector3d::Zero();
  Eigen::Vector3d size() const { return hi - lo; }
  Eigen::Vector3d center() const { return 0.5 * (lo + hi); }
};

struct MassProperties {
  double volume = 0;                                      // m^3 (negative when the mesh is inward)
  double mass = 0;                                        // kg, density * volume
  Eigen::Vector3d com = Eigen::Vector3d::Zero();          // centre of mass, mesh frame
  Eigen::Matrix3d inertia_com = Eigen::Matrix3d::Zero();  // about the centre of mass
};

Aabb BoundingBox(const TriMesh& mesh);
double SurfaceArea(const TriMesh& mesh);
double SignedVolume(const TriMesh& mesh);
// Throws iwm::Error naming the mesh when density <= 0 or the volume is not positive.
MassProperties ComputeMassProperties(const TriMesh& mesh, double density);

// Connected components over shared vertices: component id per face, returns the count.
int FaceComponents(const TriMesh& mesh, std::vector<int>* component);

}  // namespace iwm::assets
