// Disassembly demonstrations (generated in the simulator) and the imitation term.
#include "sim/demos.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "core/error.h"
#include "core/thread_pool.h"
#include "sim/analytic_shapes.h"
#include "sim/demo_generator.h"

namespace iwm::sim {
namespace {

const std::string kPanda = std::string(IWM_SOURCE_DIR) + "/models/franka_panda/panda.urdf";

TEST(SoftDtw, MatchesHandComputedValues) {
  std::vector<double> scratch;
  const double a[6] = {0, 0, 0, 1, 0, 0};
  // Identical sequences: the DTW of costs 0 minus the soft-min bonus.
  const double same = SoftDtw(a, 2, a, 2, 0.01, &scratch);
  // R11 = 0; R12 = 1 + R11; R21 = 1 + R11; R22 = 0 + softmin(0, 1, 1) ~ 0 - tiny
  const double softmin = -0.01 * std::log(1 + 2 * std::exp(-1 / 0.01));
  EXPECT_NEAR(same, softmin, 1e-12);
  const double b[6] = {0, 0, 0.1, 1, 0, 0.1};
  EXPECT_GT(SoftDtw(a, 2, b, 2, 0.01, &scratch), same + 0.019);
}

// Demonstration files holding NaN or infinity are refused on load, naming the element
// (they loaded and turned every imitation reward into NaN).
TEST(Demos, NonFinitePathsAreNamedErrors) {
  DemoSet d;
  d.assembly_id = "x";
  d.length = 3;
  d.attempts = 2;
  for (int j = 0; j < 2; ++j) {
    d.paths.emplace_back(3, 3);
    d.paths.back().setConstant(0.01 * (j + 1));
  }
  const std::string path = std::string(IWM_TEST_TMP) + "/sim_demos_nonfinite.safetensors";
  SaveDemos(d, path);
  ASSERT_EQ(LoadDemos(path)->paths.size(), 2u);
  for (double bad : {std::nan(""), HUGE_VAL, -HUGE_VAL}) {
    d.paths[1](0, 2) = bad;  // stored reversed: disassembly point 3 of path 2, z
    SaveDemos(d, path);
    try {
      LoadDemos(path);
      ADD_FAILURE() << "a path holding " << bad << " loaded";
    } catch (const Error& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find("sim.load_demos: " + path + ": fingertip_pos[2][3][3] is "),
                std::string::npos)
          << m;
      EXPECT_NE(m.find("(expected finite positions in metres)"), std::string::npos) << m;
    }
  }
}

TEST(Demos, GenerateReverseSaveLoadAndImitate) {
  auto cfg = std::make_shared<SceneConfig>();
  auto robot = std::make_shared<const RobotSpec>(LoadUrdf(kPanda));
  auto peg = MakeAnalyticRoundPeg(RoundPegSpec{});
  DemoOptions o;
  o.count = 4;
  o.seed = 9;
  o.progress = false;
  const int threads = GlobalThreads();
  SetGlobalThreads(2);
  auto d2 = GenerateDemos(cfg, robot, peg, o);
  SetGlobalThreads(1);
  auto d1 = GenerateDemos(cfg, robot, peg, o);
  SetGlobalThreads(threads);
  ASSERT_EQ(d2->paths.size(), 4u);
  EXPECT_EQ(d2->length, 1 + 60 + 120);
  EXPECT_EQ(d2->attempts, 4) << "every disassembly of a loose peg succeeds";
  for (size_t j = 0; j < 4; ++j) {
    EXPECT_TRUE(d1->paths[j] == d2->paths[j]) << "thread count changed demo " << j;
    const auto& P = d2->paths[j];
    // Assembly order: the last point is the inserted fingertip, the first is far away.
    EXPECT_LT(P.row(P.rows() - 1).norm(), 0.002);
    EXPECT_GT(P.row(0).norm(), 0.02);
    // The lift: 60 points before the end the fingertip was ~3 x 20 mm above the goal.
    EXPECT_NEAR(P(P.rows() - 61, 2), 3 * peg->disassembly_dist, 0.01);
  }
  const std::string path = std::string(IWM_TEST_TMP) + "/sim_demos_test.safetensors";
  SaveDemos(*d2, path);
  auto back = LoadDemos(path);
  ASSERT_EQ(back->paths.size(), 4u);
  EXPECT_TRUE(back->paths[2] == d2->paths[2]);
  EXPECT_EQ(back->assembly_id, peg->id);

  // Imitation: following demo 0 towards the goal earns more than hovering off the paths, and
  // progress along the demo raises it.
  std::vector<double> scratch;
  const auto& P = d2->paths[0];
  ImitationWindow w;
  w.Reset(10, P.row(0).transpose());
  double early = 0, late = 0;
  for (int t = 1; t < P.rows(); ++t) {
    const double r = ImitationReward(*d2, w, P.row(t).transpose(), 0.01, &scratch);
    w.Push(P.row(t).transpose());
    if (t == 20) early = r;
    if (t == P.rows() - 1) late = r;
  }
  EXPECT_GT(late, early);
  EXPECT_GT(late, 0.9);
  ImitationWindow off;
  const Eigen::Vector3d far(0.3, 0.3, 0.3);
  off.Reset(10, far);
  EXPECT_LT(ImitationReward(*d2, off, far, 0.01, &scratch), late);
}

}  // namespace
}  // namespace iwm::sim
