// Planner: MPPI in latent space (tdmpc2.md section 5) for N environments in one call.
// The N x num_samples candidate sequences are rolled out together: each horizon step is one
// batch of matrix products over all N*num_samples rows (dynamics, reward), then the policy
// and two random online Q heads at the final latent. Policy-prior trajectories occupy the
// first num_pi_trajs samples of each env and stay fixed across iterations; elites, softmax
// weights exp(temperature (V - Vmax)), std clamped to [min_std, max_std], warm start of the
// mean per env (shifted by one step unless the env starts an episode), and the final action
// drawn from the elite weights (+ std[0] noise unless eval). Episodic models mask rewards
// and the terminal value after the termination head predicts an end (sigmoid > 0.5). The 2-of-K Q pair is drawn once
// per iteration and shared by all envs of the call. Planning does not allocate once the
// buffers for a given N exist. Not thread-safe; splits its work over core's ThreadPool.
#pragma once

#include <vector>

#include "agent/world_model.h"

namespace iwm {
class Rng;
}

namespace iwm::agent {

// Optional fixed draws for a deterministic (golden) evaluation of candidate values.
struct PlanValueInputs {
  const float* actions = nullptr;   // H x (N*S) x A candidate actions
  const float* eps_final = nullptr; // (N*S) x A policy noise at z_H
  int pair[2] = {0, 1};
};

class Planner {
 public:
  explicit Planner(WorldModel& wm);
  // With planning knobs (samples, iterations, ...) other than the model's configuration;
  // the shapes (horizon, action and latent sizes) must be the model's.
  Planner(WorldModel& wm, const AgentConfig& cfg);

  // z: N x L latents; t0[e] != 0 starts an episode for env e (no warm start).
  // Writes N x A actions into out.
  void Plan(const Mat& z, const uint8_t* t0, bool eval, Rng& rng, float* out);

  // Values of N*S given candidate sequences from z (one MPPI value estimate): G (N*S).
  void EstimateValues(const Mat& z, const PlanValueInputs& in, std::vector<float>* values);

  // Warm-start means, per env H x A (for checkpoints).
  std::vector<float>& means() { return prev_mean_; }
  // Mean over envs and action dims of the first step's std after the last call's final
  // iteration (0 before any call): how wide the planner still searches.
  float last_std() const { return last_std_; }
  int num_envs() const { return n_env_; }
  void Resize(int n_env);
  double FlopsPerCall(int n_env) const;

 private:
  void Rollout(const Mat& z_env, int rows, const int pair[2], const float* eps_final);
  void SharedFirstLayer(const Mlp& m, MlpCache& c, const Mat& z_env, int rows);

  WorldModel& wm_;
  AgentConfig cfg_;
  int n_env_ = 0;
  std::vector<float> prev_mean_;          // N x H x A
  float last_std_ = 0.0f;
  std::vector<float> mean_, std_;         // N x H x A
  std::vector<Mat> acts_;                 // H of (N*S) x A
  std::vector<Mat> pi_acts_;              // H of (N*P) x A
  Mat hz_, z_, zp_, a_h_, eps_;
  MlpCache dyn_c_, rew_c_, q_c_, pi_c_, prior_pi_c_, prior_dyn_c_, term_c_;
  std::vector<float> alive_, values_, weights_, qtmp_, qtmp2_;
  std::vector<int> idx_;
  Rng* mask_rng_ = nullptr;   // set during Plan when dropout_in_eval
};

}  // namespace iwm::agent
