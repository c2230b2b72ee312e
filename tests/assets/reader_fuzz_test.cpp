// Fuzz-style tests of the asset readers (issue 18): OBJ, STL (binary and ASCII), PLY (binary
// and ASCII), the one-link URDF of an AutoMate part and the YAML asset info, fed truncated,
// bit-flipped and oversized-count variants of a valid file (tests/fuzz_variants.h). Each must
// load or throw iwm::Error, never crash or throw anything else.
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>

#include "../fuzz_variants.h"
#include "assets/automate.h"
#include "assets/mesh_io.h"
#include "assets/yaml_lite.h"
#include "core/atomic_file.h"
#include "test_meshes.h"

namespace iwm::assets {
namespace {

std::string Dir() {
  const std::string d = std::string(IWM_TEST_TMP) + "/assets_reader_fuzz";
  std::filesystem::create_directories(d);
  return d;
}

// A loader that writes the bytes to a file named `name` and loads it as a mesh.
fuzz::Loader MeshLoader(const std::string& name) {
  const std::string path = Dir() + "/" + name;
  return [path](const std::string& bytes) {
    WriteFileAtomic(path, bytes);
    LoadMesh(path);
  };
}

std::string Saved(const std::string& name) {
  const std::string path = Dir() + "/valid_" + name;
  SaveMesh(testing::Box(0.02, 0.03, 0.04, 0.001, 0.002, 0.003), path);
  return ReadFile(path);
}

std::string Replace(std::string s, const std::string& from, const std::string& to) {
  const size_t at = s.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) s.replace(at, from.size(), to);
  return s;
}

TEST(ReaderFuzz, Obj) {
  const auto load = MeshLoader("fuzz.obj");
  const std::string valid = Saved("box.obj");
  fuzz::Run(load, valid, 300, 3);
  fuzz::ExpectNamedError(load, valid + "f 1 2 4294967297\n",
                         "face index 4294967297 is out of range", "index past 32 bits");
  fuzz::ExpectNamedError(load, valid + "f 1 2 -9223372036854775808\n", "is out of range",
                         "most negative index");
  fuzz::ExpectNamedError(load, valid + "v 1e999 0 0\n", "has coordinate inf",
                         "coordinate past double");
  std::string many = valid + "f";
  for (int i = 0; i < 20000; ++i) many.append(" ").append(std::to_string(1 + i % 8));
  fuzz::Outcome o;
  fuzz::Expect(load, many + "\n", "a face of 20000 corners", &o);
}

TEST(ReaderFuzz, StlBinary) {
  const auto load = MeshLoader("fuzz.stl");
  const std::string valid = Saved("box.stl");
  fuzz::Run(load, valid, 300, 4);
  for (uint32_t count : {0xFFFFFFFFu, 85899346u, 13u, 11u, 0x80000000u}) {
    std::string b = valid;
    std::memcpy(&b[80], &count, 4);
    fuzz::ExpectNamedError(load, b, "the binary STL header claims " + std::to_string(count),
                           "count " + std::to_string(count));
  }
}

TEST(ReaderFuzz, StlAscii) {
  const auto load = MeshLoader("fuzz_ascii.stl");
  std::string valid = "solid box\n";
  const TriMesh box = testing::Box(0.02, 0.03, 0.04);
  for (int f = 0; f < box.num_faces(); ++f) {
    valid += " facet normal 0 0 0\n  outer loop\n";
    for (int c = 0; c < 3; ++c) {
      const int v = box.faces(f, c);
      valid += "   vertex " + std::to_string(box.vertices(v, 0)) + " " +
               std::to_string(box.vertices(v, 1)) + " " + std::to_string(box.vertices(v, 2)) + "\n";
    }
    valid += "  endloop\n endfacet\n";
  }
  valid += "endsolid box\n";
  fuzz::Run(load, valid, 300, 5);
}

TEST(ReaderFuzz, PlyBinary) {
  const auto load = MeshLoader("fuzz.ply");
  const std::string valid = Saved("box.ply");
  fuzz::Run(load, valid, 300, 6);
  ASSERT_NE(valid.find("element vertex 8"), std::string::npos) << valid.substr(0, 300);
  fuzz::ExpectNamedError(load, Replace(valid, "element vertex 8", "element vertex 4294967295"),
                         "has count '4294967295' (expected an integer", "vertex count 2^32-1");
  fuzz::ExpectNamedError(load, Replace(valid, "element vertex 8", "element vertex 1000000000"),
                         "element counts need at least 12000000012 bytes", "vertex count 1e9");
  fuzz::ExpectNamedError(load, Replace(valid, "element face 12", "element face 4000000000"),
                         "has count '4000000000'", "face count 4e9");
  fuzz::Outcome o;  // one vertex more than written: the faces' bytes read as one
  fuzz::Expect(load, Replace(valid, "element vertex 8", "element vertex 9"), "vertex count 9", &o);
}

TEST(ReaderFuzz, PlyAscii) {
  const auto load = MeshLoader("fuzz_ascii.ply");
  const TriMesh box = testing::Box(0.02, 0.03, 0.04);
  std::string valid =
      "ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\n"
      "property float z\nelement face 12\nproperty list uchar int vertex_indices\nend_header\n";
  for (int v = 0; v < 8; ++v)
    valid += std::to_string(box.vertices(v, 0)) + " " + std::to_string(box.vertices(v, 1)) + " " +
             std::to_string(box.vertices(v, 2)) + "\n";
  for (int f = 0; f < 12; ++f)
    valid += "3 " + std::to_string(box.faces(f, 0)) + " " + std::to_string(box.faces(f, 1)) + " " +
             std::to_string(box.faces(f, 2)) + "\n";
  fuzz::Run(load, valid, 300, 7);
  fuzz::ExpectNamedError(load, Replace(valid, "element vertex 8", "element vertex 1e18"),
                         "has count '1e18' (expected an integer", "vertex count 1e18");
  fuzz::ExpectNamedError(load, Replace(valid, "element vertex 8", "element vertex 90000"),
                         "element counts need at least 540024 bytes", "vertex count 90000");
  fuzz::ExpectNamedError(load, Replace(valid, "3 0 2 1", "3 0 2 100000"), "",
                         "an index past the vertices");
}

// A one-assembly AutoMate folder whose plug is named by a URDF (as the shared set's are).
std::string Automate() {
  const std::string dir = Dir() + "/automate";
  std::filesystem::create_directories(dir + "/mesh/00001");
  std::filesystem::create_directories(dir + "/urdf");
  SaveMesh(testing::Box(0.01, 0.01, 0.03), dir + "/mesh/00001/asset_plug.obj");
  SaveMesh(testing::Box(0.04, 0.04, 0.02), dir + "/mesh/00001/asset_socket.obj");
  WriteFileAtomic(dir + "/plug_grasps.json", R"({"asset_00001": [0, 0, 0.02, 1, 0, 0, 0]})");
  WriteFileAtomic(dir + "/disassembly_dist.json", R"({"asset_00001": 0.02})");
  return dir;
}

const char* kPlugUrdf = R"(<?xml version="1.0"?>
<robot name="00001_plug">
  <link name="00001_plug">
    <visual>
      <geometry>
        <mesh filename="../mesh/00001/asset_plug.obj" scale="1 1 1"/>
      </geometry>
    </visual>
    <collision>
      <geometry>
        <mesh filename="../mesh/00001/asset_plug.obj" scale="1 1 1"/>
      </geometry>
      <sdf resolution="256"/>
    </collision>
  </link>
</robot>
)";

TEST(ReaderFuzz, AutomateUrdf) {
  const std::string dir = Automate();
  AutomateOptions opt;
  opt.measure = false;
  opt.progress = false;
  const fuzz::Loader load = [&](const std::string& bytes) {
    WriteFileAtomic(dir + "/urdf/00001_plug.urdf", bytes);
    LoadAutomate(dir, opt);
  };
  fuzz::Run(load, kPlugUrdf, 200, 8);
  for (const char* scale : {"nan 1 1", "1 inf 1", "0 1 1", "1e300 1e300 1e300", "1 1"}) {
    fuzz::ExpectNamedError(
        load,
        Replace(Replace(kPlugUrdf, "scale=\"1 1 1\"", std::string("scale=\"") + scale + "\""),
                "scale=\"1 1 1\"", std::string("scale=\"") + scale + "\""),
        "", std::string("scale ") + scale);
  }
}

TEST(ReaderFuzz, YamlAssetInfo) {
  const fuzz::Loader load = [](const std::string& bytes) { ParseYamlLite(bytes, "fuzz.yaml"); };
  const std::string valid =
      "# asset info\nasset_00470:\n  00470_plug:\n    urdf_path: '00470_plug'\n"
      "    density: 8000.0\n    friction: 0.5  # trailing\n  00470_socket:\n"
      "    urdf_path: \"00470_socket\"\n    density: .inf\n    friction: -.5e-1\n\n"
      "asset_00499:\n  00499_plug:\n    density: ~\n    note: 'a: b # c'\n";
  fuzz::Run(load, valid, 400, 9);
  // Oversized: 2000 nested levels, a 1 MB line, 100000 keys.
  std::string deep;
  for (int i = 0; i < 2000; ++i)
    deep += std::string(size_t(i), ' ') + "k" + std::to_string(i) + ":\n";
  fuzz::Outcome o;
  fuzz::Expect(load, deep, "deep nesting", &o);
  std::string line(1 << 20, 'x');
  line.replace(0, 3, "a: ");
  fuzz::Expect(load, line, "a 1 MB scalar", &o);
  std::string wide;
  for (int i = 0; i < 100000; ++i)
    wide.append("k").append(std::to_string(i)).append(": ").append(std::to_string(i)).append("\n");
  fuzz::Expect(load, wide, "100000 keys", &o);
  EXPECT_EQ(o.loaded + o.errors, 3);
}

}  // namespace
}  // namespace iwm::assets
