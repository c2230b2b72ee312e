// Mesh files: load and save OBJ, STL and PLY; assimp reads OBJ and STL and writes STL and PLY
// (the only place assimp is used), ply_reader.h reads PLY.
// Owner: assets. Free functions, thread-safe (each call has its own importer).
// Units: files are read as metres and multiplied by `scale` (URDF meshes in mm use 0.001).
// Loading triangulates, drops normals and welds vertices that share a position exactly
// (STL stores three copies of every corner; native-stack.md section 6), so the result is an
// indexed mesh ready for validation. Loading does not validate: call ValidateMesh.
// Saving picks the format from the extension: .obj (written by us, "%.9g" coordinates, no
// material file, byte-identical on every machine), .stl (binary), .ply (binary).
#pragma once

#include <string>

#include "assets/mesh.h"

namespace iwm::assets {

// Throws iwm::Error naming the file when it is missing, unreadable, of an unknown format or
// holds no triangles.
TriMesh LoadMesh(const std::string& path, double scale = 1.0);

// Writes atomically. Throws on an unknown extension or an empty mesh.
void SaveMesh(const TriMesh& mesh, const std::string& path);

// The OBJ text SaveMesh writes for .obj (exposed for hashing and tests).
std::string ObjText(const TriMesh& mesh);

// Welds vertices with bit-identical positions (keeps first occurrence order). Returns the
// number of vertices removed.
int WeldExactDuplicates(TriMesh& mesh);

}  // namespace iwm::assets
