// Optimisation: Adam with parameter groups (PyTorch's torch.optim.Adam, no weight decay,
// no amsgrad, bias correction per parameter step), global gradient-norm clipping
// (torch.nn.utils.clip_grad_norm_) and Polyak averaging of a parameter set.
// Owner: nn. Threading: call from the training thread (Step is one memory-bound pass per
// parameter, on the calling thread).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "nn/block.h"
#include "nn/parameter.h"
#include "nn/tensor.h"

namespace iwm::nn {

// Adam's state over a flat run of parameter elements: first and second moments, element for
// element, and the step count. The engine's one optimiser-state holder: nn::Adam keeps one
// over all its parameters (each slot an offset into it), the world model one per ParamStore
// (agent/update.h, moments laid out as the store); both step it through AdamStep below.
struct AdamMoments {
  FloatBuf m, v;
  int64_t step = 0;
  // n elements, zero moments (the elements already there keep theirs).
  void Resize(size_t n) {
    m.resize(n, 0.0f);
    v.resize(n, 0.0f);
  }
  size_t size() const { return m.size(); }
};

// n parameter elements stepped from moment element `first` with learning rate lr.
struct AdamSpan {
  float* value;
  const float* grad;
  size_t first;
  int64_t n;
  float lr;
};

// The engine's one Adam step (nn::Adam's and the world model's): counts the step, then
// updates every span from coef * grad (coef: the clipping factor, 1 for none) through the
// AdamUpdate kernel, in one pass over the moments split over the pool (element-wise, so any
// split gives the same bits). The bias corrections take the betas in double as given.
void AdamStep(AdamMoments& st, double beta1, double beta2, float eps, float coef,
              const std::vector<AdamSpan>& spans);

struct AdamConfig {
  float beta1 = 0.9f;
  float beta2 = 0.999f;
  float eps = 1e-8f;
};

class Adam {
 public:
  explicit Adam(const AdamConfig& config = {});

  // Adds a group; returns its index. A parameter may be in one group only.
  int AddGroup(const ParameterSet& params, float lr);
  void SetLr(int group, float lr);
  float lr(int group) const;
  int num_groups() const { return static_cast<int>(groups_.size()); }
  const AdamConfig& config() const { return config_; }

  // One update of every parameter from its grad (AdamStep; grads must be finite: a NaN or infinite
  // gradient throws "nn.adam: non-finite gradient in '<name>'" before anything changes).
  void Step();
  void ZeroGrad();
  int64_t steps() const { return moments_.step; }

  // The parameters in group order, each with its place in the moments (for checkpoints,
  // nn/checkpoint.h: slot s's moments are moments().m / .v from s.offset, as many as its
  // parameter has elements).
  struct Slot {
    Parameter* param;
    std::string name;  // full name in its group's set
    size_t offset;
  };
  const std::vector<Slot>& slots() const { return slots_; }
  AdamMoments& moments() { return moments_; }
  const AdamMoments& moments() const { return moments_; }
  void set_steps(int64_t s) { moments_.step = s; }

 private:
  struct Group {
    float lr;
    size_t first_slot, num_slots;
  };
  AdamConfig config_;
  std::vector<Group> groups_;
  std::vector<Slot> slots_;
  std::vector<AdamSpan> spans_;  // Step's view of the slots (kept: no allocation per step)
  AdamMoments moments_;
};

// The L2 norm over all gradients of the set.
float GradNorm(const ParameterSet& params);
// Scales every gradient by min(1, max_norm / (norm + 1e-6)); returns the norm before
// clipping (TD-MPC2 logs it).
float ClipGradNorm(const ParameterSet& params, float max_norm);
// target <- target + tau * (source - target), element-wise; sets must match in names and
// shapes (checked, "nn.polyak: ...").
void PolyakUpdate(const ParameterSet& target, const ParameterSet& source, float tau);

}  // namespace iwm::nn
