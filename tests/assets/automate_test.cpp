// The AutoMate loader on the shared set (skips when ../shared is absent): all 90 load and
// validate; grasps are read w-first; the measured clearance and geometric disassembly
// distance agree with the data within the stated tolerances.
#include "assets/automate.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "assets/mesh_io.h"
#include "assets/yaml_lite.h"
#include "core/atomic_file.h"
#include "core/error.h"
#include "test_meshes.h"

namespace iwm::assets {
namespace {

std::string Dir() { return std::string(IWM_SHARED_DIR) + "/assets/automate"; }

void CheckAllLoad(const std::vector<Assembly>& all) {
  ASSERT_EQ(all.size(), 90u);
  int not_watertight = 0;
  for (const Assembly& a : all) {
    EXPECT_TRUE(a.plug_report.ok() && a.socket_report.ok()) << a.id;
    EXPECT_EQ(a.source, "automate");
    EXPECT_NEAR(a.grasp.q.norm(), 1.0, 1e-6);
    EXPECT_GT(a.disassembly_dist_m, 0.004);
    EXPECT_EQ(a.plug_density, 8000);
    EXPECT_EQ(a.socket_friction, 0.5);
    not_watertight += !a.plug_report.watertight() + !a.socket_report.watertight();
  }
  // The data (PROVENANCE.md): 5 plugs and 7 sockets of the 100 are not watertight.
  EXPECT_GE(not_watertight, 3);
  EXPECT_LE(not_watertight, 14);
}

void CheckGraspIsWFirst(const std::vector<Assembly>& all) {
  const Assembly& a =
      *std::find_if(all.begin(), all.end(), [](const Assembly& x) { return x.id == "00015"; });
  // plug_grasps.json asset_00015: [0.00320, 0.00040, 0.14289, 0.0, 0.99955, -0.02996, 0.0]
  EXPECT_NEAR(a.grasp.p.z(), 0.14289, 1e-5);
  EXPECT_NEAR(a.grasp.q.w(), 0.0, 1e-6);
  EXPECT_NEAR(a.grasp.q.x(), 0.99955, 1e-5);
  EXPECT_NEAR(a.grasp.q.y(), -0.02996, 1e-5);
  EXPECT_NEAR(a.disassembly_dist_m, 0.027, 1e-9);
}

void CheckClearanceAndDisassembly(const std::vector<Assembly>& all) {
  int within = 0, penetrating = 0;
  std::vector<double> gaps;
  for (const Assembly& a : all) {
    // Geometric lift vs the json (Warp convex-hull separation, whole millimetres).
    if (std::abs(a.geometric_disassembly_m - a.disassembly_dist_m) <= 0.003) ++within;
    penetrating += a.clearance_m < -0.005e-3;
    gaps.push_back(a.clearance_m);
  }
  EXPECT_GE(within, 80) << "geometric disassembly distance within 3 mm of disassembly_dist.json";
  std::sort(gaps.begin(), gaps.end());
  const double median = gaps[gaps.size() / 2];
  EXPECT_NEAR(median, 0.0004, 0.0001) << "median gap about 0.4 mm (PROVENANCE.md)";
  EXPECT_GE(penetrating, 5);
  EXPECT_LE(penetrating, 12);
  // Values measured independently in insertion-env.md section 10.
  for (const auto& [id, gap] :
       std::vector<std::pair<std::string, double>>{{"00015", 0.48e-3}, {"00296", 0.50e-3}}) {
    const Assembly& a =
        *std::find_if(all.begin(), all.end(), [&](const Assembly& x) { return x.id == id; });
    EXPECT_NEAR(a.clearance_m, gap, 0.03e-3) << id;
  }
}

class Automate : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!std::filesystem::exists(Dir() + "/mesh"))
      GTEST_SKIP() << "AutoMate assets absent (" << Dir() << ")";
  }
};

// One test loads the 90 once (ctest runs every TEST in its own process) and checks all of it.
TEST_F(Automate, AllNinetyLoadValidateAndMeasure) {
  const std::vector<Assembly> all = LoadAutomate(Dir());
  CheckAllLoad(all);
  CheckGraspIsWFirst(all);
  CheckClearanceAndDisassembly(all);
}

TEST_F(Automate, SubsetsAndErrors) {
  AutomateOptions o;
  o.ids = {"00296", "00015"};
  o.measure = false;
  const std::vector<Assembly> two = LoadAutomate(Dir(), o);
  ASSERT_EQ(two.size(), 2u);
  EXPECT_EQ(two[0].id, "00296");
  const IdSplit split = SplitIds(ListAutomateIds(Dir()));
  ASSERT_EQ(split.test.size(), 10u);
  EXPECT_EQ(split.test.back(), "01029");
  o.ids = {"99999"};
  try {
    LoadAutomate(Dir(), o);
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("99999"), std::string::npos);
  }
  EXPECT_THROW(LoadAutomate("/nonexistent/automate"), Error);
}

TEST(YamlLite, ParsesTheAssetInfoShape) {
  const Json j = ParseYamlLite(
      "# comment\nasset_00470:\n  00470_plug:\n    urdf_path: '00470_plug'\n    density: 8000.0\n"
      "    friction: 0.5  # trailing\n\n  00470_socket:\n    density: 7000\n",
      "test.yaml");
  EXPECT_EQ(j["asset_00470"]["00470_plug"]["urdf_path"], "00470_plug");
  EXPECT_EQ(j["asset_00470"]["00470_plug"]["density"].get<double>(), 8000.0);
  EXPECT_EQ(j["asset_00470"]["00470_plug"]["friction"].get<double>(), 0.5);
  EXPECT_EQ(j["asset_00470"]["00470_socket"]["density"].get<double>(), 7000.0);
  EXPECT_THROW(ParseYamlLite("a:\n  - 1\n", "list.yaml"), Error);
  EXPECT_THROW(ParseYamlLite("a: 1\na: 2\n", "dup.yaml"), Error);
  EXPECT_THROW(ParseYamlLite("just text\n", "bad.yaml"), Error);
}

// YAML 1.2 spells infinity and NaN .inf, -.inf and .nan: parsed as such (they were strings
// that the asset-info reader skipped without a word); "inf" and "nan" stay strings.
TEST(YamlLite, CoreSchemaInfinityAndNaN) {
  const Json j = ParseYamlLite(
      "a: .inf\nb: -.Inf\nc: +.INF\nd: .nan\ne: inf\nf: nan\ng: 1e3\nh: .5\ni: -2.5E-1\n"
      "j: 0x1p3\nk: 1.\nl: -.nan\n",
      "inf.yaml");
  EXPECT_TRUE(j["a"].is_number() && j["a"].get<double>() == HUGE_VAL);
  EXPECT_TRUE(j["b"].is_number() && j["b"].get<double>() == -HUGE_VAL);
  EXPECT_TRUE(j["c"].is_number() && j["c"].get<double>() == HUGE_VAL);
  EXPECT_TRUE(j["d"].is_number() && std::isnan(j["d"].get<double>()));
  EXPECT_EQ(j["e"], "inf");
  EXPECT_EQ(j["f"], "nan");
  EXPECT_EQ(j["g"].get<double>(), 1000.0);
  EXPECT_EQ(j["h"].get<double>(), 0.5);
  EXPECT_EQ(j["i"].get<double>(), -0.25);
  EXPECT_EQ(j["j"], "0x1p3") << "hex floats are not YAML numbers";
  EXPECT_EQ(j["k"].get<double>(), 1.0);
  EXPECT_EQ(j["l"], "-.nan");
}

// A one-assembly AutoMate folder built here (box meshes), with the given asset-info text.
std::string MiniAutomate(const std::string& name, const std::string& yaml) {
  const std::string dir = std::string(IWM_TEST_TMP) + "/" + name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir + "/mesh/00001");
  SaveMesh(testing::Box(0.01, 0.01, 0.03), dir + "/mesh/00001/asset_plug.obj");
  SaveMesh(testing::Box(0.04, 0.04, 0.02), dir + "/mesh/00001/asset_socket.obj");
  WriteFileAtomic(dir + "/plug_grasps.json", R"({"asset_00001": [0, 0, 0.02, 1, 0, 0, 0]})");
  WriteFileAtomic(dir + "/disassembly_dist.json", R"({"asset_00001": 0.02})");
  WriteFileAtomic(dir + "/automate_asset_info.yaml", yaml);
  return dir;
}

TEST(AutomateInfo, NonFiniteDensityAndFrictionAreNamedErrors) {
  AutomateOptions o;
  o.measure = false;
  o.progress = false;
  const std::string ok = "asset_00001:\n  00001_plug:\n    density: 2000\n    friction: 0.25\n";
  const auto one = LoadAutomate(MiniAutomate("automate_info_ok", ok), o);
  ASSERT_EQ(one.size(), 1u);
  EXPECT_EQ(one[0].plug_density, 2000);
  EXPECT_EQ(one[0].plug_friction, 0.25);
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"    density: .inf\n", "00001_plug.density is inf (expected a finite number)"},
      {"    friction: .nan\n", "00001_plug.friction is "},
      {"    density: -.inf\n", "00001_plug.density is -inf (expected a finite number)"},
      {"    density: heavy\n", "00001_plug.density is \"heavy\" (expected a finite number)"},
      {"    density: inf\n", "00001_plug.density is \"inf\" (expected a finite number)"},
  };
  for (const auto& [line, needle] : bad) {
    const std::string dir =
        MiniAutomate("automate_info_bad", "asset_00001:\n  00001_plug:\n" + line);
    try {
      LoadAutomate(dir, o);
      ADD_FAILURE() << "loaded with " << line;
    } catch (const Error& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find("automate_asset_info.yaml"), std::string::npos) << m;
      EXPECT_NE(m.find(needle), std::string::npos) << m;
    }
  }
}

}  // namespace
}  // namespace iwm::assets
