// The SIMD steps of the SDF build's list rule and measurements (sdf_build_block.cpp): over the
// 64 grid points of ListFaces and the points of MeasuredOff / UnseenFacesOff, which points stop
// scanning, which a face can still reach (exact lower bounds, so skipping the others changes no
// result), the packed evaluation of the rest, and the tie hits. Internal to the assets layer.
// Owner: BlockBuilder. Pure functions (thread-safe). Units: metres.
// The *Avx512 functions run only where HasAvx512(); the others are cloned for AVX-512 and a
// default target (chosen at load time), which round alike (the clones are made where they are
// defined: these declarations name the dispatching symbol).
#pragma once

#include <cstddef>
#include <cstdint>

#include "assets/mesh_query.h"

namespace iwm::assets::sdf_build {

// What FacePointsAvx512 bounds a face with (its point-independent part): whether it is
// well-shaped (WellShaped), its bounding box, unit normal and the in-plane outward unit normals
// of its edges ab, bc, ca: a point's distance to the plane and to the edge line it lies farthest
// outside (in the plane) bound its distance, d^2 >= plane^2 + outside^2.
struct FaceBound {
  bool ok = false;
  double lo[3], hi[3], n[3], m[3][3];
};

// ListFaces' per-face steps over the 64 grid points, cloned as TriangleDist2Lanes is.
// Which points stop scanning before face `scanned` (at distance rj from the centre): those
// whose best cannot be come within `tie` of any more; returns how many still scan.
int64_t StopScans(double rj, double tie, size_t scanned, const double* gdelta, const double* gbest,
                  double* gfinal, int64_t* gused);

// ListFaces' work on one face (abc) at the 64 grid points, octant-major (8 octants of 2x2x2
// points, one 8-lane vector each). An octant is evaluated only when some point of it still
// scans (gused < 0) and, with `bound`, the face's distance at the octant's centre (o*) minus
// its radius orad (a lower bound at its points: the distance is 1-Lipschitz; orad holds a
// margin for rounding) is within that point's gbest + tie: otherwise the face can neither
// lower a point's best nor come within `tie` of it. (A NaN bound keeps the octant: a face with
// coincident corners is NaN at some points, not at others.) Evaluated: row = sqrt(d2), gbest =
// min(gbest, row); skipped: row = +infinity. std::sqrt is vectorized because this file builds
// with -fno-math-errno (CMakeLists.txt): vsqrtpd, correctly rounded in every build (not Eigen's
// packet sqrt: with AVX-512 enabled at compile time (IWM_NATIVE) and EIGEN_FAST_MATH, its
// default, that is rsqrt14 plus two Newton steps). Returns the evaluated octants' bits.
unsigned FaceOctants(const double* gx, const double* gy, const double* gz, const int64_t* gused,
                     const double* ox, const double* oy, const double* oz, const double* orad,
                     bool bound, double tie, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                     const Eigen::Vector3d& c, double* row, double* gbest);

// The bound of face t (ok = false for a face not WellShaped: no bound).
FaceBound MakeFaceBound(const TriangleEdges& t);

// FaceOctants' work where the machine has AVX-512, point by point: a point is evaluated when
// it still scans and (given a well-shaped face's bound fb) the face's lower bound there (the
// larger of the distance to its bounding box and sqrt(plane^2 + outside^2); less a margin for
// rounding) is within gbest + tie.
// The evaluated points are packed into whole vectors (compress), run through the same kernel
// (TriangleDist2At, lane for lane the same arithmetic) and unpacked into the row (expand; +infinity for
// the others).
__attribute__((target("avx512f"))) void FacePointsAvx512(
    const double* gx, const double* gy, const double* gz, const int64_t* gused, const FaceBound* fb,
    double tie, const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c,
    double* row, double* gbest);

// NearestLanes' step on one face where the machine has AVX-512: for each vector of 8 points
// (n a multiple of 8) holding an active point the face's bound does not put beyond its best
// (sqrt(pbest)), the squared distances through the same kernel, and pbest lowered where
// active. A point the bound excludes could not have lowered its best.
__attribute__((target("avx512f"))) void NearestStepAvx512(const double* px, const double* py,
                                                          const double* pz, const bool* pact, int n,
                                                          const FaceBound& fb,
                                                          const Eigen::Vector3d& a,
                                                          const Eigen::Vector3d& b,
                                                          const Eigen::Vector3d& c, double* pbest);

// How many points that scanned face j (j < gused) have it within `tie` of their best.
int64_t TieHits(const double* row, int64_t j, const int64_t* gused, const double* gfinal,
                double tie);

// Lanes n..lanes-1 copy point 0 and never scan (so the kernel runs whole vectors).
void PadLanes(int n, int lanes, double* px, double* py, double* pz, double* pdelta, double* pbest,
              bool* pact);

// Whether this machine runs the AVX-512 paths (FacePointsAvx512, NearestStepAvx512).
bool HasAvx512();

}  // namespace iwm::assets::sdf_build
