#include "assets/mesh_io.h"

#include <assimp/Exporter.hpp>
#include <assimp/Importer.hpp>
#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>

#include "core/atomic_file.h"
#include "core/error.h"

namespace iwm::assets {
namespace {

std::string Extension(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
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
  for (unsigned c = 0; c < node->mNumChildren; ++c) AppendNode(scene, node->mChildren[c], m, verts, faces);
}

// A PLY header's element counts, checked against the file's size before assimp allocates for
// them (a 169-byte file claiming 1e9 vertices took 3.2 GB): every vertex needs at least 3
// bytes (three 1-byte properties in binary, "0 0 0" is 6 in ASCII) and every face 4.
void CheckPlyCounts(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  IWM_CHECK(f != nullptr, "assets.load_mesh: cannot open ", path);
  std::string head(8192, '\0');
  head.resize(std::fread(head.data(), 1, head.size(), f));
  std::fclose(f);
  const size_t end = head.find("end_header");
  if (head.rfind("ply", 0) != 0 || end == std::string::npos) return;  // assimp names the error
  const auto file_size = static_cast<double>(std::filesystem::file_size(path));
  const double body = file_size - static_cast<double>(end);
  const bool ascii = head.find("format ascii") != std::string::npos;
  double need = 0;
  size_t pos = 0;
  while ((pos = head.find("element ", pos)) != std::string::npos && pos < end) {
    char name[64] = {0};
    double count = 0;
    if (std::sscanf(head.c_str() + pos, "element %63s %lf", name, &count) == 2) {
      IWM_CHECK(std::isfinite(count) && count >= 0, "assets.load_mesh: ", path,
                ": PLY element '", name, "' has count ", count, " (expected >= 0)");
      const double per = std::strcmp(name, "vertex") == 0 ? (ascii ? 6 : 3)
                         : std::strcmp(name, "face") == 0 ? (ascii ? 8 : 4) : 0;
      need += per * count;
    }
    pos += 8;
  }
  IWM_CHECK(need <= body, "assets.load_mesh: ", path, ": the PLY header's element counts need at "
            "least ", static_cast<int64_t>(need), " bytes, the file has ",
            static_cast<int64_t>(body), " after its header (truncated or corrupt)");
}

}  // namespace

int WeldExactDuplicates(TriMesh& mesh) {
  std::map<std::array<double, 3>, int> seen;
  std::vector<int> remap(mesh.num_vertices());
  std::vector<std::array<double, 3>> kept;
  for (int i = 0; i < mesh.num_vertices(); ++i) {
    std::array<double, 3> key{mesh.vertices(i, 0), mesh.vertices(i, 1), mesh.vertices(i, 2)};
    for (double& k : key) if (k == 0.0) k = 0.0;  // -0 and +0 weld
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
            "assets.load_mesh: unsupported format '", ext, "' for ", path, " (expected .obj, .stl or .ply)");
  if (ext == ".ply") CheckPlyCounts(path);
  Assimp::Importer importer;
  importer.SetPropertyInteger(AI_CONFIG_PP_SBP_REMOVE, aiPrimitiveType_POINT | aiPrimitiveType_LINE);
  const aiScene* scene = importer.ReadFile(
      path, aiProcess_Triangulate | aiProcess_DropNormals | aiProcess_JoinIdenticalVertices |
                aiProcess_SortByPType);
  IWM_CHECK(scene != nullptr && scene->mRootNode != nullptr, "assets.load_mesh: cannot read ", path,
            ": ", importer.GetErrorString());
  std::vector<std::array<double, 3>> verts;
  std::vector<std::array<int, 3>> faces;
  AppendNode(scene, scene->mRootNode, aiMatrix4x4(), verts, faces);
  IWM_CHECK(!faces.empty(), "assets.load_mesh: ", path, " holds no triangles");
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
  scene.mMaterials = new aiMaterial*[1]{new aiMaterial()};
  scene.mNumMaterials = 1;
  scene.mMeshes = new aiMesh*[1]{new aiMesh()};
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
