// Updater: one TD-MPC2 gradient step exactly as tdmpc2.md section 4 (TD targets with the
// target Q pair minimum, latent rollout with rho weighting, consistency / reward / value
// losses and the termination BCE when episodic, global-norm clipping, model Adam with the
// encoder group at enc_lr_scale, then the policy step through the updated Q (dropout on) with
// the entropy computed directly as -A * gaussian log-prob, the running Q scale, and the Polyak
// target update). The model's losses and the policy objective are recorded on nn::Tapes of
// the world model's blocks (nn::MlpBlockOp, nn::ConvStackOp) and the nn ops, whose Backward
// forms every gradient.
// Every random draw of a step is an explicit UpdateNoise, drawn from an Rng by DrawNoise,
// so a step is a pure function of (state, batch, noise): this is what the golden test
// against PyTorch feeds in. All buffers are members sized on first use.
// Not thread-safe; splits its work over core's ThreadPool (nn/parallel.h).
#pragma once

#include <array>
#include <vector>

#include "agent/grad_reducer.h"
#include "agent/running_scale.h"
#include "agent/world_model.h"
#include "nn/optim.h"
#include "nn/tape.h"

namespace iwm {
class Rng;
}

namespace iwm::agent {

// A batch of B windows of H+1 steps, time-major.
struct UpdateBatch {
  std::vector<float> depth;   // (H+1) x B x S*S, network range (unshifted); empty if blind
  std::vector<float> prop;    // (H+1) x B x P
  std::vector<float> action;  // H x B x A
  std::vector<float> reward;  // H x B
  std::vector<float> term;    // H x B (0/1; used only when episodic)
  // The last prior_rows windows of every time slice come from the prior-data buffer (expert
  // rollouts): the policy step adds the behaviour-cloning term (bc_coef) on those rows.
  int prior_rows = 0;
};

struct UpdateNoise {
  std::vector<int32_t> shift;  // (H+1) x B x 2 (sx, sy) in [0, 2*pad]; empty: no shift
  std::vector<float> eps_td;   // H x B x A
  std::array<int, 2> td_pair{0, 1};
  std::array<Mat, 2> mask_td;  // H*B x M, only with dropout_in_eval (paper-era behaviour)
  std::vector<Mat> mask_val;   // K masks, (H*B) x M (empty matrices: no dropout)
  std::vector<float> eps_pi;   // (H+1) x B x A
  std::array<int, 2> pi_pair{0, 1};
  std::array<Mat, 2> mask_pi;  // (H+1)*B x M for the two chosen heads
};

struct UpdateStats {
  float consistency_loss = 0, reward_loss = 0, value_loss = 0, termination_loss = 0;
  float total_loss = 0, grad_norm = 0, pi_loss = 0, pi_grad_norm = 0;
  float pi_entropy = 0, pi_scaled_entropy = 0, pi_scale = 0, q_mean = 0, td_target_mean = 0;
  float bc_loss = 0;  // mean squared error of tanh(mu) to the prior data's actions (bc rows)
};

class Updater {
 public:
  explicit Updater(WorldModel& wm);

  // Draws all random inputs of one step.
  void DrawNoise(Rng& rng, UpdateNoise* noise) const;
  // One gradient step.
  UpdateStats Step(const UpdateBatch& batch, const UpdateNoise& noise);

  // Replaces the training knobs that need no new buffers (Agent::Reconfigure checks which).
  void set_config(const AgentConfig& cfg) { cfg_ = cfg; }
  nn::AdamMoments& model_adam() { return model_adam_; }
  nn::AdamMoments& pi_adam() { return pi_adam_; }
  RunningScale& scale() { return scale_; }
  // Pre-clip gradients of the last step (model, policy) — for tests.
  const std::vector<float>& last_model_grad() const { return last_model_grad_; }
  const std::vector<float>& last_pi_grad() const { return last_pi_grad_; }
  void set_keep_grads(bool k) { keep_grads_ = k; }
  // Data parallelism: gradients pass through reducer (not owned; nullptr: none) between the
  // backward pass and clipping + Adam, for the model and for the policy.
  void set_reducer(GradientReducer* reducer) { reducer_ = reducer; }
  GradientReducer* reducer() const { return reducer_; }

  // FLOPs (2 x MACs) of one step with this config (linear and conv layers).
  double Flops() const;

 private:
  float ClipAndStep(ParamStore& store, nn::AdamMoments& st, float eps, float lr_group1);
  nn::Var Depth(const UpdateBatch& b, const UpdateNoise& nz, int t0, int steps);
  void TdTargets(const UpdateBatch& b, const UpdateNoise& nz);
  // The model step on tape_, one function per loss of tdmpc2.md section 4 (update.cpp), each
  // returning its loss as a node of the tape; ModelLosses sums them and runs the backward.
  void ModelLosses(const UpdateBatch& b, const UpdateNoise& nz, UpdateStats* s);
  void RollOutLatents(const UpdateBatch& b, const UpdateNoise& nz);
  nn::Var ConsistencyLoss();
  nn::Var TwoHotLoss(nn::Var logits, nn::Var targets);
  nn::Var RewardLoss(const UpdateBatch& b);
  nn::Var ValueLoss(const UpdateNoise& nz);
  nn::Var TerminationLoss(const UpdateBatch& b);
  nn::Var BcEncoderLoss(const UpdateBatch& b);
  void PolicyStep(const UpdateBatch& b, const UpdateNoise& nz, UpdateStats* s);
  nn::Var BcPolicyLoss(const UpdateBatch& b, nn::Var mu, nn::Var w, UpdateStats* s);

  WorldModel& wm_;
  AgentConfig cfg_;
  nn::AdamMoments model_adam_, pi_adam_;
  RunningScale scale_;
  bool keep_grads_ = false;
  GradientReducer* reducer_ = nullptr;
  std::vector<float> last_model_grad_, last_pi_grad_;
  // scratch
  nn::Tape tape_;                // the model step (reused: no allocation once warm)
  nn::Var z_next_;               // H*B x L, sg[enc(o_{t+1})], recorded on tape_ without gradient
  std::vector<nn::Var> z_, x_;   // z_t (t = 0..H) and x_t = [z_t, a_t] (t < H) on tape_
  nn::Var heads_in_, rho_rows_;  // the x_t stacked (H*B rows); rho^t / (H B) per row
  MlpBlockCache pi_cache_, tq_cache_[2];  // TD targets
  nn::Tape pi_tape_;                      // the policy step (reused)
  std::vector<nn::AdamSpan> spans_;       // ClipAndStep's view of a store
  Mat a_td_, td_y_;
  std::vector<float> q_vals_, qmin_;
};

}  // namespace iwm::agent
