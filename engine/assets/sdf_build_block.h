// BlockBuilder, the work of Sdf::Build on one fine block (sdf_build.h): its lattice values, the
// class of each cell (trilinear or exact) and the face lists of its exact cells. Internal to
// the assets layer; sdf_build_sample.cpp has the steps before classification (SampleLattice,
// ReadCorners, SearchCells), sdf_build_block.cpp the rest.
// Owner: BuildFineBlock, one builder per block. Safe on different blocks on different threads
// (per-thread scratch). Units: metres.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <utility>
#include <vector>

#include "assets/mesh_query.h"
#include "assets/sdf_build.h"
#include "assets/sdf_build_lanes.h"

namespace iwm::assets::sdf_build {

constexpr int kBlock = Sdf::kBlock, kBlockPts = Sdf::kBlockPts, kBlockVals = Sdf::kBlockVals;
// A cell whose trilinear interpolant errs by more than this (bounded analytically, or measured
// at 7 points against the exact distance) takes the exact path. 6 um keeps the measured maximum
// over dense random samples of all 90 AutoMate sockets under 0.02 mm (docs/assets.md).
constexpr double kCellTolerance = 6e-6;
// A face within a cell that no corner sees, at more than this angle to all the faces they see,
// makes the cell exact (cos 20 degrees).
constexpr double kCosSeen = 0.9397;
// Open meshes: a lattice point takes the side of the last evaluated winding number when the
// bound on how far w moved since leaves it farther than this from 0.5 (more than the
// hierarchical evaluation's error).
constexpr double kWindingMargin = 0.2;

// The winding numbers of pts, MeshQuery::kPacket per walk.
void WindingNumbersOf(const MeshQuery& q, const std::vector<Eigen::Vector3d>& pts,
                      std::vector<double>* w);

// Value v of corner k (bit 2: x, bit 1: y, bit 0: z) times its trilinear weight at fractional
// position fr (multiplied in this order).
inline double Weighted(double v, int k, const double* fr) {
  return v * ((k >> 2) ? fr[0] : 1 - fr[0]) * (((k >> 1) & 1) ? fr[1] : 1 - fr[1]) *
         ((k & 1) ? fr[2] : 1 - fr[2]);
}

// The work on one block; its members are the block's samples and the current cell.
class BlockBuilder {
 public:
  BlockBuilder(const PreparedMesh& pm, const Lattice& lat, int block, double scale, double band,
               BlockOut out)
      : pm_(pm),
        q_(*pm.query),
        lat_(lat),
        scale_(scale),
        inv_scale_(1.0 / scale),
        band_(band),
        out_(out),
        h_(lat.h),
        cell_r_(0.5 * std::sqrt(3.0) * lat.h),
        balanced_(q_.balanced()) {
    bi_ = block / (lat.nb[1] * lat.nb[2]);
    bj_ = (block / lat.nb[2]) % lat.nb[1];
    bk_ = block % lat.nb[2];
  }

  void Run() {
    SampleLattice();
    // Per-thread marks (generation counters never repeat, so no reset is needed between cells,
    // blocks or builds): a face already in the cell's list; its index in the block's table.
    if (stamp_.size() < static_cast<size_t>(q_.num_faces())) {
      stamp_.assign(q_.num_faces(), 0);
      table_pos_.assign(q_.num_faces(), {0, 0});
      bound_pos_.assign(q_.num_faces(), {0, 0});
    }
    block_gen_ = ++generation_;
    SearchCells();
    for (int a = 0; a < kBlock; ++a)
      for (int c = 0; c < kBlock; ++c)
        for (int e = 0; e < kBlock; ++e) {
          SetCell(a, c, e);
          if (!Classify()) continue;
          const int cell = cell_;
          out_.exact_bits[cell >> 6] |= uint64_t{1} << (cell & 63);
          ListFaces();
          WindingCell();
          StoreList();
        }
    FinishWinding();
  }

 private:
  void SampleLattice();
  Eigen::Vector3d LatticePoint(int a, int c, int e) const {
    return lat_.origin + h_ * Eigen::Vector3d(bi_ * kBlock + a, bj_ * kBlock + c, bk_ * kBlock + e);
  }
  void SetCell(int a, int c, int e);
  // The current cell's corners as Classify reads them.
  struct Corners {
    bool mixed = false, feature_seen = false, same_feature = false, defect = false,
         any_suspect = false;
    double dmin = 1e300, cos_min = 1;
  };
  Corners ReadCorners() const;
  Corners corners_[kBlock * kBlock * kBlock];  // per cell (cell order), read once by SearchCells
  // Whether Classify searches the faces near the cell (not settled by its corners alone), and
  // the squared bound on the distance from its centre to the surface.
  bool Searched(const Corners& k) const {
    return (k.mixed || k.defect) && !(k.dmin - cell_r_ > band_);
  }
  double CentreBound2(const Corners& k) const {
    return std::pow(k.dmin + cell_r_, 2) * (1 + 1e-9) + 1e-30;
  }
  void SearchCells();
  bool Classify();
  double Nearest(const Eigen::Vector3d& x) const;
  static constexpr int kMaxLanes = 16;
  void NearestLanes(const double* px, const double* py, const double* pz, const double* pdelta,
                    bool* pact, int n, double* pbest);
  bool Intruder();
  // Points where MeasuredOff and UnseenFacesOff measure the interpolation error: the trilinear
  // value and, for NearestLanes, the point, its distance from the centre, best and activity.
  struct Probes {
    static constexpr int kLanes = 16;
    double x[kLanes], y[kLanes], z[kLanes], delta[kLanes], best[kLanes], v[kLanes];
    bool act[kLanes];
  };
  void SetProbe(int m, const double* fr, Probes* pr) const;
  bool ProbesOff(int n, int lanes, Probes* pr);
  bool MeasuredOff();
  bool UnseenFacesOff();
  void ListFaces();
  void WindingCell();
  void FinishWinding();
  void StoreList();
  void Add(int f) {
    if (stamp_[f] != stamp_id_) {
      stamp_[f] = stamp_id_;
      sel_.push_back(f);
    }
  }
  // The face's bound (FaceBound), made once per block.
  const FaceBound& BoundOf(int f) {
    std::pair<uint64_t, int>& at = bound_pos_[f];
    if (at.first != block_gen_) {
      at = {block_gen_, static_cast<int>(bounds_.size())};
      bounds_.push_back(MakeFaceBound(MakeTriangleEdges(pm_.a[f], pm_.b[f], pm_.c[f])));
    }
    return bounds_[at.second];
  }
  void Dist2(int f, const double* xs, const double* ys, const double* zs, int n,
             double* out) const {
    TriangleDist2Lanes(xs, ys, zs, n, pm_.a[f], pm_.b[f], pm_.c[f], out);
  }
  double DistTo(int f, const Eigen::Vector3d& x) const {
    int feature;
    return (ClosestOnTriangle(x, pm_.a[f], pm_.b[f], pm_.c[f], &feature) - x).norm();
  }

  const PreparedMesh& pm_;
  const MeshQuery& q_;
  const Lattice& lat_;
  const double scale_, inv_scale_, band_;
  const BlockOut out_;
  const double h_, cell_r_;
  const bool balanced_;
  int bi_ = 0, bj_ = 0, bk_ = 0;
  uint64_t block_gen_ = 0;
  // The block's lattice points: the quantised value in metres, the closest face and feature,
  // whether the sign came from the winding number.
  double dv_[kBlockVals];
  int face_at_[kBlockVals];
  MeshQuery::Closest closest_[kBlockVals];
  double w_at_[kBlockVals];  // closed meshes: the winding number where the sign needs it
  unsigned char interior_[kBlockVals], feature_at_[kBlockVals], suspect_at_[kBlockVals];
  // The current cell: its corners' lattice indices, centre, nearest corner distance, whether a
  // corner's sign came from the winding number, the candidate faces by distance to the centre.
  int at_[8], cell_ = 0;
  Eigen::Vector3d centre_;
  double dmin_ = 0;
  bool defect_ = false;
  std::vector<int> sel_;
  std::vector<std::pair<double, int>> ranked_;
  std::vector<double> dd_;
  uint64_t stamp_id_ = 0;
  static thread_local std::vector<uint64_t> stamp_;
  // Winding numbers evaluated in batches: the points, where the results go, the results.
  static thread_local std::vector<Eigen::Vector3d> wpts_, cell_wpts_;
  static thread_local std::vector<int> wslot_, cell_wslot_;
  static thread_local std::vector<double> wres_;
  // Per cell of the block (cell order) that Classify searches: the faces within the search
  // radius of its centre with their squared distances (SearchCells).
  static thread_local std::vector<std::pair<double, int>> near_[kBlock * kBlock * kBlock];
  static thread_local std::vector<std::pair<uint64_t, int>> table_pos_;
  static thread_local std::vector<std::pair<uint64_t, int>> bound_pos_;  // a face's slot in bounds_
  std::vector<FaceBound> bounds_;
  static thread_local uint64_t generation_;
};

}  // namespace iwm::assets::sdf_build
