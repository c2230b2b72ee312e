// AgentConfig: every size and hyperparameter of the TD-MPC2 agent (tdmpc2.md section 1),
// with the presets "1M" and "5M" (tdmpc2.md 1.2) and strict JSON round-tripping (an unknown
// key is an error naming it). Owned by value; plain data, no threading concerns.
// Units: depth in metres (depth_min_m / depth_max_m define the network's input scaling).
#pragma once

#include <cstdint>
#include <string>

#include "core/json.h"

namespace iwm::agent {

struct AgentConfig {
  // ---- observation and action ----
  int action_dim = 6;
  int prop_dim = 24;
  bool use_depth = true;     // false: the blind model (no depth branch)
  int image_size = 96;       // square depth image, pixels
  float depth_min_m = 0.0f;  // depth is clipped to [min, max] and mapped linearly
  float depth_max_m = 1.0f;  //   to [-0.5, 0.5] (network input), see docs/agent.md
  int shift_pad = 3;         // DrQ shift augmentation in training (0 disables)
  // Proprioception standardised by running statistics of every observed entry (AutoMate's
  // PPO normalises its observations this way; TD-MPC2 feeds raw states): the network sees
  // clip((q - mean) / (std + 1e-4), +-obs_norm_clip). Off in the paper's presets.
  bool obs_norm = false;
  float obs_norm_clip = 10.0f;
  // ---- architecture ----
  std::string preset = "5M";
  int num_channels = 32;
  int enc_dim = 256;  // hidden width of h_prop and h_fuse
  int mlp_dim = 512;
  int latent_dim = 512;
  int num_q = 5;
  int simnorm_dim = 8;
  float dropout = 0.01f;
  bool dropout_in_eval =
      false;  // true: paper-era behaviour (Q dropout also in TD targets and planning)
  int num_bins = 101;
  float vmin = -10.0f, vmax = 10.0f;
  // ---- training ----
  int batch_size = 256;
  int horizon = 3;
  float lr = 3e-4f;
  float enc_lr_scale = 0.3f;
  float grad_clip_norm = 20.0f;
  float rho = 0.5f;
  float tau = 0.01f;
  float consistency_coef = 20.0f, reward_coef = 0.1f, value_coef = 0.1f, termination_coef = 1.0f;
  float entropy_coef = 1e-4f;
  float log_std_min = -10.0f, log_std_max = 2.0f;
  float discount = 0.95f;
  bool episodic = false;
  int64_t buffer_capacity = 1000000;  // transitions
  int64_t seed_steps = 1000;          // random actions while step <= seed_steps
  // Prior data (RLPD's symmetric sampling): transitions observed with prior = true (expert
  // rollouts, demonstrations) live in a buffer of their own, never evicted by online data;
  // while it can be sampled, each batch takes round(prior_ratio * batch_size) windows from it
  // and the rest from the online buffer (all of them while the online one cannot be sampled).
  float prior_ratio = 0.5f;
  int64_t prior_capacity = 200000;  // entries (pages are touched only when written)
  // Behaviour cloning of the prior data's actions in the policy step (TD3+BC / MoDem style):
  // bc_coef x squared error of tanh(mu) on the prior rows of each batch. 0: off (TD-MPC2).
  float bc_coef = 0.0f;
  bool bc_encoder = true;  // the BC term also trains the encoder (MoDem), not only pi
  // ---- planning ----
  bool mpc = true;       // plan with `planner` while training (false: the policy prior's
                         // sample, i.e. the "policy" planner)
  bool eval_mpc = true;  // ... and in evaluation (false: the policy prior's mean action)
  int iterations = 6;
  int num_samples = 512;
  int num_elites = 64;
  int num_pi_trajs = 24;
  float min_std = 0.05f, max_std = 2.0f;
  float temperature = 0.5f;
  // The planner acting while mpc (training) / eval_mpc (evaluation) is true: "mppi"
  // (TD-MPC2), "cem", "random" (random shooting) or "policy" (agent/planner.h).
  std::string planner = "mppi";
  // ---- misc ----
  uint64_t seed = 1;
  int threads = 0;  // 0: the global thread count

  // Derived.
  int DepthFeatureDim() const;  // num_channels * s4 * s4 after the conv stack
  int ConvOutSize(int layer) const;

  // Applies a preset ("1M" and "5M": TD-MPC2's sizes, everything else TD-MPC2's defaults;
  // "cpu": the measured CPU training preset of docs/results.md); throws on an unknown name.
  void ApplyPreset(const std::string& name);
  // Checks ranges; throws iwm::Error naming the key.
  void Validate() const;

  Json ToJson() const;
  // Starts from the preset named in j["preset"] (default 5M), then applies every key of j;
  // an unknown key is an error.
  static AgentConfig FromJson(const Json& j);
};

}  // namespace iwm::agent
