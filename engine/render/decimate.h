// Mesh simplification for rendering: vertex clustering on a uniform grid (Rossignac and
// Borrel's method). Vertices falling in the same cell merge into their mean; triangles
// that collapse or repeat are removed. Robust on any input (open, non-manifold, unwelded,
// degenerate), deterministic, O(n log n). The grid cell is searched (bisection on its size)
// so that the output has at most max_triangles faces and as many as the budget allows.
// It is meant for depth images at 96x96, where features smaller than a cell do not show;
// it does not preserve watertightness, so never feed its output to physics or SDFs.
// Owner: render engineer. Threading: pure functions.
#pragma once

#include "assets/mesh.h"

namespace iwm::render {

// One clustering pass with a grid of cell size cell_m (> 0), anchored at the mesh's
// bounding-box minimum.
assets::TriMesh ClusterVertices(const assets::TriMesh& mesh, double cell_m);

// A mesh with at most max_triangles faces (>= 4); the input itself if it is already small
// enough. The name gets a "(decimated N->M)" suffix.
assets::TriMesh Decimate(const assets::TriMesh& mesh, int max_triangles);

// Exact vertex welding (identical coordinates merge) and removal of degenerate faces.
assets::TriMesh Weld(const assets::TriMesh& mesh);

}  // namespace iwm::render
