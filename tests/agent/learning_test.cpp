// Learning test: TD-MPC2 on the built-in point-mass problem whose goal is visible only in
// the depth image. The vision agent must reach >= 90% success on evaluation episodes within
// the step budget; the blind agent (same class, no depth input, same budget and seeds)
// must stay near chance (<= 35%), proving the image path carries the goal.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>

#include "agent/agent.h"
#include "agent/point_mass_env.h"
#include "core/log.h"
#include "small_config.h"

using namespace iwm::agent;

namespace {

AgentConfig SmallConfig(bool use_depth) {
  AgentConfig c = SmallLearningConfig(use_depth);
  if (const char* e = std::getenv("IWM_LEARN_SEED")) c.seed = std::atoi(e);  // other seeds, by hand
  return c;
}

struct Result {
  double train_success, eval_success;
};

Result Train(bool use_depth, int vector_steps, int eval_episodes) {
  AgentConfig cfg = SmallConfig(use_depth);
  Agent agent(cfg);
  PointMassConfig ec;
  ec.num_envs = 8;
  ec.image_size = cfg.image_size;
  PointMassEnv env(ec);
  const int n = ec.num_envs, A = PointMassEnv::kActionDim;
  const int S2 = ec.image_size * ec.image_size;
  std::vector<uint8_t> ones(n, 1), zeros(n, 0);
  std::vector<float> act(n * A), zr(n, 0.0f);
  agent.Observe(env.depth().data(), env.prop().data(), n, act.data(), zr.data(), nullptr,
                ones.data());
  int fin = 0, succ = 0;
  bool seeded = false;
  for (int s = 0; s < vector_steps; ++s) {
    agent.Act(use_depth ? env.depth().data() : nullptr, env.prop().data(), n, false, act.data());
    env.Step(act.data());
    // The entry that ends an episode holds its final observation.
    std::vector<float> depth = env.depth(), prop = env.prop();
    std::vector<int> reset;
    for (int e = 0; e < n; ++e)
      if (env.done()[e]) {
        std::copy_n(env.final_depth().data() + size_t(e) * S2, S2, depth.data() + size_t(e) * S2);
        std::copy_n(env.final_prop().data() + e * 4, 4, prop.data() + e * 4);
        reset.push_back(e);
      }
    agent.Observe(depth.data(), prop.data(), n, act.data(), env.reward().data(), nullptr,
                  zeros.data());
    if (!reset.empty()) {
      std::vector<float> d0, p0;
      for (int e : reset) {
        d0.insert(d0.end(), env.depth().begin() + size_t(e) * S2,
                  env.depth().begin() + size_t(e + 1) * S2);
        p0.insert(p0.end(), env.prop().begin() + e * 4, env.prop().begin() + (e + 1) * 4);
      }
      const int m = int(reset.size());
      std::vector<uint8_t> f(m, 1);
      agent.Observe(d0.data(), p0.data(), m, act.data(), zr.data(), nullptr, f.data(),
                    reset.data());
    }
    if (s * n >= vector_steps * n * 3 / 4) {
      fin += env.finished();
      succ += env.succeeded();
    }
    if (agent.env_steps() >= cfg.seed_steps) {
      if (!seeded) {
        agent.Update(cfg.seed_steps / 2);
        seeded = true;
      } else
        agent.Update(n * 3 / 4);
    }
  }
  // Evaluation: fresh episodes, eval mode.
  PointMassConfig ev = ec;
  ev.seed = 99;
  PointMassEnv eval_env(ev);
  int efin = 0, esucc = 0;
  while (efin < eval_episodes) {
    agent.Act(use_depth ? eval_env.depth().data() : nullptr, eval_env.prop().data(), n, true,
              act.data(), eval_env.first().data());
    eval_env.Step(act.data());
    efin += eval_env.finished();
    esucc += eval_env.succeeded();
  }
  return {fin ? double(succ) / fin : 0.0, double(esucc) / efin};
}

}  // namespace

TEST(AgentLearning, VisionAgentReachesGoalSeenOnlyInDepth) {
  const double t0 = iwm::ClockSeconds();
  const Result r = Train(true, 900, 64);
  std::printf("vision: train success (last quarter) %.3f, eval success %.3f, %.1f s\n",
              r.train_success, r.eval_success, iwm::ClockSeconds() - t0);
  EXPECT_GE(r.eval_success, 0.9);
}

TEST(AgentLearning, BlindAgentStaysNearChance) {
  const double t0 = iwm::ClockSeconds();
  const Result r = Train(false, 900, 64);
  std::printf("blind: train success (last quarter) %.3f, eval success %.3f, %.1f s\n",
              r.train_success, r.eval_success, iwm::ClockSeconds() - t0);
  EXPECT_LE(r.eval_success, 0.35);
}
