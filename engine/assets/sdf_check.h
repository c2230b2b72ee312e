// SdfCheck: measures a signed distance field against the exact signed point-to-mesh distance
// (MeshQuery: exact closest point, sign from the generalized winding number everywhere), on seeded random points within a band of the surface and on points concentrated
// around sharp edges and corners (where trilinear fields err most). Used by the tests, by
// scripts/sdf_accuracy.lua (all AutoMate sockets) and by sdf:check in Lua.
// Owner: assets. Free function; thread-safe (uses the global pool for the exact distances).
// Units: metres; frame: the mesh's.
#pragma once

#include <Eigen/Core>
#include <cstdint>

#include "assets/mesh.h"
#include "assets/sdf.h"

namespace iwm::assets {

struct SdfCheckOptions {
  int random_points = 20000;  // uniform in the box grown by band_m + 1 mm, kept when |d| <= band_m
  int edge_points =
      10000;  // around sharp-edge and corner points: offset r = band_m u^3 in a random direction
  double band_m = 0.002;       // only points with exact |d| <= band_m count
  double edge_angle_deg = 30;  // dihedral angle that makes an edge sharp
  uint64_t seed = 1;
};

struct SdfCheckReport {
  int points = 0;        // points compared (random + edge, all within the band)
  int edge_points = 0;   // of which near edges and corners
  double max_error = 0;  // max |sdf - exact| (m)
  double p99_error = 0, mean_error = 0;
  Eigen::Vector3d worst_point = Eigen::Vector3d::Zero();
  double worst_exact = 0;  // exact signed distance at the worst point
  int wrong_sign = 0;      // sign differs (any distance)
  int wrong_sign_far = 0;  // sign differs where the exact |d| > one voxel
  double max_gradient_error =
      0;  // max |grad - exact direction| where |d| > one voxel (unsigned angle proxy)
};

SdfCheckReport CheckSdf(const TriMesh& mesh, const Sdf& sdf, const SdfCheckOptions& options = {});

}  // namespace iwm::assets
