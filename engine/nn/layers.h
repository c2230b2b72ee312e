// Layers with the TD-MPC2 conventions (tdmpc2.md section 2): Linear (N(0, 0.02) weights,
// zero bias; zero-init option), Conv2d (PyTorch default uniform init, the encoder's
// ConvStack), LayerNorm, Mlp
// (TD-MPC2's mlp(): NormedLinear layers, linear -> dropout -> layer norm -> activation, as
// the world model's MlpBlock), and Ensemble (K identical Mlps evaluated as one batched op,
// outputs side by side).
// Every layer's Forward records onto the tape of its input Var: with a grad-enabled tape
// it is the training path, with SetGradEnabled(false) the allocation-free inference path.
// Parameter names follow PyTorch's state_dict of the same module (see parameter.h).
// Owner: nn. Threading: a layer is used by one thread at a time.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "nn/block.h"
#include "nn/conv_stack.h"
#include "nn/ops.h"
#include "nn/parameter.h"
#include "nn/tape.h"

namespace iwm {
class Rng;
}

namespace iwm::nn {

// How a forward pass runs.
struct Ctx {
  bool train = false;   // dropout on (train) or off (eval)
  Rng* rng = nullptr;   // dropout masks; required when train and a dropout p > 0
  bool frozen = false;  // record no gradient path into this layer's parameters
};

const char* ActName(Act a);
Act ActFromName(const std::string& name);  // "none", "mish", "relu", "tanh", "simnorm"
// act(layer norm of x in groups of `group` columns) with the activation fused into the norm's
// node (NormActOp; tanh is applied after it).
Var NormThenAct(Var x, Var gamma, Var beta, Act act, int64_t group);

class Module {
 public:
  virtual ~Module() = default;
  // The layer's forward pass (every layer below overrides it; the default throws).
  virtual Var Forward(Var x, const Ctx& ctx = {});
  // Appends this module's parameters named prefix + local name.
  virtual void CollectParameters(ParameterSet& out, const std::string& prefix) = 0;
  ParameterSet Parameters(const std::string& prefix = "");
  int64_t NumParameters();
};

enum class LinearInit { kNormal002, kZero, kTorchDefault };

// A one-layer MlpBlock (a plain Linear layer, nn/block.h) on a ParamStore of its own, run on
// the tape as one MlpBlockOp node, as Mlp is.
class Linear : public Module {
 public:
  Linear(int64_t in, int64_t out, Rng& rng, LinearInit init = LinearInit::kNormal002,
         bool bias = true);
  Var Forward(Var x, const Ctx& ctx = {}) override;
  void CollectParameters(ParameterSet& out, const std::string& prefix) override;
  int64_t in() const { return block_.in_dim(); }
  int64_t out() const { return block_.out_dim(); }
  bool has_bias() const { return block_.layers()[0].bias; }
  Parameter& weight() { return store_.param(0); }  // [out, in]
  Parameter& bias();                               // [out]; only with a bias

 private:
  ParamStore store_;
  MlpBlock block_;
};

// A stack of one convolution (nn/conv_stack.h, the world model's encoder block) on a
// ParamStore of its own, run on the tape as one ConvStackOp node for any input image size.
class Conv2d : public Module {
 public:
  // act: kNone or kRelu (fused into the op: TD-MPC2's conv -> ReLU in one pass).
  Conv2d(int in_channels, int out_channels, int kernel, int stride, Rng& rng, Act act = Act::kNone);
  // x: image batch with in_channels channels.
  Var Forward(Var x, const Ctx& ctx = {}) override;
  void CollectParameters(ParameterSet& out, const std::string& prefix) override;
  int in_channels() const { return in_c_; }
  int out_channels() const { return out_c_; }
  int kernel() const { return kernel_; }
  int stride() const { return stride_; }
  Act act() const { return act_; }
  Parameter& weight() { return store_.param(0); }  // [out, in, k, k]
  Parameter& bias() { return store_.param(1); }    // [out]

 private:
  int in_c_, out_c_, kernel_, stride_;
  Act act_;
  ParamStore store_;
  ConvStack stack_;
};

class LayerNorm : public Module {
 public:
  // dim features per group, `groups` groups side by side (ensembles): gamma [groups, dim].
  explicit LayerNorm(int64_t dim, int64_t groups = 1);
  Var Forward(Var x, const Ctx& ctx = {}) override;
  void CollectParameters(ParameterSet& out, const std::string& prefix) override;
  Parameter weight;  // [dim] or [groups, dim], init 1
  Parameter bias;    // init 0
  int64_t dim() const { return dim_; }

 private:
  int64_t dim_, groups_;
};

// TD-MPC2's mlp(in, hidden, out, act, dropout): hidden layers NormedLinear + Mish, dropout
// only on the first; the last layer a plain Linear when out_act is kNone, else
// NormedLinear(out_act) (Linear -> LN -> act, e.g. SimNorm). Names "0.weight",
// "0.ln.weight", ..., "<n>.weight" as in the PyTorch nn.Sequential.
struct MlpConfig {
  int64_t in = 0;
  std::vector<int64_t> hidden;
  int64_t out = 0;
  Act out_act = Act::kNone;
  float dropout = 0.0f;
  bool zero_init_output = false;  // zero the last layer's weight (reward and Q heads)
};

// It is the world model's own block (nn/block.h MlpBlock on a ParamStore of its own), run on
// the tape as one MlpBlockOp node; a tanh output is a Tanh op after it.
class Mlp : public Module {
 public:
  Mlp(const MlpConfig& config, Rng& rng);
  Var Forward(Var x, const Ctx& ctx = {}) override;
  void CollectParameters(ParameterSet& out, const std::string& prefix) override;
  const MlpConfig& config() const { return config_; }

 private:
  MlpConfig config_;
  ParamStore store_;
  MlpBlock block_;
};

// K independent Mlps of one config on one input [B, in]: K MlpBlocks (one MlpBlockOp each)
// whose outputs stand side by side, [B, K*out], member k in columns [k*out, (k+1)*out)
// (Member() slices it). Each member draws its own dropout mask. Parameters are stacked as in
// the official TD-MPC2 Ensemble: "0.weight" [K, out, in], "0.ln.weight" [K, out], ...; member
// k is initialised exactly like an Mlp built from rng.Split(k).
class Ensemble : public Module {
 public:
  Ensemble(int members, const MlpConfig& config, Rng& rng);
  Var Forward(Var x, const Ctx& ctx = {}) override;
  // Member k's output, [B, out], from a Forward result.
  Var Member(Var y, int k) const;
  void CollectParameters(ParameterSet& out, const std::string& prefix) override;
  int members() const { return k_; }
  const MlpConfig& config() const { return config_; }

 private:
  int k_;
  MlpConfig config_;
  ParamStore store_;
  std::vector<MlpBlock> blocks_;  // blocks_[k]: member k of the stacked parameters
  std::vector<Var> outs_;         // the members' outputs of a Forward call
};

}  // namespace iwm::nn
