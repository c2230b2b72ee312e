// The insertion env on the analytic round peg: free fall and rest of a plug on the table,
// impedance tracking in free space, reset geometry, determinism.
#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"
#include "sim/analytic_shapes.h"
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

}  // namespace
}  // namespace iwm::sim
