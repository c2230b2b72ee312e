// Agent: TD-MPC2 training state and its steps. Owns the world model, the updater (both
// Adam optimisers, running Q scale), the planner (warm-start means per env), the replay
// buffer, two RNG streams (acting, updating) and the counters.
//  - Act(obs, eval): seed-step uniform random actions while env_steps < seed_steps (unless
//    eval), else MPPI for all N envs in one planner call (or the policy prior if mpc=false).
//  - Observe(obs, action, reward, term, first): appends one entry per env to the buffer;
//    first[e] starts an episode of env e (its action/reward are ignored).
//  - Update(n): n gradient steps on sampled windows; returns the mean statistics.
//  - Save(dir) / Load(dir): the complete training state (docs/checkpoint-format.md);
//    a loaded agent continues bit-for-bit as the uninterrupted one (same thread count).
// Observations: depth in metres (n x S*S, row-major, NaN = no return = depth_max_m), prop
// n x prop_dim. Depth is quantised to 16-bit codes (replay_buffer.h) before the network
// sees it, in acting as in training. Not thread-safe; calls split their work over core's
// ThreadPool (agent/parallel.h, `threads` of the config).
#pragma once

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
  // first (optional, n flags): env e starts an episode now (no planner warm start); needed
  // when acting on episodes that are not observed (evaluation).
  void Act(const float* depth_m, const float* prop, int n, bool eval, float* actions,
           const uint8_t* first = nullptr);
  // envs: the env index of each of the n rows (nullptr: rows are envs 0..n-1).
  void Observe(const float* depth_m, const float* prop, int n, const float* action,
               const float* reward, const float* term, const uint8_t* first,
               const int* envs = nullptr);
  UpdateStats Update(int n);

  // Latents of n observations (no augmentation).
  void Encode(const float* depth_m, const float* prop, int n, Mat* z);

  void Save(const std::string& dir) const;
  static std::unique_ptr<Agent> Load(const std::string& dir);
  Json Info() const;

  WorldModel& model() { return *wm_; }
  Planner& planner() { return *planner_; }
  ReplayBuffer& buffer() { return *buffer_; }
  Updater& updater() { return *updater_; }
  Rng& act_rng() { return rng_act_; }
  int64_t env_steps() const { return env_steps_; }
  int64_t updates() const { return updates_; }
  int Threads() const;

  // Depth (metres) -> 16-bit codes -> network input; exposed for tests and the buffer.
  void DepthToCodes(const float* depth_m, int n, uint16_t* codes) const;
  void DepthToInput(const float* depth_m, int n, float* input) const;

 private:
  void CheckObs(const char* fname, const float* depth_m, const float* prop, int n) const;

  AgentConfig cfg_;
  std::unique_ptr<WorldModel> wm_;
  std::unique_ptr<Updater> updater_;
  std::unique_ptr<Planner> planner_;
  std::unique_ptr<ReplayBuffer> buffer_;
  Rng rng_act_, rng_update_;
  int64_t env_steps_ = 0, updates_ = 0, episodes_ = 0;
  std::vector<uint8_t> t0_;          // per env: the next Act starts an episode
  // scratch
  std::vector<uint16_t> codes_;
  std::vector<float> input_;
  EncCache enc_;
  Mat z_;
  MlpCache pi_c_;
  Mat a_;
  UpdateBatch batch_;
  UpdateNoise noise_;
};

}  // namespace iwm::agent
