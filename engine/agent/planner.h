// Planner: what turns latents into actions when the agent acts, and the registry of
// planners by name (config key `planner`, default "mppi"). An implementation lives in one
// file (planner_<name>.cpp) and is registered by one line of IWM_PLANNERS in planner.cpp;
// docs/agent.md, "Adding a planner". Registered: "mppi" (TD-MPC2, tdmpc2.md section 5),
// "cem" (elite mean / std refit), "random" (random shooting), "policy" (the policy prior
// alone, also what mpc = false / eval_mpc = false act with). The sampling planners share
// the candidate buffers and the batched value estimate of PlanRollout (plan_rollout.h).
// A planner plans for N envs in one call and keeps per-env state (a warm start) only if it
// needs one; steady-state calls for a given N make no heap allocation. Not thread-safe;
// implementations split their work over core's ThreadPool.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "agent/world_model.h"

namespace iwm {
class Rng;
}

namespace iwm::agent {

class Planner {
 public:
  virtual ~Planner() = default;

  // The registered name ("mppi", "cem", ...).
  virtual const char* name() const = 0;
  // z: N x L latents; t0[e] != 0 starts an episode for env e (its warm start is dropped);
  // eval: no exploration noise. Writes N x A actions in [-1, 1] into out.
  virtual void Plan(const Mat& z, const uint8_t* t0, bool eval, Rng& rng, float* out) = 0;
  // Sizes the per-env state for n envs; a new n restarts every warm start.
  virtual void Resize(int n) = 0;
  virtual int num_envs() const = 0;
  // The state a checkpoint keeps: warm-start means, N x H x A (checkpoint tensor
  // planner.mean); nullptr for a planner without state.
  virtual std::vector<float>* warm_start() { return nullptr; }
  // Mean over envs and action dims of the first step's search std after the last call
  // (0 for planners that do not search): agent:info()'s plan_std.
  virtual float last_std() const { return 0.0f; }
  virtual double FlopsPerCall(int n_env) const = 0;
};

using PlannerFactory = std::unique_ptr<Planner> (*)(WorldModel& wm, const AgentConfig& cfg);

// The planner registered as name, built on wm with cfg's knobs (the shapes must be wm's);
// an unknown name is an error listing the registered ones.
std::unique_ptr<Planner> MakePlanner(const std::string& name, WorldModel& wm,
                                     const AgentConfig& cfg);
// The registered names, sorted.
std::vector<std::string> PlannerNames();
// "cem, mppi, policy, random": for error messages.
std::string PlannerNameList();
// z must have latent_dim columns (a named error for agent.planner:plan otherwise).
void CheckLatents(const Mat& z, int latent_dim);

}  // namespace iwm::agent
