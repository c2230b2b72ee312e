// The insertion env on the analytic round peg: free fall and rest of a plug on the table,
// impedance tracking in free space, reset geometry, determinism.
#include <gtest/gtest.h>

#include <cmath>
#include <set>
#include <string>

#include "core/error.h"
#include "sim/analytic_shapes.h"
#include "sim/env_pool.h"
#include "sim/insertion_env.h"

namespace iwm::sim {
namespace {

const std::string kPanda = std::string(IWM_SOURCE_DIR) + "/models/franka_panda/panda.urdf";

std::shared_ptr<const RobotSpec> Panda() {
  static auto spec = std::make_shared<const RobotSpec>(LoadUrdf(kPanda));
  return spec;
}

std::shared_ptr<SceneConfig> Scene() { return std::make_shared<SceneConfig>(); }

TEST(InsertionEnv, ResetHoldsPlugAboveSocket) {
  auto a = MakeAnalyticRoundPeg(RoundPegSpec{});
  InsertionEnv env(Scene(), Panda(), a, Rng(3));
  env.Reset();
  const TruePoses p = env.Poses();
  const double h = (p.plug.p - p.goal_plug.p).z();
  EXPECT_NEAR(h, a->disassembly_dist + 0.01, 2e-3) << "plug height above its inserted pose";
  EXPECT_LT((p.hand.p - (p.plug * a->X_plug_hand).p).norm(), 2e-3);
  EXPECT_LT(env.terms().max_penetration, 1e-9);
  double obs[kObsDim];
  env.Observe(obs);
  for (double v : obs) EXPECT_TRUE(std::isfinite(v));
}

TEST(InsertionEnv, TracksTargetInFreeSpace) {
  auto a = MakeAnalyticRoundPeg(RoundPegSpec{});
  auto cfg = Scene();
  cfg->episode_steps = 1000;
  InsertionEnv env(cfg, Panda(), a, Rng(5));
  ResetSpec r;
  r.disp_min = r.disp_max = 0.10;  // well clear of the socket
  env.SetReset(r);
  env.Reset();
  Pose target = env.Poses().fingertip;
  target.p += Eigen::Vector3d(0.03, -0.02, 0.04);
  target.q = (AxisAngleToQuat(Eigen::Vector3d(0.05, -0.04, 0.1)) * target.q).normalized();
  for (int i = 0; i < 90; ++i) env.StepToTarget(target);
  const Pose x = env.Poses().fingertip;
  EXPECT_LT((x.p - target.p).norm(), 1e-3);
  EXPECT_LT(QuatAngle(x.q, target.q), 0.01);
}

// The terms table (sim/step_terms.h) is the one declaration: a batch built from it holds,
// under each name, what the env measured; names are unique; an unknown name is an error.
TEST(StepTerms, BatchHoldsEveryDeclaredTermByName) {
  std::set<std::string> names;
  for (const auto& t : kStepTerms) EXPECT_TRUE(names.insert(t.name).second) << t.name;
  for (const auto& f : kStepFlags) EXPECT_TRUE(names.insert(f.name).second) << f.name;
  StepTerms t;
  t.sdf_dist = 0.1;
  t.max_penetration = 0.2;
  t.imitation = 0.3;
  t.keypoint_dist = 0.4;
  t.height = 0.5;
  t.success_any = true;
  t.done = Done::kDiverged;
  BatchTerms b;
  b.Resize(3);
  b.Set(1, t);
  EXPECT_EQ(b.value("sdf_dist")[1], 0.1);
  EXPECT_EQ(b.value("max_penetration")[1], 0.2);
  EXPECT_EQ(b.value("imitation")[1], 0.3);
  EXPECT_EQ(b.value("keypoint_dist")[1], 0.4);
  EXPECT_EQ(b.value("height")[1], 0.5);
  EXPECT_EQ(b.value("height")[0], 0.0) << "other envs untouched";
  EXPECT_EQ(b.flag("success")[1], 0);
  EXPECT_EQ(b.flag("success_any")[1], 1);
  EXPECT_EQ(b.flag("done")[1], 1);
  EXPECT_EQ(b.flag("diverged")[1], 1);
  EXPECT_EQ(b.flag("time_limit")[1], 0);
  EXPECT_THROW(b.value("sdf_distance"), Error);
  EXPECT_THROW(b.flag("height"), Error);
}

}  // namespace
}  // namespace iwm::sim
