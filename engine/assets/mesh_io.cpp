#include "assets/mesh_io.h"

#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <algorithm>
#include <array>
#include <assimp/Exporter.hpp>
#include <assimp/Importer.hpp>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <map>

#include "assets/ply_reader.h"
#include "core/atomic_file.h"
#include "core/error.h"

namespace iwm::assets {
namespace {

std::string Extension(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  return ext;
}

void AppendNode(const aiScene* scene, const aiNode* node, const aiMatrix4x4& parent,
                std::vector<std::array<double, 3>>& verts, std::vector<std::array<int, 3>>& faces) {
  const aiMatrix4x4 m = parent * node->mTransformation;
  for (unsigned k = 0; k < node->mNumMeshes; ++k) {
    const aiMesh* mesh = scene->mMeshes[node->mMeshes[k]];
    const int base = static_cast<int>(verts.size());
    for (unsigned v = 0; v < mesh->mNumVertices; ++v) {
      aiVector3D p = m * mesh->mVertices[v];
      verts.push_back({p.x, p.y, p.z});
    }
    for (unsigned f = 0; f < mesh->mNumFaces; ++f) {
      const aiFace& face = mesh->mFaces[f];
      if (face.mNumIndices != 3) continue;  // points and lines are not surfaces
      faces.push_back({base + static_cast<int>(face.mIndices[0]),
                       base + static_cast<int>(face.mIndices[1]),
                       base + static_cast<int>(face.mIndices[2])});
    }
  }
  for (unsigned c = 0; c < node->mNumChildren; ++c)
    AppendNode(scene, node->mChildren[c], m, verts, faces);
}

// A binary STL's triangle count, checked against the file's size before assimp reads it:
// assimp multiplies the count by 50 in 32 bits, so a count of 85899346 in an 88-byte file
// passes its own size check and it then reads gigabytes past the end. A file that does not
// open with "solid" is binary and must be exactly 84 + 50 x count bytes.
void CheckStlCounts(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  IWM_CHECK(f != nullptr, "assets.load_mesh: cannot open ", path);
  unsigned char head[84] = {0};
  const size_t got = std::fread(head, 1, sizeof head, f);
  std::fclose(f);
  const uint64_t size = std::filesystem::file_size(path);
  if (got < sizeof head) return;  // too short for binary: assimp reads it as ASCII or fails
  const uint32_t count = uint32_t(head[80]) | uint32_t(head[81]) << 8 | uint32_t(head[82]) << 16 |
                         uint32_t(head[83]) << 24;
  const uint64_t need = 84 + 50 * uint64_t(count);
  if (need == size) return;
  size_t lead = 0;
  while (lead < 80 && std::isspace(head[lead])) ++lead;
  const bool ascii = std::memcmp(head + lead, "solid", 5) == 0;
  const bool assimp_binary = uint32_t(84 + 50 * count) == uint32_t(size);  // its 32-bit test
  IWM_CHECK(ascii && !assimp_binary, "assets.load_mesh: ", path, ": the binary STL header claims ",
            count, " triangles, which need ", need, " bytes (got ", size,
            " bytes; truncated or corrupt)");
}

// OBJ face indices, checked against the file's vertex count before assimp resolves them,
// and vertex coordinates checked for NaN and infinity, naming the line. OBJ indices are
// 1-based, or negative counting back from the last vertex read so far.
void CheckObjText(const std::string& path) {
  const std::string text = ReadFile(path);
  int64_t vertices = 0, max_index = 0;
  size_t line_no = 0, pos = 0, max_line = 0;
  while (pos < text.size()) {
    size_t end = text.find('\n', pos);
    if (end == std::string::npos) end = text.size();
    ++line_no;
    const char* p = text.c_str() + pos;
    const char* stop = text.c_str() + end;
    while (p < stop && (*p == ' ' || *p == '\t')) ++p;
    if (stop - p >= 2 && p[0] == 'v' && (p[1] == ' ' || p[1] == '\t')) {
      ++vertices;
      const char* q = p + 2;
      for (int c = 0; c < 3; ++c) {
        char* next = nullptr;
        const double x = std::strtod(q, &next);
        if (next == q || next > stop) break;  // fewer numbers: assimp names the defect
        IWM_CHECK(std::isfinite(x), "assets.load_mesh: ", path, ":", line_no, ": vertex ", vertices,
                  " has coordinate ", x, " (expected finite numbers)");
        q = next;
      }
    } else if (stop - p >= 2 && p[0] == 'f' && (p[1] == ' ' || p[1] == '\t')) {
      const char* q = p + 2;
      while (q < stop) {
        while (q < stop && (*q == ' ' || *q == '\t' || *q == '\r')) ++q;
        if (q >= stop) break;
        char* next = nullptr;
        errno = 0;
        const long long idx = std::strtoll(q, &next, 10);
        if (next == q) break;  // not a number: assimp names the defect
        IWM_CHECK(errno != ERANGE && idx != 0 && idx >= -vertices, "assets.load_mesh: ", path, ":",
                  line_no, ": face index ", std::string(q, std::min<size_t>(size_t(next - q), 32)),
                  " is out of range (", vertices, " vertices so far; expected 1..", vertices,
                  " or -", vertices, "..-1)");
        if (idx > max_index) max_index = idx, max_line = line_no;
        q = next;
        while (q < stop && *q != ' ' && *q != '\t') ++q;  // texture and normal indices
      }
    }
    pos = end + 1;
  }
  IWM_CHECK(max_index <= vertices, "assets.load_mesh: ", path, ":", max_line, ": face index ",
            max_index, " is out of range (the file has ", vertices, " vertices; expected 1..",
            vertices, ")");
}

// Coordinates after assimp (every format): NaN or infinity would weld with any vertex.
void CheckFinite(const std::string& path, const std::vector<std::array<double, 3>>& verts,
                 double scale) {
  for (size_t i = 0; i < verts.size(); ++i)
    for (int c = 0; c < 3; ++c)
      IWM_CHECK(std::isfinite(verts[i][c] * scale), "assets.load_mesh: ", path, ": vertex ", i,
                " is (", verts[i][0], ", ", verts[i][1], ", ", verts[i][2], ") x scale ", scale,
                " (expected finite coordinates)");
}

}  // namespace

int WeldExactDuplicates(TriMesh& mesh) {
  std::map<std::array<double, 3>, int> seen;
  std::vector<int> remap(mesh.num_vertices());
  std::vector<std::array<double, 3>> kept;
  for (int i = 0; i < mesh.num_vertices(); ++i) {
    std::array<double, 3> key{mesh.vertices(i, 0), mesh.vertices(i, 1), mesh.vertices(i, 2)};
    for (double& k : key)
      if (k == 0.0) k = 0.0;  // -0 and +0 weld
    auto [it, inserted] = seen.emplace(key, static_cast<int>(kept.size()));
    if (inserted) kept.push_back(key);
    remap[i] = it->second;
  }
  const int removed = mesh.num_vertices() - static_cast<int>(kept.size());
  if (removed == 0) return 0;
  Vertices v(kept.size(), 3);
  for (size_t i = 0; i < kept.size(); ++i) v.row(i) << kept[i][0], kept[i][1], kept[i][2];
  mesh.vertices = std::move(v);
  for (int f = 0; f < mesh.num_faces(); ++f)
    for (int c = 0; c < 3; ++c) mesh.faces(f, c) = remap[mesh.faces(f, c)];
  return removed;
}

TriMesh LoadMesh(const std::string& path, double scale) {
  IWM_CHECK(std::isfinite(scale) && scale > 0, "assets.load_mesh: scale must be > 0 (got ", scale,
            ") for ", path);
  IWM_CHECK(FileExists(path), "assets.load_mesh: file not found: ", path);
  const std::string ext = Extension(path);
  IWM_CHECK(ext == ".obj" || ext == ".stl" || ext == ".ply",
            "assets.load_mesh: unsupported format '", ext, "' for ", path,
            " (expected .obj, .stl or .ply)");
  std::vector<std::array<double, 3>> verts;
  std::vector<std::array<int, 3>> faces;
  if (ext == ".ply") {
    ReadPly(path, &verts, &faces);
  } else {
    if (ext == ".stl") CheckStlCounts(path);
    if (ext == ".obj") CheckObjText(path);
    Assimp::Importer importer;
    importer.SetPropertyInteger(AI_CONFIG_PP_SBP_REMOVE,
                                aiPrimitiveType_POINT | aiPrimitiveType_LINE);
    const aiScene* scene =
        importer.ReadFile(path, aiProcess_Triangulate | aiProcess_DropNormals |
                                    aiProcess_JoinIdenticalVertices | aiProcess_SortByPType);
    IWM_CHECK(scene != nullptr && scene->mRootNode != nullptr, "assets.load_mesh: cannot read ",
              path, ": ", importer.GetErrorString());
    AppendNode(scene, scene->mRootNode, aiMatrix4x4(), verts, faces);
  }
  IWM_CHECK(!faces.empty(), "assets.load_mesh: ", path, " holds no triangles");
  CheckFinite(path, verts, scale);
  TriMesh mesh;
  mesh.name = path;
  mesh.vertices.resize(verts.size(), 3);
  for (size_t i = 0; i < verts.size(); ++i)
    for (int c = 0; c < 3; ++c) mesh.vertices(i, c) = verts[i][c] * scale;
  mesh.faces.resize(faces.size(), 3);
  for (size_t i = 0; i < faces.size(); ++i)
    for (int c = 0; c < 3; ++c) mesh.faces(i, c) = faces[i][c];
  WeldExactDuplicates(mesh);
  return mesh;
}

std::string ObjText(const TriMesh& mesh) {
  std::string out;
  out.reserve(static_cast<size_t>(mesh.num_vertices()) * 40 + mesh.num_faces() * 24 + 64);
  char buf[128];
  std::snprintf(buf, sizeof buf, "# InsertionWM mesh, metres\n# %d vertices, %d faces\n",
                mesh.num_vertices(), mesh.num_faces());
  out += buf;
  for (int i = 0; i < mesh.num_vertices(); ++i) {
    std::snprintf(buf, sizeof buf, "v %.9g %.9g %.9g\n", mesh.vertices(i, 0), mesh.vertices(i, 1),
                  mesh.vertices(i, 2));
    out += buf;
  }
  for (int f = 0; f < mesh.num_faces(); ++f) {
    std::snprintf(buf, sizeof buf, "f %d %d %d\n", mesh.faces(f, 0) + 1, mesh.faces(f, 1) + 1,
                  mesh.faces(f, 2) + 1);
    out += buf;
  }
  return out;
}

void SaveMesh(const TriMesh& mesh, const std::string& path) {
  IWM_CHECK(mesh.num_faces() > 0 && mesh.num_vertices() > 0, "mesh:save: mesh '", mesh.name,
            "' is empty (nothing to write to ", path, ")");
  const std::string ext = Extension(path);
  if (ext == ".obj") {
    WriteFileAtomic(path, ObjText(mesh));
    return;
  }
  IWM_CHECK(ext == ".stl" || ext == ".ply", "mesh:save: unsupported format '", ext, "' for ", path,
            " (expected .obj, .stl or .ply)");
  // assimp needs a root node, one material and arrays allocated with new[] (it frees them).
  aiScene scene;
  scene.mRootNode = new aiNode();
  scene.mMaterials = new aiMaterial* [1] { new aiMaterial() };
  scene.mNumMaterials = 1;
  scene.mMeshes = new aiMesh* [1] { new aiMesh() };
  scene.mNumMeshes = 1;
  scene.mRootNode->mMeshes = new unsigned[1]{0};
  scene.mRootNode->mNumMeshes = 1;
  aiMesh* m = scene.mMeshes[0];
  m->mMaterialIndex = 0;
  m->mPrimitiveTypes = aiPrimitiveType_TRIANGLE;
  m->mNumVertices = static_cast<unsigned>(mesh.num_vertices());
  m->mVertices = new aiVector3D[m->mNumVertices];
  for (int i = 0; i < mesh.num_vertices(); ++i)
    m->mVertices[i] = aiVector3D(static_cast<ai_real>(mesh.vertices(i, 0)),
                                 static_cast<ai_real>(mesh.vertices(i, 1)),
                                 static_cast<ai_real>(mesh.vertices(i, 2)));
  m->mNumFaces = static_cast<unsigned>(mesh.num_faces());
  m->mFaces = new aiFace[m->mNumFaces];
  for (int f = 0; f < mesh.num_faces(); ++f) {
    aiFace& face = m->mFaces[f];
    face.mNumIndices = 3;
    face.mIndices = new unsigned[3];
    for (int c = 0; c < 3; ++c) face.mIndices[c] = static_cast<unsigned>(mesh.faces(f, c));
  }
  const std::string tmp = path + ".tmp.export" + ext;
  MakeDirs(std::filesystem::path(path).parent_path().string());
  Assimp::Exporter exporter;
  const aiReturn r = exporter.Export(&scene, ext == ".stl" ? "stlb" : "plyb", tmp);
  if (r != aiReturn_SUCCESS) {
    std::filesystem::remove(tmp);
    Fail("mesh:save: cannot write ", path, ": ", exporter.GetErrorString());
  }
  WriteFileAtomic(path, ReadFile(tmp));
  std::filesystem::remove(tmp);
}

}  // namespace iwm::assets
