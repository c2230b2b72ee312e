// Optimisation: Adam with parameter groups (PyTorch's torch.optim.Adam, no weight decay,
// no amsgrad, bias correction per parameter step), global gradient-norm clipping
// (torch.nn.utils.clip_grad_norm_) and Polyak averaging of a parameter set.
// Owner: nn. Threading: call from the training thread (Step is one memory-bound pass per
// parameter, on the calling thread).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "nn/parameter.h"
#include "nn/tensor.h"

namespace iwm::nn {

struct AdamConfig {
  float beta1 = 0.9f;
  float beta2 = 0.999f;
  float eps = 1e-8f;
};

class Adam {
 public:
  explicit Adam(const AdamConfig& config = {});

  // Adds a group; returns its index. A parameter may be in one group only.
  int AddGroup(const ParameterSet& params, float lr, const std::string& name = "");
  void SetLr(int group, float lr);
  float lr(int group) const;
  int num_groups() const { return static_cast<int>(groups_.size()); }
  const ParameterSet& group_params(int group) const;
  const std::string& group_name(int group) const;
  const AdamConfig& config() const { return config_; }

  // One update of every parameter from its grad (grads must be finite: a NaN or infinite
  // gradient throws "nn.adam: non-finite gradient in '<name>'" before anything changes).
  void Step();
  void ZeroGrad();
  int64_t steps() const { return steps_; }

  // Moments, for checkpoints (nn/checkpoint.h): m and v of parameter i of group g.
  struct Slot {
    Parameter* param;
    std::string name;  // full name in its group's set
    Tensor m, v;
  };
  std::vector<Slot>& slots() { return slots_; }
  const std::vector<Slot>& slots() const { return slots_; }
  void set_steps(int64_t s) { steps_ = s; }

 private:
  struct Group {
    ParameterSet params;
    float lr;
    std::string name;
    size_t first_slot, num_slots;
  };
  AdamConfig config_;
  std::vector<Group> groups_;
  std::vector<Slot> slots_;
  int64_t steps_ = 0;
};

// The L2 norm over all gradients of the set.
float GradNorm(const ParameterSet& params);
// Scales every gradient by min(1, max_norm / (norm + 1e-6)); returns the norm before
// clipping (TD-MPC2 logs it).
float ClipGradNorm(const ParameterSet& params, float max_norm);
// target <- target + tau * (source - target), element-wise; sets must match in names and
// shapes (checked, "nn.polyak: ...").
void PolyakUpdate(const ParameterSet& target, const ParameterSet& source, float tau);
// target <- source (same checks as PolyakUpdate).
void CopyParameters(const ParameterSet& target, const ParameterSet& source);

}  // namespace iwm::nn
