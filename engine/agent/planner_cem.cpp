// The cross-entropy method in latent space (PETS, TD-MPC1 without momentum), registered as
// "cem". Candidates, policy-prior trajectories, warm start and value estimate are MPPI's
// (GaussianSearchPlanner, PlanRollout); what differs is what CEM makes of the values:
//  - refit: the new mean and std are the plain mean and std of the num_elites best
//    candidates (every elite counts the same), where MPPI weights them by
//    exp(temperature (V - Vmax)); temperature is not used;
//  - action: the first step of the final mean (+ std[0] noise unless eval), where MPPI
//    draws one elite from its weights and takes that elite's first action.
// So CEM keeps searching around the elite set's centre, and its eval action is a
// deterministic function of the values; MPPI leans towards the best few candidates.
#include <algorithm>
#include <vector>

#include "agent/plan_rollout.h"
#include "core/rng.h"

namespace iwm::agent {
namespace {

class CemPlanner final : public GaussianSearchPlanner {
 public:
  CemPlanner(WorldModel& wm, const AgentConfig& cfg)
      : GaussianSearchPlanner(wm, cfg), weights_(cfg.num_elites, 1.0f / float(cfg.num_elites)) {}
  const char* name() const override { return "cem"; }

 private:
  // Mean and std of env e's elites, each weighing 1 / num_elites; after the last iteration
  // the action is the mean's first step.
  void Refit(int e, bool last, bool eval, Rng& rng, float* out) override {
    const int A = cfg_.action_dim;
    ro_.RefitSearch(e, ro_.TopCandidates(e, cfg_.num_elites), weights_.data(), cfg_.num_elites);
    if (!last) return;
    const float* m0 = ro_.search_mean(e);
    const float* sd0 = ro_.search_std(e);
    for (int j = 0; j < A; ++j) {
      const float a = eval ? m0[j] : m0[j] + sd0[j] * rng.NormalF();
      out[size_t(e) * A + j] = std::clamp(a, -1.0f, 1.0f);
    }
  }

  const std::vector<float> weights_;  // uniform over the elites
};

}  // namespace

std::unique_ptr<Planner> NewCemPlanner(WorldModel& wm, const AgentConfig& cfg) {
  return std::make_unique<CemPlanner>(wm, cfg);
}

}  // namespace iwm::agent
