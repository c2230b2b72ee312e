// Fuzz-style tests of the sim readers (issue 18): demonstration files and the robot URDF, fed
// truncated, bit-flipped and oversized variants of a valid file (tests/fuzz_variants.h). Each
// must load or throw iwm::Error, never crash or throw anything else.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "../fuzz_variants.h"
#include "core/atomic_file.h"
#include "core/safetensors.h"
#include "sim/demos.h"
#include "sim/robot_spec.h"

namespace iwm::sim {
namespace {

std::string Tmp(const std::string& name) {
  std::filesystem::create_directories(IWM_TEST_TMP);
  return std::string(IWM_TEST_TMP) + "/sim_reader_fuzz_" + name;
}

// A demonstration file as SaveDemos writes it: F64 N x T x 3 plus metadata.
std::string DemoFile(std::vector<int64_t> shape) {
  std::vector<double> v(size_t(NumElements(shape)));
  for (size_t i = 0; i < v.size(); ++i) v[i] = 0.001 * double(i % 17);
  return EncodeSafetensors({{"fingertip_pos", {DType::kF64, std::move(shape), v.data()}}},
                           {{"assembly_id", "00001"}, {"attempts", "3"}});
}

TEST(ReaderFuzz, Demos) {
  const std::string path = Tmp("demos.safetensors");
  const fuzz::Loader load = [&](const std::string& bytes) {
    WriteFileAtomic(path, bytes);
    auto back = LoadDemos(path);
    for (const auto& p : back->paths) EXPECT_TRUE(p.allFinite());
  };
  fuzz::Run(load, DemoFile({2, 6, 3}), 300, 10);
  // Oversized and out-of-range shapes (valid safetensors files, wrong demo files).
  fuzz::ExpectNamedError(load, DemoFile({int64_t(1) << 40, 0, 3}), "fingertip_pos has shape",
                         "2^40 paths of 0 points");
  fuzz::ExpectNamedError(load, DemoFile({0, 4, 3}), "empty demonstrations", "no paths");
  fuzz::ExpectNamedError(load, DemoFile({2, 4, 2}), "must be F64 N x T x 3", "2 columns");
  fuzz::ExpectNamedError(load, DemoFile({2, 1, 3}), "empty demonstrations", "1 point per path");
}

TEST(ReaderFuzz, RobotUrdf) {
  const std::string valid =
      ReadFile(std::string(IWM_SOURCE_DIR) + "/models/franka_panda/panda.urdf");
  const fuzz::Loader load = [](const std::string& xml) { ParseUrdf(xml, "fuzz.urdf"); };
  fuzz::Run(load, valid, 250, 11);
  // Oversized values: masses, inertias and limits past double, NaN, a huge joint count.
  for (const char* bad : {"1e999", "nan", "-1", "inf"}) {
    std::string x = valid;
    const size_t at = x.find("<mass value=\"");
    ASSERT_NE(at, std::string::npos);
    const size_t q = x.find('"', at + 13);
    x.replace(at + 13, q - at - 13, bad);
    fuzz::ExpectNamedError(load, x, "fuzz.urdf", std::string("mass ") + bad);
  }
  std::string chain = "<robot name=\"r\"><link name=\"l0\"/>";
  for (int i = 1; i <= 5000; ++i)
    chain += "<link name=\"l" + std::to_string(i) + "\"/><joint name=\"j" + std::to_string(i) +
             "\" type=\"fixed\"><parent link=\"l" + std::to_string(i - 1) + "\"/><child link=\"l" +
             std::to_string(i) + "\"/></joint>";
  chain += "</robot>";
  fuzz::ExpectNamedError(load, chain, "fuzz.urdf: 5001 links (expected at most 1024)",
                         "a chain of 5000 links");
}

}  // namespace
}  // namespace iwm::sim
