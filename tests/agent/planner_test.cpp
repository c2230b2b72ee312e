// Planners (agent/planner.h): the registry and its errors, the planner name in configs and
// checkpoints (old checkpoints load as "mppi"), the policy planner against the policy's
// mean action and against mpc = false, and every sampling planner beating random actions
// with a model trained on a small reaching problem.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>

#include "agent/agent.h"
#include "agent/point_mass_env.h"
#include "core/error.h"
#include "core/json.h"
#include "core/rng.h"
#include "small_config.h"

using namespace iwm;
using namespace iwm::agent;

namespace {

AgentConfig Tiny(const std::string& planner) {
  AgentConfig c = TinyAgentConfig();
  c.seed_steps = 0;
  c.planner = planner;
  return c;
}

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const iwm::Error& e) {
    return e.what();
  }
  return "(no error)";
}

// Actions of `steps` calls on the env's observations (eval every third call).
std::vector<float> ActSteps(Agent& a, PointMassEnv& env, int steps) {
  const int n = env.num_envs();
  std::vector<float> all, act(size_t(n) * 2);
  for (int s = 0; s < steps; ++s) {
    a.Act(env.depth().data(), env.prop().data(), n, s % 3 == 2, act.data(), env.first().data());
    env.Step(act.data());
    all.insert(all.end(), act.begin(), act.end());
  }
  return all;
}

PointMassEnv SmallEnv() {
  PointMassConfig e;
  e.num_envs = 3;
  e.image_size = 40;
  e.episode_steps = 10;
  return PointMassEnv(e);
}

}  // namespace

TEST(AgentPlanners, RegistryNamesAndErrors) {
  EXPECT_EQ(PlannerNames(), (std::vector<std::string>{"cem", "mppi", "policy", "random"}));
  EXPECT_EQ(AgentConfig().planner, "mppi");
  const std::string list = "(expected one of cem, mppi, policy, random)";
  WorldModel wm(Tiny("mppi"));
  EXPECT_EQ(ErrorOf([&] { MakePlanner("mpi", wm, Tiny("mppi")); }),
            "iwm.agent: unknown planner 'mpi' " + list);
  EXPECT_EQ(ErrorOf([] {
              AgentConfig::FromJson({{"planner", "cme"}});
            }),
            "iwm.agent: option planner names no registered planner (got 'cme', expected one of "
            "cem, mppi, policy, random)");
  EXPECT_NE(ErrorOf([] {
              AgentConfig::FromJson({{"planner", 3}});
            }).find("option planner must be a string"),
            std::string::npos);
  for (const std::string& name : PlannerNames()) {
    Agent a(Tiny(name));
    EXPECT_EQ(a.planner().name(), name);
    EXPECT_EQ(a.Info()["planner"], name);
  }
  // A live agent switches planners; a bad name leaves it as it was.
  Agent a(Tiny("mppi"));
  a.Reconfigure({{"planner", "cem"}});
  EXPECT_STREQ(a.planner().name(), "cem");
  EXPECT_NE(ErrorOf([&] {
              a.Reconfigure({{"planner", "nope"}});
            }).find("expected one of cem, mppi, policy, random"),
            std::string::npos);
  EXPECT_STREQ(a.planner().name(), "cem");
  EXPECT_EQ(a.cfg().planner, "cem");
}

// The policy planner acts with tanh(mu) of pi(z) in evaluation, samples in training, and
// acts draw for draw as mpc = false / eval_mpc = false.
TEST(AgentPlanners, PolicyPlannerActsWithThePolicyMean) {
  Agent a(Tiny("policy"));
  PointMassEnv env = SmallEnv();
  const int n = env.num_envs(), A = 2;
  Mat z;
  a.Encode(env.depth().data(), env.prop().data(), n, &z);
  MlpBlockCache c;
  c.Input(n, 16) = z;
  const Mat po = a.model().pi().Forward(c);
  std::vector<float> act(n * A);
  a.Act(env.depth().data(), env.prop().data(), n, true, act.data());
  for (int e = 0; e < n; ++e)
    for (int j = 0; j < A; ++j) EXPECT_EQ(act[e * A + j], std::tanh(po(e, j))) << e << "," << j;
  a.Act(env.depth().data(), env.prop().data(), n, false, act.data());
  double moved = 0.0;
  for (int e = 0; e < n; ++e)
    for (int j = 0; j < A; ++j) {
      EXPECT_LE(std::fabs(act[e * A + j]), 1.0f);
      moved += std::fabs(act[e * A + j] - std::tanh(po(e, j)));
    }
  EXPECT_GT(moved, 1e-3) << "training actions are samples, not the mean";

  AgentConfig off = Tiny("mppi");
  off.mpc = false;
  off.eval_mpc = false;
  Agent b(Tiny("policy")), d(off);
  PointMassEnv e1 = SmallEnv(), e2 = SmallEnv();
  EXPECT_EQ(ActSteps(b, e1, 12), ActSteps(d, e2, 12));
}

TEST(AgentPlanners, CheckpointKeepsThePlannerName) {
  const std::string dir = std::string(IWM_TEST_TMP) + "/agent_planner_name";
  std::filesystem::remove_all(dir);
  Agent a(Tiny("cem"));
  PointMassEnv env = SmallEnv();
  ActSteps(a, env, 5);
  a.Save(dir);
  PointMassEnv env_b = env;
  const std::vector<float> cont_a = ActSteps(a, env, 6);
  {
    auto b = Agent::Load(dir);
    EXPECT_EQ(b->cfg().planner, "cem");
    EXPECT_STREQ(b->planner().name(), "cem");
    // The warm-start means came back too: the loaded agent continues bit for bit.
    EXPECT_EQ(ActSteps(*b, env_b, 6), cont_a);
  }
  // A checkpoint from before the key loads as MPPI; a name nobody registered is an error.
  std::filesystem::remove(dir + "/manifest.json");
  const std::string file = dir + "/agent.json";
  Json j = ReadJsonFile(file);
  j["config"].erase("planner");
  j["planner_envs"] = 0;
  WriteJsonFile(file, j);
  EXPECT_EQ(Agent::Load(dir)->cfg().planner, "mppi");
  EXPECT_STREQ(Agent::Load(dir)->planner().name(), "mppi");
  j["config"]["planner"] = "bogus";
  WriteJsonFile(file, j);
  EXPECT_NE(ErrorOf([&] { Agent::Load(dir); }).find("names no registered planner (got 'bogus'"),
            std::string::npos);
  // A stateless planner cannot take a saved warm start.
  j["config"]["planner"] = "policy";
  j["planner_envs"] = 3;
  WriteJsonFile(file, j);
  EXPECT_NE(ErrorOf([&] { Agent::Load(dir); }).find("planner 'policy' keeps no warm start"),
            std::string::npos);
}

namespace {

// A reaching problem the model can learn from random actions in a few seconds: a point in
// [-1, 1]^2 moves by 0.15 a per step towards a goal fixed at kGoal; reward -|p' - goal|;
// the proprioception is the position (2 numbers), no depth.
constexpr float kGoal[2] = {0.4f, -0.3f};
constexpr int kSteps = 20;

struct Reach {
  std::vector<float> p;
  explicit Reach(int n) : p(size_t(n) * 2) {}
  void Reset(Rng& rng) {
    for (float& x : p) x = 2.0f * rng.UniformF() - 1.0f;
  }
  // Steps every point; rewards into r.
  void Step(const float* a, float* r) {
    for (size_t e = 0; e < p.size() / 2; ++e) {
      float d2 = 0.0f;
      for (int j = 0; j < 2; ++j) {
        float& x = p[e * 2 + j];
        x = std::clamp(x + 0.15f * std::clamp(a[e * 2 + j], -1.0f, 1.0f), -1.0f, 1.0f);
        d2 += (x - kGoal[j]) * (x - kGoal[j]);
      }
      r[e] = -std::sqrt(d2);
    }
  }
};

AgentConfig ReachConfig() {
  AgentConfig c;
  c.ApplyPreset("1M");
  c.action_dim = 2;
  c.prop_dim = 2;
  c.use_depth = false;
  c.enc_dim = 64;
  c.mlp_dim = 64;
  c.latent_dim = 32;
  c.num_q = 2;
  c.batch_size = 64;
  c.horizon = 3;
  c.discount = 0.9f;
  c.num_samples = 64;
  c.num_elites = 8;
  c.num_pi_trajs = 0;  // the searches alone, not the policy prior
  c.iterations = 4;
  c.seed_steps = 0;
  c.buffer_capacity = 20000;
  c.threads = 1;
  c.seed = 5;
  return c;
}

// Mean reward per step over n episodes from seeded starts; act(p, out) chooses actions.
double MeanReward(int n, const std::function<void(const float*, float*)>& act) {
  Rng rng(77);
  Reach env(n);
  env.Reset(rng);
  std::vector<float> a(size_t(n) * 2), r(n);
  double sum = 0.0;
  for (int t = 0; t < kSteps; ++t) {
    act(env.p.data(), a.data());
    env.Step(a.data(), r.data());
    for (float x : r) sum += x;
  }
  return sum / double(n * kSteps);
}

}  // namespace

// With a model trained on random actions, each sampling planner earns clearly more reward
// than random actions; the margin is more than half the gap between random actions and
// walking straight to the goal, which no planner that ignores the values reaches.
TEST(AgentPlanners, PlanningBeatsRandomActions) {
  const AgentConfig cfg = ReachConfig();
  Agent agent(cfg);
  const int n = 16;
  Rng data_rng(11);
  Reach env(n);
  std::vector<uint8_t> ones(n, 1), zeros(n, 0);
  std::vector<float> a(size_t(n) * 2), r(n);
  for (int ep = 0; ep < 12; ++ep) {
    env.Reset(data_rng);
    agent.Observe(nullptr, env.p.data(), n, a.data(), r.data(), nullptr, ones.data());
    for (int t = 0; t < kSteps; ++t) {
      for (float& x : a) x = 2.0f * data_rng.UniformF() - 1.0f;
      env.Step(a.data(), r.data());
      agent.Observe(nullptr, env.p.data(), n, a.data(), r.data(), nullptr, zeros.data());
    }
  }
  agent.Update(1000);  // 300 updates leave every planner below random actions
  Rng act_rng(5);
  const double random = MeanReward(n, [&](const float*, float* out) {
    for (int i = 0; i < n * 2; ++i) out[i] = 2.0f * act_rng.UniformF() - 1.0f;
  });
  const double straight = MeanReward(n, [&](const float* p, float* out) {
    for (int e = 0; e < n; ++e)
      for (int j = 0; j < 2; ++j)
        out[e * 2 + j] = std::clamp((kGoal[j] - p[e * 2 + j]) / 0.15f, -1.0f, 1.0f);
  });
  std::printf("mean reward per step: random actions %.3f, straight to the goal %.3f\n", random,
              straight);
  const double margin = 0.5 * (straight - random);
  for (const std::string name : {"mppi", "cem", "random"}) {
    agent.Reconfigure({{"planner", name}});
    std::vector<uint8_t> first(n, 1);
    const double planned = MeanReward(n, [&](const float* p, float* out) {
      agent.Act(nullptr, p, n, true, out, first.data());
      std::fill(first.begin(), first.end(), 0);
    });
    std::printf("  %-6s %.3f\n", name.c_str(), planned);
    EXPECT_GT(planned, random + margin) << name;
  }
}
