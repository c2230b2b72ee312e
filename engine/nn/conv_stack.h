// ConvStack: h_depth, the TD-MPC2 image encoder on one depth channel:
//   Conv(1->C,k7,s2) ReLU Conv(C->C,k5,s2) ReLU Conv(C->C,k3,s2) ReLU Conv(C->C,k3,s1)
//   -> flatten in PyTorch's (C, H, W) order -> SimNorm.
// With channels % 16 == 0 the convolutions run as direct NHWC kernels (conv_direct.h),
// otherwise as im2col + GEMM; either way on chunks of images, in parallel over chunks
// (core's ThreadPool, static parts, so results depend only on the thread count). Activations are
// NHWC internally. Weights use PyTorch's layout [out, in, kh, kw] (named "<prefix>conv<i>.weight").
// The training forward keeps the activations in a ConvCache for the backward; inference keeps
// only per-thread chunk scratch. Buffers are sized once per shape and reused.
#pragma once

#include <vector>

#include "nn/block.h"
#include "nn/conv_direct.h"
#include "nn/conv_winograd.h"

namespace iwm::nn {

struct ConvCache {
  int n = 0;
  FloatBuf input;             // n x image_size^2 (the network input)
  std::vector<FloatBuf> act;  // act[l]: n x H_l x W_l x C (post-ReLU for l < 3)
  Mat out;                    // n x F, after SimNorm
};

class ConvStack {
 public:
  void Create(ParamStore* store, const std::string& prefix, int image_size, int channels,
              int simnorm_dim, int group);
  void Init(Rng& rng);  // PyTorch default: U(+-1/sqrt(fan_in)) for weight and bias
  int out_dim() const { return feat_; }
  int64_t Macs() const;  // per image
  int64_t LayerMacs(int l) const;

  // x: n images of image_size^2 floats (network input range). Writes out (n x F).
  // With cache non-null the activations are kept for Backward.
  void Forward(const float* x, int n, Mat* out, ConvCache* cache);
  // dy: n x F gradient of the output; accumulates the parameter gradients.
  void Backward(ConvCache& cache, const Mat& dy);
  // Direct kernels (conv_direct.h) when channels % 16 == 0; false forces im2col + GEMM
  // (for tests comparing the two).
  void set_direct(bool d) { direct_ = d; }
  bool direct() const;
  // Winograd forward, weight and input gradients (conv_winograd.h) for the k5 s2 layer on the
  // direct path; false keeps the direct kernels (for tests comparing the two).
  void set_winograd(bool w) { winograd_ = w; }

 private:
  struct Scratch {
    FloatBuf col, dcol, tmp, a[4], d[4];
    FloatBuf grad;    // per-thread parameter gradient accumulator (all layers)
    FloatBuf wino;    // Winograd transformed input and products of one image
    FloatBuf wmw[4];  // per Winograd layer: weight-gradient accumulator (transform domain)
  };
  void PermuteWeights();
  void Im2Col(const float* in, int cb, int l, float* col) const;
  void Col2Im(const float* col, int cb, int l, float* din) const;
  Scratch& ThreadScratch(int t);
  ConvGeom Geom(int l) const;

  ParamStore* store_ = nullptr;
  int size_[5] = {0, 0, 0, 0, 0};  // spatial size of the input of layer l (size_[4] output)
  int cin_[4] = {1, 0, 0, 0};
  int ch_ = 32, feat_ = 0, simnorm_ = 8;
  int wid_[4], bid_[4];
  size_t goff_[4], gsize_ = 0;  // offsets of each layer's grads in Scratch::grad
  FloatBuf wp_[4];              // weights permuted to [out, kh, kw, in]
  FloatBuf wt_[4];              // weights permuted to [kh, kw, in, out] (direct forward)
  FloatBuf wu_[4];              // Winograd transformed weights (layers where WinogradSupported)
  FloatBuf wub_[4];             // the same for the input gradient (flipped phase kernels)
  bool direct_ = true, winograd_ = true;
  bool Winograd(int l) const;
  std::vector<Scratch> scratch_;
  static constexpr int kChunk = 8;
};

}  // namespace iwm::nn
