// The insertion env on the analytic round peg: free fall and rest of a plug on the table,
// impedance tracking in free space, reset geometry, determinism, the socket observation filter.
#include <gtest/gtest.h>

#include <cmath>
#include <set>
#include <string>
#include <vector>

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

// One episode's observations (after reset and after each of `steps` steps holding the
// fingertip still) and the true socket pose, with the scene's socket filter set to `filter`.
struct Episode {
  std::vector<std::array<double, kObsDim>> obs;
  Pose socket, goal_fingertip;
};

Episode Hold(const std::string& filter, int steps, uint64_t seed) {
  auto cfg = Scene();
  cfg->obs_socket_filter = filter;
  cfg->episode_steps = steps + 1;
  InsertionEnv env(cfg, Panda(), MakeAnalyticRoundPeg(RoundPegSpec{}), Rng(seed));
  env.Reset();
  Episode e;
  e.obs.resize(steps + 1);
  env.Observe(e.obs[0].data());
  const Pose hold = env.Poses().fingertip;
  for (int t = 1; t <= steps; ++t) {
    env.StepToTarget(hold);
    env.Observe(e.obs[t].data());
  }
  e.socket = env.Poses().socket;
  e.goal_fingertip = env.Poses().goal_fingertip;
  return e;
}

Pose SocketObs(const std::array<double, kObsDim>& o) {
  return Pose(Eigen::Vector3d(o[14], o[15], o[16]), Eigen::Quaterniond(o[20], o[17], o[18], o[19]));
}

// Per position axis: the std over steps [from, to] and the mean's error to the true socket.
struct Spread {
  Eigen::Vector3d std, mean_error;
  double worst_angle = 0;  // rad, the largest angle of an observed orientation to the true one
};

Spread SocketSpread(const Episode& e, int from, int to) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero(), sq = Eigen::Vector3d::Zero();
  Spread s;
  const int n = to - from + 1;
  for (int t = from; t <= to; ++t) {
    const Pose x = SocketObs(e.obs[t]);
    sum += x.p;
    s.worst_angle = std::max(s.worst_angle, QuatAngle(x.q, e.socket.q));
  }
  const Eigen::Vector3d mean = sum / n;
  for (int t = from; t <= to; ++t) sq += (SocketObs(e.obs[t]).p - mean).cwiseAbs2();
  s.std = (sq / (n - 1)).cwiseSqrt();
  s.mean_error = mean - e.socket.p;
  return s;
}

TEST(InsertionEnv, SocketFilterMeanConvergesOnTheTrueSocket) {
  const Episode raw = Hold("none", 100, 11), mean = Hold("mean", 100, 11);
  const Spread r = SocketSpread(raw, 50, 100), m = SocketSpread(mean, 50, 100);
  for (int k = 0; k < 3; ++k) {
    // Uniform +-2 mm: std 1.15 mm per step; the mean of 50-100 samples, about 0.15 mm.
    EXPECT_GT(r.std(k), 0.8e-3) << "axis " << k;
    EXPECT_LT(m.std(k), r.std(k) / 3) << "axis " << k;
    EXPECT_LT(std::abs(m.mean_error(k)), 0.5e-3) << "axis " << k;
    const double last = SocketObs(mean.obs[100]).p(k) - mean.socket.p(k);
    EXPECT_LT(std::abs(last), 0.5e-3) << "axis " << k << ": the mean after 101 samples";
  }
  // +-5 deg per Euler angle: single samples reach several degrees, their mean stays within 2.
  EXPECT_GT(r.worst_angle, 0.06);
  EXPECT_LT(m.worst_angle, 0.035);
  // The goal offset (obs 22..24) comes from the same observed (filtered) socket pose.
  const Pose X_SE = mean.socket.Inverse() * mean.goal_fingertip;
  for (int t : {0, 1, 50, 100}) {
    const Eigen::Vector3d goal = (SocketObs(mean.obs[t]) * X_SE).p;
    for (int k = 0; k < 3; ++k)
      EXPECT_NEAR(mean.obs[t][21 + k], goal(k) - mean.obs[t][7 + k], 1e-9) << "step " << t;
  }
  // The filter changes only what is derived from the socket: the same noise is drawn, so the
  // arm, fingertip and physics are the same bit for bit.
  for (int t = 0; t <= 100; ++t) {
    for (int k = 0; k < 14; ++k) {
      ASSERT_EQ(raw.obs[t][k], mean.obs[t][k]) << "step " << t;
    }
  }
  // The first sample after a reset is the sample itself (no mean with an earlier episode).
  for (int k = 14; k < 21; ++k) EXPECT_NEAR(raw.obs[0][k], mean.obs[0][k], 1e-15);
}

TEST(InsertionEnv, SocketFilterTableKeepsTheMeanPositionAndOnlyItsYaw) {
  const Episode mean = Hold("mean", 100, 11), table = Hold("table", 100, 11);
  const Pose X_SE = table.socket.Inverse() * table.goal_fingertip;
  double worst_goal_mean = 0, worst_goal_table = 0;
  for (int t = 0; t <= 100; ++t) {
    const Pose m = SocketObs(mean.obs[t]), x = SocketObs(table.obs[t]);
    // The same samples: the positions are the mean's bit for bit, the arm too.
    for (int k = 0; k < 3; ++k) ASSERT_EQ(m.p(k), x.p(k)) << "step " << t;
    for (int k = 0; k < 14; ++k) ASSERT_EQ(mean.obs[t][k], table.obs[t][k]) << "step " << t;
    // Upright: the socket's z axis is the world's, the rotation a yaw near the mean's.
    EXPECT_NEAR((x.q * Eigen::Vector3d::UnitZ()).z(), 1.0, 1e-12) << "step " << t;
    EXPECT_LT(QuatAngle(x.q, table.socket.q), 0.0873 + 1e-9) << "step " << t;
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(table.obs[t][21 + k], (x * X_SE).p(k) - table.obs[t][7 + k], 1e-9);
    }
    if (t >= 10) {
      const auto lateral = [&](const Episode& e) {
        const Eigen::Vector3d g = (SocketObs(e.obs[t]) * X_SE).p - e.goal_fingertip.p;
        return std::hypot(g.x(), g.y());
      };
      worst_goal_mean = std::max(worst_goal_mean, lateral(mean));
      worst_goal_table = std::max(worst_goal_table, lateral(table));
    }
  }
  // The roll and pitch noise no longer reaches the goal: from step 10 on its lateral error is
  // the position mean's alone (+-2 mm uniform per axis over >= 11 samples).
  EXPECT_LT(worst_goal_table, 1.2e-3);
  EXPECT_LT(worst_goal_table, worst_goal_mean);
}

TEST(InsertionEnv, SocketFilterTableFollowsTheSocketsYaw) {
  auto cfg = Scene();
  cfg->obs_socket_filter = "table";
  cfg->socket_yaw_range = 0.5;
  InsertionEnv env(cfg, Panda(), MakeAnalyticRoundPeg(RoundPegSpec{}), Rng(5));
  std::array<double, kObsDim> o;
  for (int episode = 0; episode < 3; ++episode) {
    env.Reset();
    const Pose S = env.Poses().socket, hold = env.Poses().fingertip;
    for (int t = 0; t < 40; ++t) {
      if (t > 0) env.StepToTarget(hold);
      env.Observe(o.data());
    }
    const Pose x = SocketObs(o);
    EXPECT_NEAR((x.q * Eigen::Vector3d::UnitZ()).z(), 1.0, 1e-12);
    // The yaw of up to 0.5 rad is kept; after 40 samples its mean is within 2 degrees.
    EXPECT_LT(QuatAngle(x.q, S.q), 0.035) << "episode " << episode;
  }
}

TEST(InsertionEnv, SocketFilterRestartsAtReset) {
  auto cfg = Scene();
  cfg->obs_socket_filter = "mean";
  InsertionEnv env(cfg, Panda(), MakeAnalyticRoundPeg(RoundPegSpec{}), Rng(4));
  double o[kObsDim];
  Eigen::Vector3d last_socket(0, 0, 0);
  for (int episode = 0; episode < 3; ++episode) {
    env.Reset();
    const Pose S = env.Poses().socket;
    // The socket moves by centimetres between resets; a filter carried over would lag it.
    if (episode > 0) {
      EXPECT_GT((S.p - last_socket).norm(), 0.005);
    }
    last_socket = S.p;
    const Pose hold = env.Poses().fingertip;
    for (int t = 0; t < 10; ++t) {
      if (t > 0) env.StepToTarget(hold);
      env.Observe(o);
      for (int k = 0; k < 3; ++k) EXPECT_LE(std::abs(o[14 + k] - S.p(k)), 0.002 + 1e-12);
    }
  }
}

TEST(SceneConfig, SocketFilterIsNoneMeanOrTable) {
  SceneConfig c;
  EXPECT_EQ(c.obs_socket_filter, "none");
  c.obs_socket_filter = "mean";
  EXPECT_NO_THROW(c.Validate());
  c.obs_socket_filter = "table";
  EXPECT_NO_THROW(c.Validate());
  c.obs_socket_filter = "median";
  try {
    c.Validate();
    ADD_FAILURE() << "median accepted";
  } catch (const iwm::Error& e) {
    EXPECT_NE(std::string(e.what()).find("socket_filter must be 'none', 'mean' or 'table'"),
              std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace iwm::sim
