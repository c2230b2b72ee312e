// Physics sanity on the analytic round peg (exact SDFs): free fall, rest on the table with no
// energy gain, and a scripted insertion that knows the true socket pose.
#include <gtest/gtest.h>

#include <cmath>

#include "sim/analytic_shapes.h"
#include "sim/insertion_env.h"
#include "sim/world.h"

namespace iwm::sim {
namespace {

const std::string kPanda = std::string(IWM_SOURCE_DIR) + "/models/franka_panda/panda.urdf";

std::shared_ptr<const RobotSpec> Panda() {
  static auto spec = std::make_shared<const RobotSpec>(LoadUrdf(kPanda));
  return spec;
}

double PlugEnergy(World& w, const ContactAssembly& a) {
  const Pose P = w.PlugPose();
  const auto V = w.PlugVelocity();
  const Eigen::Vector3d c = P * a.plug_com;
  const Eigen::Vector3d omega = V.head<3>();
  const Eigen::Vector3d v_com = V.tail<3>() + omega.cross(c - P.p);
  const Eigen::Matrix3d R = P.q.toRotationMatrix();
  const double rot = 0.5 * omega.dot(R * a.plug_inertia * R.transpose() * omega);
  return 0.5 * a.plug_mass * v_com.squaredNorm() + rot + a.plug_mass * 9.81 * c.z();
}

TEST(Physics, FreeFallThenRestOnTable) {
  auto cfg = std::make_shared<SceneConfig>();
  cfg->grasp = false;
  cfg->plug_linear_damping = cfg->plug_angular_damping = 0;
  cfg->episode_steps = 1 << 20;
  auto a = MakeAnalyticRoundPeg(RoundPegSpec{});
  InsertionEnv env(cfg, Panda(), a, Rng(1));
  World& w = env.world();
  w.SetSocketPose(Pose(Eigen::Vector3d(3, 3, 0), Eigen::Quaterniond::Identity()));
  w.SetPlugPose(Pose(Eigen::Vector3d(0.6, 0.3, 0.05), Eigen::Quaterniond::Identity()));
  w.ZeroVelocities();
  w.Commit();
  w.SetTarget(w.FingertipPose());
  w.Advance(0.05);
  // Before impact: z(t) = z0 - g t^2 / 2.
  EXPECT_NEAR(w.PlugPose().p.z(), 0.05 - 0.5 * 9.81 * 0.05 * 0.05, 2e-6);
  w.Advance(1.5);
  const double bottom = a->plug_points.col(2).minCoeff();
  const double z_rest = w.PlugPose().p.z();
  // Resting on the table: bottom at the table within the penalty depth (m g / (k n) tiny).
  EXPECT_NEAR(z_rest + bottom, cfg->table_z, 2e-4);
  const double e0 = PlugEnergy(w, *a);
  double e_max = e0, v_max = 0;
  for (int i = 0; i < 60; ++i) {
    w.Advance(1.0 / 60);
    e_max = std::max(e_max, PlugEnergy(w, *a));
    v_max = std::max(v_max, w.PlugVelocity().tail<3>().norm());
  }
  EXPECT_LT(v_max, 1e-3) << "a resting plug keeps still";
  EXPECT_LT(std::abs(w.PlugPose().p.z() - z_rest), 1e-5);
  EXPECT_LT((w.PlugPose().p.head<2>() - Eigen::Vector2d(0.6, 0.3)).norm(), 1e-4);
  EXPECT_LE(e_max, e0 + 1e-7) << "no energy gain at rest";
}

// A scripted insertion (true socket pose): align above the hole, then descend compliantly.
bool ScriptedInsert(InsertionEnv& env, double* final_height) {
  env.Reset();
  const double dd = env.assembly().disassembly_dist;
  for (int step = 0; step < env.config().episode_steps; ++step) {
    const TruePoses p = env.Poses();
    const Eigen::Vector3d e = p.goal_fingertip.p - p.fingertip.p;
    const double lateral = e.head<2>().norm();
    const double h = (p.plug.p - p.goal_plug.p).z();
    double a[6];
    Eigen::Vector3d d = e;
    if (lateral > 0.0007 && h > dd - 0.002)
      d.z() = std::max(0.0, (dd + 0.004) - h);
    else
      d.z() = std::max(e.z(), -0.006);
    for (int k = 0; k < 3; ++k) a[k] = std::clamp(d(k) / 0.01, -1.0, 1.0);
    const Eigen::Vector3d r = RotationError(p.goal_fingertip.q, p.fingertip.q);
    for (int k = 0; k < 3; ++k) a[3 + k] = std::clamp(r(k) / 0.01, -1.0, 1.0);
    const StepTerms& t = env.Step(a);
    if (t.done != Done::kNone) break;
  }
  *final_height = env.terms().height;
  return env.terms().success_any;
}

TEST(Physics, ScriptedInsertionOfRoundPeg) {
  auto cfg = std::make_shared<SceneConfig>();
  auto a = MakeAnalyticRoundPeg(RoundPegSpec{});
  InsertionEnv env(cfg, Panda(), a, Rng(11));
  int ok = 0;
  for (int trial = 0; trial < 3; ++trial) {
    double h;
    const bool s = ScriptedInsert(env, &h);
    ok += s && h < 0.002;
    std::printf("trial %d success %d final height %.4f mm pen %.4f mm\n", trial, s, h * 1e3,
                env.terms().max_penetration * 1e3);
  }
  EXPECT_EQ(ok, 3);
}

}  // namespace
}  // namespace iwm::sim
