// ConvStack: h_depth, the TD-MPC2 image encoder on one depth channel:
//   Conv(1->C,k7,s2) ReLU Conv(C->C,k5,s2) ReLU Conv(C->C,k3,s2) ReLU Conv(C->C,k3,s1)
//   -> flatten in PyTorch's (C, H, W) order -> SimNorm.
// Each convolution is a ConvLayer (conv_layer.h: direct NHWC kernels when channels % 16 == 0,
// Winograd for the k5 s2 layer, otherwise im2col + GEMM), run on chunks of images in parallel
// over chunks (core's ThreadPool, static parts, so results depend only on the thread count).
// Activations are NHWC internally. Weights use PyTorch's layout [out, in, kh, kw] (named
// "<prefix>conv<i>.weight"). The training forward keeps the activations in a ConvCache for the
// backward; inference keeps only per-thread chunk scratch. Buffers are sized once per shape.
// ConvStackOp runs the stack as one op of the tape (the world model's update records it).
#pragma once

#include <vector>

#include "nn/block.h"
#include "nn/conv_layer.h"

namespace iwm::nn {

struct ConvCache {
  int n = 0;
  FloatBuf input;             // n x image_size^2 (the network input)
  std::vector<FloatBuf> act;  // act[l]: n x H_l x W_l x C (post-ReLU for l < 3)
  Mat out;                    // n x F, after SimNorm
};

class ConvStack {
 public:
  static constexpr int kKernel[4] = {7, 5, 3, 3}, kStride[4] = {2, 2, 2, 1};
  void Create(ParamStore* store, const std::string& prefix, int image_size, int channels,
              int simnorm_dim, int group);
  void Init(Rng& rng);  // PyTorch default: U(+-1/sqrt(fan_in)) for weight and bias
  int out_dim() const { return feat_; }
  int image_size() const { return size_[0]; }
  int64_t Macs() const;  // per image
  int64_t LayerMacs(int l) const;

  // x: n images of image_size^2 floats (network input range). Writes out (n x F).
  // With cache non-null the activations are kept for Backward.
  void Forward(const float* x, int n, Mat* out, ConvCache* cache);
  // dy: n x F gradient of the output; accumulates the parameter gradients.
  void Backward(ConvCache& cache, const Eigen::Ref<const Mat>& dy);
  // Direct kernels (conv_direct.h) when channels % 16 == 0; false forces im2col + GEMM
  // (for tests comparing the two).
  void set_direct(bool d) { direct_ = d; }
  bool direct() const;
  // Winograd forward, weight and input gradients (conv_winograd.h) for the k5 s2 layer on the
  // direct path; false keeps the direct kernels (for tests comparing the two).
  void set_winograd(bool w) { winograd_ = w; }

 private:
  struct Scratch {
    FloatBuf work, tmp, a[4], d[4];
    FloatBuf acc[4];  // per layer: parameter-gradient accumulator (ConvLayer::GradFloats)
  };
  void Prepare();  // the layers and their weights for this pass

  ParamStore* store_ = nullptr;
  int size_[5] = {0, 0, 0, 0, 0};  // spatial size of the input of layer l (size_[4] output)
  int cin_[4] = {1, 0, 0, 0};
  int ch_ = 32, feat_ = 0, simnorm_ = 8;
  int wid_[4], bid_[4];
  ConvLayer layer_[4];
  FloatBuf prep_[4], prep_back_[4];  // ConvLayer::Prepare / PrepareBackward of each layer
  size_t work_ = 0;                  // floats of Scratch::work
  bool direct_ = true, winograd_ = true;
  std::vector<Scratch> scratch_;
  static constexpr int kChunk = 8;
};

// stack's forward on the tape of x (n images of image_size^2 floats, data: no gradient is
// formed for it) as one node whose backward adds into the stack's parameter gradients (with
// a grad-enabled tape; otherwise the inference forward). The stack must outlive the recording.
Var ConvStackOp(ConvStack& stack, Var x);

}  // namespace iwm::nn
