// Random shooting, registered as "random": one value estimate of num_samples candidate
// sequences per env (the first num_pi_trajs from the policy prior, the rest uniform in
// [-1, 1]) and the first action of the best one. No search, no warm start; iterations,
// num_elites, temperature and the std bounds are not used. A baseline for the searching
// planners, and the worked example of docs/agent.md, "Adding a planner".
#include <algorithm>

#include "agent/plan_rollout.h"
#include "agent/planner.h"

namespace iwm::agent {
namespace {

class RandomShootingPlanner final : public Planner {
 public:
  RandomShootingPlanner(WorldModel& wm, const AgentConfig& cfg) : cfg_(cfg), ro_(wm, cfg) {}

  const char* name() const override { return "random"; }
  void Resize(int n) override { ro_.Resize(n); }
  int num_envs() const override { return ro_.num_envs(); }

  void Plan(const Mat& z, const uint8_t*, bool, Rng& rng, float* out) override {
    const int n = ro_.Begin(z);
    const int A = cfg_.action_dim, S = cfg_.num_samples;
    ro_.DrawPriorTrajectories(z, rng);
    ro_.SampleUniform(rng);
    ro_.Evaluate(z, rng);
    for (int e = 0; e < n; ++e) {
      const int best = ro_.TopCandidates(e, 1)[0];
      std::copy_n(ro_.actions(0).row(e * S + best).data(), A, out + size_t(e) * A);
    }
  }

  double FlopsPerCall(int n) const override {
    return 2.0 * (ro_.PriorMacs(n) + ro_.EvaluateMacs(n));
  }

 private:
  AgentConfig cfg_;
  PlanRollout ro_;
};

}  // namespace

std::unique_ptr<Planner> NewRandomShootingPlanner(WorldModel& wm, const AgentConfig& cfg) {
  return std::make_unique<RandomShootingPlanner>(wm, cfg);
}

}  // namespace iwm::agent
