// Agent: TD-MPC2 training state and its steps. Owns the world model, the updater (both
// Adam optimisers, running Q scale), the planner (warm-start means per env), the replay
// buffer, two RNG streams (acting, updating) and the counters.
//  - Act(obs, eval): seed-step uniform random actions while env_steps < seed_steps (unless
//    eval), else the configured planner (config planner, default MPPI) for all N envs in one
//    call (or the policy prior, the "policy" planner, if mpc=false; in evaluation eval_mpc
//    decides). A planner given to Act (agent:act's Lua planner) plans instead, seed steps
//    included.
//  - Observe(obs, action, reward, term, first): appends one entry per env to the buffer;
//    first[e] starts an episode of env e (its action/reward are ignored). With prior =
//    true the entries go to the prior-data buffer (expert rollouts, demonstrations: RLPD's
//    symmetric sampling, config prior_ratio) and count no env steps.
//  - Update(n): n gradient steps on sampled windows; returns the mean statistics.
//  - Save(dir) / Load(dir): the complete training state (docs/checkpoint-format.md), the
//    folder replaced as a whole and every value validated on load; a loaded agent continues
//    bit-for-bit as the uninterrupted one (same thread count). Save(dir, false) writes the weights
//    and config only (a shipped policy: no optimiser, buffers or target copy); Load of such a
//    directory gives an agent that acts and can train on from fresh optimiser moments.
//  - obs_norm: the proprioception is standardised by running statistics of every observed
//    entry (online and prior), kept in the checkpoint. Data-parallel copies (SetReducer)
//    merge the entries all copies observed since the last update at the start of each
//    Update, so every copy normalises with the same statistics of all copies' data.
// Observations: depth in metres (n x S*S, row-major; 0 = the camera's invalid value, as a
// D435 writes it, and NaN both mean no return and read as depth_max_m), prop
// n x prop_dim. Depth is quantised to 16-bit codes (replay_buffer.h) before the network
// sees it, in acting as in training. Not thread-safe; calls split their work over core's
// ThreadPool (nn/parallel.h, `threads` of the config).
#pragma once

#include <map>
#include <memory>
#include <string>

#include "agent/planner.h"
#include "agent/replay_buffer.h"
#include "agent/update.h"
#include "core/rng.h"

namespace iwm::agent {

class Agent {
 public:
  explicit Agent(const AgentConfig& cfg);

  const AgentConfig& cfg() const { return cfg_; }
  // Changes knobs of a live agent (for a loaded checkpoint or a schedule): the planner's
  // (mpc, eval_mpc, iterations, num_samples, num_elites, num_pi_trajs, temperature, min_std,
  // max_std, planner: the warm starts restart) and bc_coef, prior_ratio, lr, entropy_coef,
  // seed_steps, threads. Any other key is an error naming it (shapes cannot change).
  void Reconfigure(const Json& changes);
  // first (optional, n flags): env e starts an episode now (no planner warm start); needed
  // when acting on episodes that are not observed (evaluation).
  // planner (optional): plans this call in place of the configured one (seed steps too).
  void Act(const float* depth_m, const float* prop, int n, bool eval, float* actions,
           const uint8_t* first = nullptr, Planner* planner = nullptr);
  // envs: the env index of each of the n rows (nullptr: rows are envs 0..n-1).
  void Observe(const float* depth_m, const float* prop, int n, const float* action,
               const float* reward, const float* term, const uint8_t* first,
               const int* envs = nullptr, bool prior = false);
  UpdateStats Update(int n);

  // Latents of n observations (no augmentation).
  void Encode(const float* depth_m, const float* prop, int n, Mat* z);

  // Save replaces dir as a whole (core/dir_commit.h); files: more files written into the
  // same commit, name -> bytes (train.checkpoint's lua_state.json).
  void Save(const std::string& dir, bool training_state = true,
            const std::map<std::string, std::string>& files = {}) const;
  static std::unique_ptr<Agent> Load(const std::string& dir);
  Json Info() const;

  WorldModel& model() { return *wm_; }
  Planner& planner() { return *planner_; }
  ReplayBuffer& buffer() { return *buffer_; }
  ReplayBuffer* prior_buffer() { return prior_.get(); }  // nullptr until prior data arrives
  Updater& updater() { return *updater_; }
  // Makes this agent one of several data-parallel copies (grad_reducer.h; nullptr: alone
  // again): each update averages the gradients and the Q scale's batch range through
  // reducer, and merges the observation statistics (obs_norm) of every copy.
  void SetReducer(GradientReducer* reducer);
  Rng& act_rng() { return rng_act_; }
  int64_t env_steps() const { return env_steps_; }
  int64_t updates() const { return updates_; }
  int Threads() const;

  // Depth (metres) -> 16-bit codes -> network input; exposed for tests and the buffer.
  void DepthToCodes(const float* depth_m, int n, uint16_t* codes) const;
  void DepthToInput(const float* depth_m, int n, float* input) const;
  // The network's proprioception input (obs_norm: standardised; else a copy), n x prop_dim.
  void PropToInput(const float* prop, int n, float* input) const;
  // Running statistics of the proprioception (obs_norm): entries seen, mean and std.
  int64_t prop_count() const { return prop_n_; }
  std::vector<double> prop_mean() const { return prop_mean_; }
  std::vector<double> prop_std() const;

 private:
  void CheckObs(const char* fname, const float* depth_m, const float* prop, int n) const;
  void AddPropStats(const float* prop, int n);
  // Checkpoints (agent_checkpoint.cpp).
  void WriteCheckpoint(const std::string& dir, bool training_state) const;
  void RestoreTrainState(const std::string& path, const JsonFields& f);
  Json PropStatsJson() const;
  void RestorePropStats(const JsonFields& f);
  void NormalizeRows(float* prop, int rows) const;
  void SyncPropStats();

  AgentConfig cfg_;
  std::unique_ptr<WorldModel> wm_;
  std::unique_ptr<Updater> updater_;
  std::unique_ptr<Planner> planner_;
  std::unique_ptr<Planner> policy_;  // acts while mpc / eval_mpc is false
  std::unique_ptr<ReplayBuffer> buffer_;
  std::unique_ptr<ReplayBuffer> prior_;
  int64_t prop_n_ = 0;  // obs_norm statistics (Welford)
  std::vector<double> prop_mean_, prop_m2_;
  // Data-parallel copies: the statistics at the last merge (all copies' data) and this
  // copy's entries since then; prop_* is their merge, as this copy sees it.
  struct Moments {
    int64_t n = 0;
    std::vector<double> mean, m2;
  };
  bool sync_stats_ = false;
  Moments synced_, pending_;
  std::vector<double> sync_sums_;  // SyncPropStats' scratch
  Rng rng_act_, rng_update_;
  int64_t env_steps_ = 0, updates_ = 0, episodes_ = 0;
  std::vector<uint8_t> t0_;  // per env: the next Act starts an episode
  // scratch
  std::vector<uint16_t> codes_;
  nn::Tape enc_tape_;  // Encode's inference recording
  Mat z_;
  UpdateBatch batch_;
  UpdateNoise noise_;
};

}  // namespace iwm::agent
