// TriMesh: an indexed triangle mesh in metres (double), the common currency of assets,
// render and sim. Faces are counter-clockwise seen from outside (outward normals).
// Owner: whoever loads or generates it; shared read-only (std::shared_ptr<const TriMesh>)
// once built. Not thread-safe for writing.
#pragma once

#include <Eigen/Core>
#include <string>

namespace iwm::assets {

using Vertices = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;
using Faces = Eigen::Matrix<int, Eigen::Dynamic, 3, Eigen::RowMajor>;

struct TriMesh {
  Vertices vertices;  // n x 3, metres
  Faces faces;        // m x 3, indices into vertices
  std::string name;   // file or generator name, for messages

  int num_vertices() const { return static_cast<int>(vertices.rows()); }
  int num_faces() const { return static_cast<int>(faces.rows()); }
};

}  // namespace iwm::assets
