// Meshes built in tests: a closed box (12 faces, outward) and helpers to break it.
#pragma once

#include "assets/mesh.h"

namespace iwm::assets::testing {

inline TriMesh Box(double sx, double sy, double sz, double ox = 0, double oy = 0, double oz = 0) {
  TriMesh m;
  m.name = "test box";
  m.vertices.resize(8, 3);
  for (int i = 0; i < 8; ++i) {
    m.vertices(i, 0) = ox + ((i & 1) ? sx : 0);
    m.vertices(i, 1) = oy + ((i & 2) ? sy : 0);
    m.vertices(i, 2) = oz + ((i & 4) ? sz : 0);
  }
  const int f[12][3] = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
                        {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
  m.faces.resize(12, 3);
  for (int i = 0; i < 12; ++i)
    for (int k = 0; k < 3; ++k) m.faces(i, k) = f[i][k];
  return m;
}

// Concatenates two meshes (several pieces).
inline TriMesh Join(const TriMesh& a, const TriMesh& b) {
  TriMesh m;
  m.name = a.name + "+" + b.name;
  m.vertices.resize(a.num_vertices() + b.num_vertices(), 3);
  m.vertices << a.vertices, b.vertices;
  m.faces.resize(a.num_faces() + b.num_faces(), 3);
  m.faces << a.faces, (b.faces.array() + a.num_vertices()).matrix();
  return m;
}

}  // namespace iwm::assets::testing
