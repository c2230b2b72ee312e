// ConvStack: a chain of 2-D convolutions (no padding) run as one block, the engine's one
// conv driver. Its two users:
//  - h_depth, the TD-MPC2 image encoder on one depth channel (Encoder()):
//      Conv(1->C,k7,s2) ReLU Conv(C->C,k5,s2) ReLU Conv(C->C,k3,s2) ReLU Conv(C->C,k3,s1)
//      -> flatten in PyTorch's (C, H, W) order -> SimNorm;
//  - iwm.nn's Conv2d layer, a stack of one convolution (nn/layers.h).
// Each convolution is a ConvLayer (conv_layer.h: direct NHWC kernels when channels % 16 == 0,
// Winograd for k5 s2 layers, otherwise im2col + GEMM), run on chunks of images in parallel
// over chunks (ParallelParts, static parts, so results depend only on the thread count).
// Input images and the flattened output are in PyTorch's (C, H, W) order; activations are
// NHWC inside. Weights use PyTorch's layout [out, in, kh, kw] (named
// "<prefix>conv<i>.weight"). The training forward keeps the activations in a ConvCache for
// the backward; inference keeps only per-thread chunk scratch. Buffers are sized once per
// shape. ConvStackOp runs the stack as one op of the tape.
#pragma once

#include <vector>

#include "nn/block.h"
#include "nn/conv_layer.h"

namespace iwm::nn {

struct ConvSpec {
  int ci = 1, co = 1, k = 1, s = 1;
  bool relu = false;
};

struct ConvCache {
  int n = 0, h = 0, w = 0;    // the forward's batch and input size
  FloatBuf input;             // n x in_dim(), NHWC
  std::vector<FloatBuf> act;  // act[l]: n x H_l x W_l x C_l (ReLU'd where the layer is)
  Mat out;                    // n x out_dim(), after SimNorm (with SimNorm only)
};

class ConvStack {
 public:
  // TD-MPC2's encoder convolutions on one channel with `channels` filters.
  static std::vector<ConvSpec> Encoder(int channels);

  // Declares the parameters; h x w: the input image size (SetInput changes it); simnorm_dim
  // 0: no SimNorm on the output.
  void Create(ParamStore* store, const std::string& prefix, std::vector<ConvSpec> layers, int h,
              int w, int simnorm_dim, int group);
  void Init(Rng& rng);  // PyTorch default: U(+-1/sqrt(fan_in)) for weight and bias
  // A new input image size (the parameters do not depend on it); the same size is a no-op.
  void SetInput(int h, int w);
  int in_dim() const { return specs_[0].ci * h_[0] * w_[0]; }
  int out_dim() const { return feat_; }
  int out_h() const { return h_.back(); }
  int out_w() const { return w_.back(); }
  int64_t Macs() const;  // per image
  int64_t LayerMacs(int l) const;
  // Parameter ids of layer l's weight and bias in the store.
  int weight_id(int l) const { return wid_[l]; }
  int bias_id(int l) const { return bid_[l]; }

  // x: n images of in_dim() floats. Writes out (n x out_dim() floats, row-major). With cache
  // non-null the activations are kept for Backward.
  void Forward(const float* x, int n, float* out, ConvCache* cache);
  // dy: n x out_dim() gradient of the output. Accumulates the parameter gradients when
  // param_grads; with dx non-null writes (add: adds) the input gradient there.
  void Backward(ConvCache& cache, const Eigen::Ref<const Mat>& dy, bool param_grads = true,
                float* dx = nullptr, bool add = false);
  // Every forward on the direct (or Winograd) kernels.
  bool direct() const;
  // false forces im2col + GEMM (for tests comparing the two).
  void set_direct(bool d);
  // Winograd forward, weight and input gradients (conv_winograd.h) for k5 s2 layers on the
  // direct path; false keeps the direct kernels (for tests comparing the two).
  void set_winograd(bool w);

 private:
  struct Scratch {
    FloatBuf work, tmp, x;
    std::vector<FloatBuf> a, d, acc;  // per layer (acc: ConvLayer::GradFloats)
  };
  void Prepare();  // the layers' prepared weights for this pass

  ParamStore* store_ = nullptr;
  std::vector<ConvSpec> specs_;
  std::vector<int> h_, w_;  // input size of layer l (the last: the output's)
  std::vector<int> wid_, bid_;
  std::vector<ConvLayer> layer_;
  std::vector<FloatBuf> prep_, prep_back_;  // ConvLayer::Prepare / PrepareBackward
  int feat_ = 0, simnorm_ = 0;
  size_t work_ = 0, work_dx_ = 0;  // floats of Scratch::work (with the input gradient)
  bool direct_ = true, winograd_ = true;
  std::vector<Scratch> scratch_;
  static constexpr int kChunk = 8;
};

// stack's forward on the tape of x (n images of in_dim() floats) as one node whose backward
// adds into the stack's parameter gradients when param_grads and forms x's gradient when x
// needs one (with a grad-enabled tape; otherwise the inference forward). The stack must
// outlive the recording; a node keeps its input size, so one stack may serve several image
// sizes on a tape.
Var ConvStackOp(ConvStack& stack, Var x, bool param_grads = true);

}  // namespace iwm::nn
