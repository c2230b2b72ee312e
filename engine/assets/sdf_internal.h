// Pieces of the SDF shared by its build (sdf_build_block.cpp) and its queries (sdf_query.cpp): the
// reference points of winding cells and the signed segment-triangle crossing they count.
#pragma once

#include <Eigen/Core>

namespace iwm::assets::sdf_internal {

// Reference points of a winding cell (in voxels from its centre): the centre, or one of the
// points halfway to the corners when a face passes through the centre.
constexpr int kWindingRefs = 9;
inline Eigen::Vector3d WindingRef(int r) {
  if (r == 0) return Eigen::Vector3d::Zero();
  return 0.25 *
         Eigen::Vector3d(((r - 1) & 4) ? 1 : -1, ((r - 1) & 2) ? 1 : -1, ((r - 1) & 1) ? 1 : -1);
}

// Signed crossing of segment a -> b with triangle t (a, b, c as 9 doubles): +1 entering it from
// its front (the side its normal points to), -1 leaving, 0 when they do not meet.
inline double SegmentCrossing(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const double* t) {
  using Eigen::Vector3d;
  const Vector3d v0(t[0], t[1], t[2]), e1 = Vector3d(t[3], t[4], t[5]) - v0,
                                       e2 = Vector3d(t[6], t[7], t[8]) - v0;
  const Vector3d n = e1.cross(e2);
  const double sa = n.dot(a - v0), sb = n.dot(b - v0);
  if ((sa > 0) == (sb > 0) || sa == sb) return 0;
  const Vector3d x = a + (sa / (sa - sb)) * (b - a) - v0;
  // Barycentric coordinates of x (in the plane).
  const double d00 = e1.dot(e1), d01 = e1.dot(e2), d11 = e2.dot(e2), d20 = x.dot(e1),
               d21 = x.dot(e2);
  const double den = d00 * d11 - d01 * d01;
  if (!(den > 0)) return 0;
  const double v = (d11 * d20 - d01 * d21) / den, w = (d00 * d21 - d01 * d20) / den;
  if (v < 0 || w < 0 || v + w > 1) return 0;
  return sa > 0 ? 1.0 : -1.0;
}

}  // namespace iwm::assets::sdf_internal
