// PlanRollout: the candidate action sequences of the sampling planners (MPPI, CEM, random
// shooting) and their batched value estimate in latent space (tdmpc2.md section 5), shared
// so that a planner only decides how to draw candidates and what to make of their values.
// For N envs x S = num_samples candidates, each horizon step of a value estimate is one
// batch of matrix products over all N*S rows (dynamics, reward), then the policy and two
// random online Q heads at the final latent. The first P = num_pi_trajs candidates of each
// env can be policy-prior trajectories (fixed for a call). Episodic models mask rewards
// and the terminal value after the termination head predicts an end (sigmoid > 0.5).
// The Gaussian search state (mean, std, warm-start means per env) lives here too, for the
// planners that search with one. Owned by its planner; buffers are sized once per N, so
// steady-state calls do not allocate. Not thread-safe.
#pragma once

#include <vector>

#include "agent/planner.h"
#include "agent/world_model.h"

namespace iwm {
class Rng;
}

namespace iwm::agent {

// Optional fixed draws for a deterministic (golden) evaluation of candidate values.
struct PlanValueInputs {
  const float* actions = nullptr;    // H x (N*S) x A candidate actions
  const float* eps_final = nullptr;  // (N*S) x A policy noise at z_H
  int pair[2] = {0, 1};
};

class PlanRollout {
 public:
  // cfg: the planning knobs (samples, iterations, ...); its shapes must be wm's.
  PlanRollout(WorldModel& wm, const AgentConfig& cfg);

  // Sizes every buffer for n envs; a new n zeroes the warm-start means.
  void Resize(int n);
  // Checks z (N x latent_dim) and sizes for its N envs; returns N.
  int Begin(const Mat& z);
  int num_envs() const { return n_env_; }

  // Policy-prior trajectories from z (N*P rows): a_t ~ pi(z_t), z_{t+1} = d(z_t, a_t).
  void DrawPriorTrajectories(const Mat& z, Rng& rng);
  // Starts a Gaussian search: mean = the previous call's mean shifted by one step (zero for
  // envs with t0[e] set), std = max_std, the prior trajectories in candidates 0..P-1.
  void StartSearch(const uint8_t* t0);
  // Candidates P..S-1 of every env: clamp(mean + std eps, -1, 1) per step and dim.
  void SampleGaussian(Rng& rng);
  // Without a search: the prior trajectories in candidates 0..P-1, uniform in [-1, 1] for
  // candidates P..S-1.
  void SampleUniform(Rng& rng);
  // Values of all N*S candidates from z with fresh draws: the policy noise at z_H, one
  // 2-of-K Q pair shared by every env, Q dropout masks when dropout_in_eval.
  void Evaluate(const Mat& z, Rng& rng);
  // The same with given draws (golden tests): values (N*S).
  void EstimateValues(const Mat& z, const PlanValueInputs& in, std::vector<float>* values);
  // Indices of env e's best k candidates by value, best first (ties: lower index first);
  // valid until the next call.
  const int* TopCandidates(int e, int k);
  // New search mean and std of env e, per step and action dim: the w-weighted mean and std
  // of its k candidates idx[0..k) (w sums to 1), the std clamped to [min_std, max_std].
  void RefitSearch(int e, const int* idx, const float* w, int k);
  // Ends a search: keeps the means for the next call's warm start and the first step's
  // std for last_std().
  void FinishSearch();

  // Candidate actions of step t, (N*S) x A (row e*S + s: candidate s of env e).
  const Mat& actions(int t) const { return acts_[t]; }
  const float* values(int e) const { return values_.data() + size_t(e) * cfg_.num_samples; }
  // Search state, per env H x A each.
  float* search_mean(int e) { return mean_.data() + size_t(e) * cfg_.horizon * cfg_.action_dim; }
  float* search_std(int e) { return std_.data() + size_t(e) * cfg_.horizon * cfg_.action_dim; }
  std::vector<float>& warm_means() { return prev_mean_; }
  float last_std() const { return last_std_; }

  // Multiply-adds of DrawPriorTrajectories and of one Evaluate for n envs.
  double PriorMacs(int n) const;
  double EvaluateMacs(int n) const;

 private:
  void Rollout(const Mat& z_env, int rows, const int pair[2], const float* eps_final);
  void SharedFirstLayer(const MlpBlock& m, MlpBlockCache& c, const Mat& z_env, int rows);

  WorldModel& wm_;
  AgentConfig cfg_;
  int n_env_ = 0;
  std::vector<float> prev_mean_;  // N x H x A
  float last_std_ = 0.0f;
  std::vector<float> mean_, std_;  // N x H x A
  std::vector<Mat> acts_;          // H of (N*S) x A
  std::vector<Mat> pi_acts_;       // H of (N*P) x A
  Mat hz_, z_, zp_, a_h_, eps_;
  MlpBlockCache dyn_c_, rew_c_, q_c_, pi_c_, prior_pi_c_, prior_dyn_c_, term_c_;
  std::vector<float> alive_, values_, qtmp_, qtmp2_;
  std::vector<int> idx_;
  Rng* mask_rng_ = nullptr;  // set during Evaluate when dropout_in_eval
};

// A planner that searches with a Gaussian over action sequences (MPPI, CEM): per call the
// policy-prior trajectories, a warm-started mean and std = max_std, then `iterations`
// rounds of Gaussian candidates, one value estimate and Refit of every env; Refit of the
// last round also writes the env's action. Warm-start means are its checkpoint state.
class GaussianSearchPlanner : public Planner {
 public:
  GaussianSearchPlanner(WorldModel& wm, const AgentConfig& cfg) : cfg_(cfg), ro_(wm, cfg) {}

  void Plan(const Mat& z, const uint8_t* t0, bool eval, Rng& rng, float* out) final;
  void Resize(int n) override { ro_.Resize(n); }
  int num_envs() const override { return ro_.num_envs(); }
  std::vector<float>* warm_start() override { return &ro_.warm_means(); }
  float last_std() const override { return ro_.last_std(); }
  double FlopsPerCall(int n) const override;

 protected:
  // New mean and std of env e (ro_.search_mean / search_std) from the candidates' values;
  // when last, also env e's action into out + e * action_dim.
  virtual void Refit(int e, bool last, bool eval, Rng& rng, float* out) = 0;

  AgentConfig cfg_;
  PlanRollout ro_;
};

}  // namespace iwm::agent
