// The steps of Sdf::Build (sdf.cpp), internal to the assets layer: the mesh prepared once, the
// lattice layout, and the per-block work (sdf_build_block.cpp) that fills a fine block's
// values, classifies its cells and lists the faces of its exact cells.
// Owner: Sdf::Build. Each step is a pure function of its inputs; BuildFineBlock (BlockBuilder,
// sdf_build_block.h) is safe to run for different blocks on different threads (it uses
// per-thread scratch marks).
// Units: metres, the mesh's frame.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <vector>

#include "assets/mesh.h"
#include "assets/mesh_query.h"
#include "assets/sdf.h"

namespace iwm::assets::sdf_build {

// The mesh as the build reads it: its query structure and each face's corners.
struct PreparedMesh {
  const TriMesh* mesh = nullptr;
  std::shared_ptr<const MeshQuery> query;
  std::vector<Eigen::Vector3d> a, b, c;  // per face
};
PreparedMesh PrepareMesh(const TriMesh& mesh);

// Where the lattice lies: blocks of Sdf::kBlock cells of size h.
struct Lattice {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  int nb[3] = {0, 0, 0};  // blocks per axis
  double h = 0;
  double block_size() const { return Sdf::kBlock * h; }
  double half_diag() const;  // of a block
  size_t num_blocks() const { return static_cast<size_t>(nb[0]) * nb[1] * nb[2]; }
};

// One fine block's exact-cell lists: the table of faces its exact cells name, and per exact
// cell (in cell order) its list as indices into that table; its winding cells.
struct BlockLists {
  std::vector<int32_t> table;
  std::vector<uint32_t> cell_len;
  std::vector<uint16_t> idx;
  std::vector<int32_t> wcell;  // winding cells: rank among the block's exact cells
  std::vector<uint8_t> wref;   // reference point (sdf_internal::WindingRef)
  std::vector<float> wval;     // winding number there
  double Bytes() const {       // as stored in the field
    return table.size() * 4.0 + cell_len.size() * 4.0 + idx.size() * 2.0 + wcell.size() * 9.0;
  }
};

// Where BuildFineBlock writes: the block's Sdf::kBlockVals quantised values, its 8 words of
// exact-cell bits and its lists.
struct BlockOut {
  int16_t* values;
  uint64_t* exact_bits;
  BlockLists* lists;
};

// Fills fine block `block` (index into the lattice's blocks): exact signed distances at its
// 9^3 lattice points (quantised by `scale` metres per step), then each cell's class (trilinear
// or exact, within `band` of the surface) and the face lists of its exact cells.
void BuildFineBlock(const PreparedMesh& pm, const Lattice& lat, int block, double scale,
                    double band, BlockOut out);

}  // namespace iwm::assets::sdf_build
