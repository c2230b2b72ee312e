// Sdf: a sparse signed distance field of a triangle mesh (negative inside), with trilinear
// value and analytic gradient queries, batched. Owner: assets (built once per mesh, shared
// read-only as std::shared_ptr<const Sdf>). All const methods are thread-safe.
// Units: metres; frame: the mesh's own.
//
// Layout. A lattice of spacing h (voxel_m) covers the mesh's box plus a margin. It is cut
// into blocks of 8^3 cells. Blocks that can hold a point within band_m of the surface are
// "fine": they store their 9^3 lattice values (int16, quantised to well under a micrometre).
// Every other block is represented by the coarse lattice at the block corners (float), which
// is exact at those corners and only trilinear between them (far from the surface, where a
// contact force never looks). Beyond the lattice the value grows with the distance to it.
// Values at lattice points are exact signed distances (MeshQuery: exact closest point; sign
// by pseudo-normal, or by generalized winding number near defects).
// Accuracy. Trilinear interpolation is exact where one face is closest to all of a cell, but
// errs by up to ~h/3 across the kinks and bends of the field near edges, and misses faces
// smaller than a cell. Each fine cell is classified at build time: trilinear when its error is
// bounded (corners on one face; faces bent by a small angle; one edge seen from afar; and in
// both bounded cases no face inside the cell that no corner sees and that turns away from all
// they see, as a thin wall or slot does) or measured (at 15 points plus where each of the 12
// nearest faces no corner sees comes closest, against the exact distance to every face that can
// be closest anywhere in the cell) below kCellTolerance = 6 um; otherwise "exact": the cell
// stores a short list of faces (those closest to a 4^3 grid over the cell, or within h/16 of
// closest there, chosen from that conservative candidate set) and a query there returns the
// exact distance to them.
// Sign in exact cells: the closest feature's pseudo-normal when every tied face agrees and none
// touches a defect. Near defects (MeshQuery's suspect faces: open or non-manifold edges, knife
// edges, buried faces, faces crossing or coinciding with others) the cell is a "winding cell":
// it stores the generalized winding number w at a reference point, and a query adds the signed
// crossings of the segment from there with the faces that meet the cell (exact where the mesh
// is closed, overlapping pieces and coincident sheets included; inside where w >= 0.5). On a
// mesh with open boundaries w also varies smoothly, so there every exact cell with a suspect
// corner or face is a winding cell and evaluates w per query (the field keeps the BVH).
// Elsewhere the corner whose exact distance ball holds the point gives the sign.
// Resolution. The voxel is chosen from the gap the field must resolve (the measured clearance
// of an assembly), not from the box: voxel_m = clamp(gap / 2, min_voxel_m, max_voxel_m), i.e.
// 0.2-0.4 mm, grown if the field would exceed max_memory_mb (the exact-cell lists are measured
// on a sample of blocks first, so the field is built once). Finer is not needed for small
// gaps: the classification above bounds the error, not the voxel (a finer voxel moves work
// from exact to trilinear cells). Measured on all 90 AutoMate sockets: docs/assets.md.
// Cache. BuildCached stores the field as safetensors under a key hashing the mesh bytes and
// the settings; a second run loads instead of rebuilding.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "assets/mesh.h"

namespace iwm::assets {

class MeshQuery;

struct SdfOptions {
  double voxel_m = 0;       // lattice spacing; 0 = from gap_m (or the box when gap_m is 0)
  double gap_m = 0;         // smallest gap to resolve (e.g. the assembly's clearance)
  double band_m = 0.002;    // fine blocks cover at least |d| <= band_m
  double margin_m = 0.005;  // lattice extends this far beyond the mesh box
  double min_voxel_m = 0.0002;
  double max_voxel_m = 0.0004;
  double max_memory_mb = 32;  // the voxel grows until the field fits (0 = no limit)
  int threads = 0;            // 0 = the global pool; 1 = build on the calling thread

  double ResolvedVoxel(double longest_side_m) const;
  std::string Key() const;  // settings part of the cache key
};

class Sdf {
 public:
  static std::shared_ptr<const Sdf> Build(const TriMesh& mesh, const SdfOptions& options = {});
  // Loads from cache_dir when a file for (mesh, options) exists and is valid; otherwise builds
  // and writes it (atomically). An empty cache_dir builds without caching.
  static std::shared_ptr<const Sdf> BuildCached(const TriMesh& mesh, const SdfOptions& options,
                                                const std::string& cache_dir,
                                                bool* loaded = nullptr);
  static std::shared_ptr<const Sdf> Load(const std::string& path);
  void Save(const std::string& path) const;
  // Hex key of (mesh, options): FNV-1a 64 of the vertex and face bytes and the settings.
  static std::string CacheKey(const TriMesh& mesh, const SdfOptions& options);

  // Batched query: points n x 3 (row-major xyz), values n, gradients n x 3 (may be null).
  // AVX-512 builds run eight points at a time across SIMD lanes, the portable build a scalar
  // loop; both are bit-identical to Value / ValueAndGradient point by point (a NaN coordinate
  // gives NaN). One thread.
  void Query(const double* points, int64_t n, double* values, double* gradients) const;
  // The same split over the global thread pool (threads: 0 = all of it, else at most that
  // many) in static blocks of at least 4096 points; identical results. Inside a running
  // ParallelFor (a simulator stepping environments in parallel) it runs on the calling thread.
  void QueryParallel(const double* points, int64_t n, double* values, double* gradients,
                     int threads = 0) const;
  double Value(const Eigen::Vector3d& p) const;
  // How many of the points fall in exact cells (a diagnostic for the query cost).
  int64_t CountExact(const double* points, int64_t n) const;
  double ValueAndGradient(const Eigen::Vector3d& p, Eigen::Vector3d* grad) const;

  double voxel() const { return h_; }
  double band() const { return band_; }
  const Eigen::Vector3d& origin() const { return origin_; }
  Eigen::Vector3d extent() const;  // lattice size in metres
  int num_blocks() const { return nb_[0] * nb_[1] * nb_[2]; }
  int num_fine_blocks() const { return num_fine_; }
  int num_exact_cells() const { return static_cast<int>(xoff_.size()) - 1; }
  size_t MemoryBytes() const;
  double build_seconds() const { return build_s_; }
  const std::string& name() const { return name_; }

  static constexpr int kBlock = 8;  // cells per block edge
  static constexpr int kBlockPts = kBlock + 1;
  static constexpr int kBlockVals = kBlockPts * kBlockPts * kBlockPts;

 private:
  Sdf() = default;
  double Sample(double x, double y, double z, double* g) const;
  const void* BlockEntry(const double* p) const;  // &block_[block of p] (clamped), for prefetch
  // Lattice cell along an axis of n cells of coordinate u (in voxels), clamped; NaN gives 0.
  static int ClampCell(double u, int n) {
    return u > 0 ? (u < n - 1 ? static_cast<int>(u) : n - 1) : 0;
  }
  int ExactRank(int fb, int cell) const;  // the cell's index among the field's exact cells
  double Exact(const double* x, int fb, int cell, const double* corner, const double* frac,
               double trilinear, double* g) const;

  std::string name_;
  Eigen::Vector3d origin_ = Eigen::Vector3d::Zero();
  double h_ = 0, inv_h_ = 0, band_ = 0, scale_ = 0;  // scale_: metres per int16 step
  int nb_[3] = {0, 0, 0};                            // blocks per axis
  int num_fine_ = 0;
  double build_s_ = 0;
  std::vector<int32_t> block_;       // nb0*nb1*nb2: fine block index or -1
  std::vector<float> coarse_;        // (nb0+1)(nb1+1)(nb2+1) corner values
  std::vector<int16_t> fine_;        // num_fine * kBlockVals
  std::vector<int32_t> list_begin_;  // num_fine + 1: ranges into list_
  std::vector<int32_t> xbase_;       // num_fine: index of the block's first exact cell
  std::vector<uint32_t> xoff_;       // exact cells + 1: ranges into xidx_
  std::vector<uint16_t> xidx_;  // per exact cell: candidate faces (index into its block's list_)
  std::vector<int32_t> list_;   // per fine block: the faces its exact cells name
  std::vector<double> tri_;     // kTriStride per face: a, b, c, 7 pseudo-normals
  static constexpr int kTriStride = 30;
  std::vector<uint8_t> trusted_;  // per face: MeshQuery::SuspectBits (0: the normal gives the sign)
  std::vector<uint64_t> exact_;   // num_fine * 8 words: cell needs the exact path
  std::vector<int32_t> wcell_;    // winding cells (sorted exact-cell ranks): sign by winding number
  std::vector<uint8_t> wref_;     // per winding cell: its reference point
  std::vector<float> wval_;       // per winding cell: winding number at the reference
  // Meshes with open boundaries only: w varies smoothly off the surface, so winding cells
  // evaluate it per query (hierarchically, a few microseconds) from this BVH.
  std::shared_ptr<const MeshQuery> open_winding_;
};

}  // namespace iwm::assets
