// The fused blocks the world model is made of, on flat parameter storage:
//  - ParamStore: one contiguous float buffer per set of parameters (values, gradients),
//    named as PyTorch's module tree names them; Adam, clipping, Polyak and checkpoints work
//    on the flat buffer.
//  - MlpBlock: TD-MPC2's mlp() (NormedLinear = Linear -> [Dropout] -> LayerNorm -> act, last
//    layer plain Linear or NormedLinear with an activation), weights [out, in] row-major. Its
//    forward and backward are a fixed schedule of the shared kernels (nn/kernels.h: the
//    products, NormActForward / NormActBackward), the same kernels the tape ops call, so
//    iwm.nn's Mlp and this block compute the same function.
//  - MlpBlockCache: the activations of one forward call, reused across calls of the same shape
//    (Eigen resize is a no-op for an unchanged shape, so steady-state calls do not allocate).
//  - MlpBlockOp: a whole MlpBlock as one op of the tape (iwm.nn's Mlp is an MlpBlock run
//    through it), so the tape and the world model run the same block code.
// A ParamStore's parameters are also nn::Parameters (views of its buffers, Parameter(i)), so
// the tape, Adam, clipping and checkpoints of parameter sets work on a store's memory.
// Matrices are row-major batch x features, float32. Threading: a forward/backward call may
// split its products (nn::Gemm) and row passes over core's ThreadPool (nn/parallel.h);
// distinct caches may be used from distinct threads.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <string>
#include <vector>

#include "nn/kernels.h"
#include "nn/parameter.h"
#include "nn/tape.h"

namespace iwm {
class Rng;
}

namespace iwm::nn {

using Vec = Eigen::VectorXf;
using VecMap = Eigen::Map<Vec>;
// 64-byte aligned storage: Eigen reductions over a Map peel to the first aligned element, so
// unaligned buffers would make results depend on heap addresses (and break bitwise resume).
using FloatBuf = std::vector<float, Eigen::aligned_allocator<float>>;

struct ParamInfo {
  std::string name;
  std::vector<int64_t> shape;
  size_t offset = 0, size = 0;  // offset is a multiple of 16 floats (64 bytes)
  int group = 0;                // optimiser parameter group (0: default lr, 1: encoder lr scale)
  int64_t view_rows = 1;        // rows of its Parameter view (the rest of the size its columns)
};

class ParamStore {
 public:
  ParamStore() = default;
  ParamStore(const ParamStore&) = delete;  // its Parameters are views of its buffers
  ParamStore& operator=(const ParamStore&) = delete;
  // Declares a parameter; returns its index. Call before Allocate(). view_rows: the rows of
  // its Parameter view (0: shape[0], a 1-D [n] as 1 x n).
  int Add(const std::string& name, std::vector<int64_t> shape, int group = 0,
          int64_t view_rows = 0);
  void Allocate();
  float* Value(int i) { return value_.data() + params_[i].offset; }
  float* Grad(int i) { return grad_.data() + params_[i].offset; }
  const std::vector<ParamInfo>& params() const { return params_; }
  size_t size() const { return total_; }
  FloatBuf& values() { return value_; }
  FloatBuf& grads() { return grad_; }
  const FloatBuf& values() const { return value_; }
  void ZeroGrad();
  int Find(const std::string& name) const;  // -1 if absent
  // Parameter i as views of its value and gradient (after Allocate; PyTorch shape [d0, ...]
  // laid out d0 x the rest, a 1-D [n] as 1 x n, as nn layers lay theirs out).
  Parameter& param(int i) { return views_[i]; }
  // Every parameter as views, named prefix + its name.
  ParameterSet Parameters(const std::string& prefix = "");

 private:
  std::vector<ParamInfo> params_;
  std::vector<Parameter> views_;
  FloatBuf value_, grad_;
  size_t total_ = 0;
};

struct LayerSpec {
  int in = 0, out = 0;
  bool ln = true;  // NormedLinear (Linear + LayerNorm) or plain Linear
  Act act = Act::kMish;
  bool bias = true;  // false: no bias parameter (iwm.nn's Linear{bias = false})
};

struct MlpBlockCache {
  static constexpr int kMaxLayers = 16;
  std::vector<Mat> a;             // a[0] input, a[i+1] output of layer i
  std::vector<Mat> u;             // post-LayerNorm pre-activation (Mish layers)
  std::vector<Mat> e;             // exp(min(u, 20)) (Mish layers)
  std::vector<Mat> xhat;          // normalised linear output
  std::vector<Vec> rstd;          // 1/sqrt(var + eps) per row
  Mat mask;                       // dropout mask of layer 0 (scaled keep mask), empty if none
  const Mat* ext_mask = nullptr;  // if set, the mask used instead of `mask` (not copied)
  const Mat& Mask() const { return ext_mask ? *ext_mask : mask; }
  std::vector<Mat> d;  // backward: d[i] the gradient at layer i's output
  // The input matrix, shaped n x in (reused).
  Mat& Input(int n, int in);
  // Or an input read in place: n rows of the block's in_dim floats at x, which must stay
  // unchanged until the backward (a tape node's value).
  void External(const float* x, int n);
  const float* ext_in = nullptr;
  int ext_rows = 0;
  // If set, the last layer writes its output there (rows x out, row-major) instead of into
  // a.back(), and the backward reads it there (a tape node's value; not with layer0_done).
  float* ext_out = nullptr;
  const float* In(size_t i) const { return i == 0 && ext_in ? ext_in : a[i].data(); }
  int rows() const { return ext_in ? ext_rows : int(a[0].rows()); }
  // Sizes the per-layer vectors for a block of `layers` layers.
  void Reserve(size_t layers);
};

class MlpBlock {
 public:
  MlpBlock() = default;
  // Declares parameters named prefix + "<layer>.weight", ".bias", ".ln.weight", ".ln.bias".
  // With members = K > 1 each is stacked for K blocks of these layers (weight [K, out, in],
  // the others [K, out], as the official TD-MPC2 Ensemble); Member(k) is block k of them.
  void Create(ParamStore* store, const std::string& prefix, std::vector<LayerSpec> layers,
              int simnorm_dim, int group = 0, int members = 1);
  MlpBlock Member(int k) const;
  float* weight(size_t layer) const;  // this block's (member's) weight of a layer
  // Weights ~ N(0, 0.02) (bias 0, LN 1/0); if zero_last the last weight is zeroed.
  void Init(Rng& rng, bool zero_last);

  // Forward from cache.a[0]. If use_mask, cache.Mask() (n x out0) multiplies layer 0's
  // linear output (dropout). Returns the output (cache.a[layers]; unset with ext_out).
  // With layer0_done the caller has already written layer 0's linear output (W x + b,
  // n x out0) into Layer0Output(c, n); cache.a[0] is then not read.
  const Mat& Forward(MlpBlockCache& c, bool use_mask = false, bool layer0_done = false) const;
  Mat& Layer0Output(MlpBlockCache& c, int n) const;
  // Backward of dy (n x out). Accumulates parameter gradients if param_grads; with dx
  // non-null writes the input gradient there (rows ldx apart; add: adds to what is there).
  // With dx_col0 > 0 only the input-gradient columns [dx_col0, in) are formed (dx points at
  // column dx_col0); each is the same product as in the full dx.
  void Backward(MlpBlockCache& c, const Eigen::Ref<const Mat>& dy, bool param_grads,
                float* dx = nullptr, int ldx = 0, bool add = false, bool use_mask = false,
                int dx_col0 = 0);

  int in_dim() const { return layers_.front().in; }
  int out_dim() const { return layers_.back().out; }
  int first_out() const { return layers_.front().out; }
  const std::vector<LayerSpec>& layers() const { return layers_; }
  int64_t Macs() const;  // multiply-accumulates per sample (linear layers)
  // Parameter indices of layer i: weight, bias, ln weight, ln bias (-1 when absent).
  struct Ids {
    int w = -1, b = -1, g = -1, beta = -1;
  };
  const std::vector<Ids>& ids() const { return ids_; }
  ParamStore* store() const { return store_; }

 private:
  NormAct NormSpec(size_t i, int64_t rows) const;  // layer i's LayerNorm + activation
  // Parameter id's value / gradient for this member (per_member: its elements per member).
  float* V(int id, int64_t per_member) const { return store_->Value(id) + member_ * per_member; }
  float* G(int id, int64_t per_member) const { return store_->Grad(id) + member_ * per_member; }

  ParamStore* store_ = nullptr;
  std::vector<LayerSpec> layers_;
  std::vector<Ids> ids_;
  int simnorm_dim_ = 8;
  int members_ = 1, member_ = 0;
};

// Fills m (rows x cols) with an inverted-dropout keep mask (nn/kernels.h DropoutMask).
void DropoutMask(Rng& rng, float p, Mat* m);

// block's forward on the tape of x (rows x block.in_dim()) as one node; its backward is
// block.Backward from the activations the node keeps, and adds into the block's parameter
// gradients (its store's grads) when param_grads. Layer 0's dropout mask: *mask (rows x
// block.first_out(), read in place: it must live until the backward) or, with rng, drawn
// (DropoutMask, probability p); none if both are null. The block must outlive the
// recording. When x is a Concat, the input-gradient columns of its leading parts that need
// no gradient are not formed (the op adds nothing there, nothing reads them; the policy
// step's [sg[z], a]).
Var MlpBlockOp(MlpBlock& block, Var x, bool param_grads, const Mat* mask = nullptr,
               Rng* rng = nullptr, float p = 0.0f);

}  // namespace iwm::nn
