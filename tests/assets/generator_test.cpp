// Procedural generator: every family builds clean meshes; same seed, same bytes; the
// measured clearance and disassembly distance of a round peg equal the analytic values.
#include "assets/generator.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <map>

#include "assets/assembly_io.h"
#include "assets/mesh_props.h"
#include "core/atomic_file.h"
#include "core/log.h"
#include "core/thread_pool.h"

namespace iwm::assets {
namespace {

namespace fs = std::filesystem;

std::string Tmp(const std::string& name) {
  const std::string d = std::string(IWM_TEST_TMP) + "/" + name;
  fs::remove_all(d);
  return d;
}

TEST(Generator, EveryFamilyIsCleanAndMeasuresItsClearance) {
  GeneratorOptions o;
  o.seed = 17;
  o.count = 28;  // every family twice
  const std::vector<Assembly> set = Generate(o, "");
  std::map<std::string, int> seen;
  for (const Assembly& a : set) {
    ++seen[a.family];
    EXPECT_TRUE(a.plug_report.clean() && a.socket_report.clean()) << a.id << " " << a.family;
    Assembly m = a;
    Measure(m);
    EXPECT_NEAR(m.clearance_m, a.params["clearance_m"].get<double>(), 1e-6)
        << a.id << " " << a.family;
    EXPECT_NEAR(m.geometric_disassembly_m, a.params["pocket_depth_m"].get<double>(), 1e-9) << a.id;
    const Aabb pb = BoundingBox(*a.plug), sb = BoundingBox(*a.socket);
    EXPECT_GE(pb.size().head<2>().maxCoeff(), 0.008 - 1e-9) << a.id;
    EXPECT_LE(pb.size().head<2>().maxCoeff(), 0.045) << a.id;
    EXPECT_GE(pb.size().z(), 0.015 - 1e-9);
    EXPECT_LE(pb.size().z(), 0.050 + 1e-9);
    EXPECT_NEAR(sb.lo.z(), 0.0, 1e-12);
    EXPECT_GT(ComputeMassProperties(*a.plug, 8000).mass, 0);
  }
  EXPECT_EQ(seen.size(), GeneratorFamilies().size());
  EXPECT_GE(GeneratorFamilies().size(), 12u);
}

TEST(Generator, RoundPegAnalyticClearanceAndDisassembly) {
  ShapeParams p;
  p.family = "round";
  p.size_m = 0.016;
  p.clearance_m = 0.00025;
  p.pocket_depth_m = 0.018;
  p.plug_height_m = 0.03;
  p.chamfer_m = 0.001;
  Assembly a = BuildAssembly(p, "00042");
  Measure(a);
  EXPECT_NEAR(a.clearance_m, 0.00025, 1e-7);
  EXPECT_NEAR(a.geometric_disassembly_m, 0.018, 1e-12);
  EXPECT_NEAR(a.disassembly_dist_m, 0.018, 1e-12);
  // The plug's section: 48-gon with apothem 8 mm; the hole's apothem is 8.25 mm.
  const Aabb pb = BoundingBox(*a.plug);
  EXPECT_NEAR(pb.hi.x(), 0.008 / std::cos(M_PI / 48) * std::cos(M_PI / 48 * 1), 1e-5);
  // Hand above the plug, z down, fingertips below the top.
  EXPECT_NEAR(a.grasp.q.w(), 0.0, 1e-12);
  EXPECT_NEAR(std::abs(a.grasp.q.x()), 1.0, 1e-12);
  EXPECT_LT(a.grasp.p.z() - kFingertipOffsetM, pb.hi.z());
  EXPECT_GT(a.grasp.p.z() - kFingertipOffsetM, pb.hi.z() - 0.015);
}

TEST(Generator, SameSeedSameBytes) {
  GeneratorOptions o;
  o.seed = 123;
  o.count = 20;
  const std::string d1 = Tmp("gen_det_a"), d2 = Tmp("gen_det_b");
  Generate(o, d1);
  SetGlobalThreads(1);  // a different thread count must not change anything
  Generate(o, d2);
  SetGlobalThreads(2);
  int files = 0;
  for (const auto& e : fs::recursive_directory_iterator(d1)) {
    if (!e.is_regular_file()) continue;
    const std::string rel = fs::relative(e.path(), d1).string();
    ASSERT_TRUE(fs::exists(d2 + "/" + rel)) << rel;
    EXPECT_EQ(ReadFile(e.path().string()), ReadFile(d2 + "/" + rel)) << rel;
    ++files;
  }
  EXPECT_EQ(files, 1 + 20 * 3);
  o.seed = 124;
  const std::string d3 = Tmp("gen_det_c");
  Generate(o, d3);
  EXPECT_NE(ReadFile(d1 + "/00001/plug.obj"), ReadFile(d3 + "/00001/plug.obj"));
}

TEST(Generator, HundredInUnderAMinuteAndReload) {
  GeneratorOptions o;
  o.seed = 5;
  o.count = 100;
  const std::string d = Tmp("gen_100");
  const double t0 = ClockSeconds();
  Generate(o, d);
  const double dt = ClockSeconds() - t0;
  EXPECT_LT(dt, 60.0);
  RecordProperty("generate_100_ms", static_cast<int>(dt * 1000));
  const std::vector<Assembly> back = LoadAssemblies(d);
  ASSERT_EQ(back.size(), 100u);
  EXPECT_EQ(back.front().id, "00001");
  EXPECT_EQ(back.back().id, "00100");
  for (const Assembly& a : back)
    EXPECT_TRUE(a.plug_report.clean() && a.socket_report.clean()) << a.id;
  const IdSplit split = SplitIds(ListAssemblyIds(d));
  ASSERT_EQ(split.test.size(), 10u);
  EXPECT_EQ(split.test.front(), "00091");
  EXPECT_EQ(split.train.size(), 90u);
  const Json index = ReadJsonFile(d + "/index.json");
  EXPECT_EQ(index["test_ids"].size(), 10u);
}

TEST(Generator, DefaultSetIsGeneratedOnceIntoTheCache) {
  const std::string cache = Tmp("gen_cache");
  const std::vector<Assembly> a = LoadDefaultSet(cache, {"00001", "00100"});
  ASSERT_EQ(a.size(), 2u);
  const std::string dir = DefaultSetDir(cache);
  const std::string before = ReadFile(dir + "/00100/socket.obj");
  const auto mtime = fs::last_write_time(dir + "/index.json");
  LoadDefaultSet(cache, {"00050"});
  EXPECT_EQ(fs::last_write_time(dir + "/index.json"), mtime);
  EXPECT_EQ(ReadFile(dir + "/00100/socket.obj"), before);
}

TEST(Generator, BadOptionsAreNamedErrors) {
  GeneratorOptions o;
  o.count = 0;
  EXPECT_THROW(Generate(o, ""), Error);
  o.count = 3;
  o.families = {"hexagonn"};
  try {
    Generate(o, "");
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("hexagonn"), std::string::npos);
  }
  ShapeParams p;
  p.family = "round";
  p.plug_height_m = 0.01;
  p.pocket_depth_m = 0.02;
  EXPECT_THROW(BuildAssembly(p, "00001"), Error);
  EXPECT_THROW(BuildAssembly(ShapeParams{}, "1"), Error);
  const std::string d = Tmp("gen_bad");
  fs::create_directories(d);
  EXPECT_THROW(LoadAssemblies(d), Error);
}

}  // namespace
}  // namespace iwm::assets
