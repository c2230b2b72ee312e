// WorldModel: the TD-MPC2 networks (tdmpc2.md section 2) with our fused encoder
//   z = h_fuse(h_depth(x) + h_prop(q))   (each ends in SimNorm; sum in the F-dim space)
// plus dynamics d(z,a), reward R(z,a), a Q ensemble Q_k(z,a) (dropout on the first layer),
// its Polyak target copy, the policy prior pi(z) -> (mu, raw log std), and with episodic
// the termination head T(z) -> logit (tdmpc2.md 2.2).
// The blind model is the same class with use_depth = false: z = h_fuse(h_prop(q)).
// Parameters live in three ParamStores: model (encoder [lr group 1], dynamics, reward, Q),
// policy, target Q; names follow the PyTorch module tree (docs/checkpoint-format.md).
// Inference helpers below use caller-owned caches (no allocation once shapes are warm).
// Not thread-safe: one caller at a time (calls split work over core's ThreadPool).
#pragma once

#include <array>
#include <vector>

#include "agent/config.h"
#include "nn/block.h"
#include "nn/conv_stack.h"
#include "nn/parallel.h"
#include "nn/two_hot.h"

namespace iwm::agent {

// The nn names the agent uses most; the rest it calls by their nn:: names.
using nn::Act;
using nn::Mat;
using nn::MlpBlock;
using nn::MlpBlockCache;
using nn::ParamStore;
using nn::ThreadScope;

class WorldModel {
 public:
  explicit WorldModel(const AgentConfig& cfg);
  WorldModel(const WorldModel&) = delete;
  WorldModel& operator=(const WorldModel&) = delete;

  // Initialises every parameter as tdmpc2.md 2.5 (target Q = copy of Q).
  void Init(uint64_t seed);

  const AgentConfig& cfg() const { return cfg_; }
  nn::TwoHotSpec two_hot() const { return {cfg_.num_bins, cfg_.vmin, cfg_.vmax}; }
  int latent() const { return cfg_.latent_dim; }
  int feat() const { return feat_; }
  int64_t NumLearnable() const;  // model + policy parameters (without alignment padding)
  int64_t EncoderMacs() const;   // per observation

  // The encoder on a tape: depth (n x image_size^2 images in network range, already
  // shifted; an invalid Var when blind) and prop (n x prop_dim) -> z (n x latent). On a
  // grad-enabled tape (the model step, agent/update.cpp) Tape::Backward adds into every
  // encoder parameter's gradient; on a grad-disabled one it is the inference path (acting,
  // the TD targets' sg[enc(o_{t+1})]).
  nn::Var Encode(nn::Var depth, nn::Var prop);

  // Policy read-out: out is n x 2A from pi; eps n x A. Writes a = tanh(mu + sigma*eps)
  // and (optionally) log sigma.
  void PolicySample(const Mat& out, const float* eps, Mat* a, Mat* log_std) const;

  // Latent rollout for experiments (agent.model:rollout, Lua planners): from z (n x latent)
  // through actions[t] (n x action_dim each), the latents z_0..z_T and the decoded rewards
  // r_0..r_{T-1} (n each). Allocates; the planners use their own batched path.
  struct Rollout {
    std::vector<Mat> latents;
    std::vector<std::vector<float>> rewards;
  };
  Rollout RollOut(const Mat& z, const std::vector<Mat>& actions);

  ParamStore& model() { return model_; }
  ParamStore& policy() { return policy_; }
  ParamStore& target() { return target_; }
  nn::ConvStack& depth() { return depth_; }
  MlpBlock& prop() { return prop_; }
  MlpBlock& fuse() { return fuse_; }
  MlpBlock& dynamics() { return dyn_; }
  MlpBlock& reward() { return rew_; }
  MlpBlock& q(int k) { return q_[k]; }
  MlpBlock& target_q(int k) { return tq_[k]; }
  MlpBlock& pi() { return pi_; }
  // Termination head [z] -> 1 logit; exists only when cfg.episodic.
  bool has_termination() const { return cfg_.episodic; }
  MlpBlock& termination() { return term_; }
  // Range of the Q ensemble inside model().values() (mirrors target().values()).
  size_t q_offset() const { return q_offset_; }
  size_t encoder_size() const { return enc_size_; }

  // Fills x (n x (L + A)) with [z, a].
  static void Concat(const Mat& z, const Mat& a, Mat* x);
  // Two distinct Q heads of K: the first two entries of a uniform random permutation.
  static void DrawQPair(Rng& rng, int K, int* pair);

 private:
  AgentConfig cfg_;
  int feat_ = 0;
  ParamStore model_, policy_, target_;
  nn::ConvStack depth_;
  MlpBlock prop_, fuse_, dyn_, rew_, pi_, term_;
  std::vector<MlpBlock> q_, tq_;
  size_t q_offset_ = 0, enc_size_ = 0;
};

}  // namespace iwm::agent
