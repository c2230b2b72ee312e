// PLY reader (ASCII, binary little- and big-endian) for LoadMesh. Our own rather than assimp's:
// assimp's loops forever on some truncated files and aborts on others (issue 18's fuzz test),
// so every count, size and index is checked here before use, against the file's size.
// Reads the "vertex" element's x, y, z and the "face" element's vertex_indices (or
// vertex_index) list; other elements and properties are skipped; polygons become fans of
// triangles, faces of fewer than 3 corners are dropped. Errors are iwm::Error
// "assets.load_mesh: <path>: ...". Owner: assets (mesh_io.cpp). Free function, thread-safe.
#pragma once

#include <array>
#include <string>
#include <vector>

namespace iwm::assets {

void ReadPly(const std::string& path, std::vector<std::array<double, 3>>* vertices,
             std::vector<std::array<int, 3>>* faces);

}  // namespace iwm::assets
