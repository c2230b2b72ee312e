// MPPI in latent space, TD-MPC2's planner (tdmpc2.md section 5), registered as "mppi": the
// policy-prior trajectories fixed in the first num_pi_trajs candidates of each env, Gaussian
// candidates around a mean warm-started from the previous call (shifted by one step unless
// the env starts an episode), `iterations` rounds of: value estimate, top num_elites, softmax
// weights exp(temperature (V - Vmax)), weighted mean and std (clamped to [min_std,
// max_std]); the action is the first step of an elite drawn from the weights (+ std[0]
// noise unless eval). The 2-of-K Q pair is drawn once per iteration and shared by all envs
// of the call (the official planner draws per call for its one env).
#include <algorithm>
#include <cmath>

#include "agent/plan_rollout.h"
#include "core/rng.h"

namespace iwm::agent {
namespace {

class MppiPlanner final : public GaussianSearchPlanner {
 public:
  MppiPlanner(WorldModel& wm, const AgentConfig& cfg)
      : GaussianSearchPlanner(wm, cfg), weights_(cfg.num_elites) {}
  const char* name() const override { return "mppi"; }

 private:
  // Elites of env e, their softmax weights, the new mean and std; after the last
  // iteration also the action (an elite drawn from the weights).
  void Refit(int e, bool last, bool eval, Rng& rng, float* out) override {
    const int A = cfg_.action_dim, S = cfg_.num_samples, E = cfg_.num_elites;
    const float* v = ro_.values(e);
    const int* idx = ro_.TopCandidates(e, E);
    const float vmax = v[idx[0]];
    float* w = weights_.data();
    float wsum = 0.0f;
    for (int k = 0; k < E; ++k) {
      w[k] = std::exp(cfg_.temperature * (v[idx[k]] - vmax));
      wsum += w[k];
    }
    for (int k = 0; k < E; ++k) w[k] /= (wsum + 1e-9f);
    ro_.RefitSearch(e, idx, w, E);
    if (!last) return;
    // Categorical draw over elites (inverse CDF on the normalised weights).
    const float u = rng.UniformF();
    float c = 0.0f;
    int pick = E - 1;
    for (int k = 0; k < E; ++k) {
      c += w[k];
      if (u < c) {
        pick = k;
        break;
      }
    }
    const float* a0 = ro_.actions(0).row(e * S + idx[pick]).data();
    const float* sd0 = ro_.search_std(e);
    for (int j = 0; j < A; ++j) {
      float a = a0[j];
      if (!eval) a += sd0[j] * rng.NormalF();
      out[size_t(e) * A + j] = std::clamp(a, -1.0f, 1.0f);
    }
  }

  std::vector<float> weights_;  // of one env's elites
};

}  // namespace

std::unique_ptr<Planner> NewMppiPlanner(WorldModel& wm, const AgentConfig& cfg) {
  return std::make_unique<MppiPlanner>(wm, cfg);
}

}  // namespace iwm::agent
