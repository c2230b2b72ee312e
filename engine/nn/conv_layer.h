// ConvLayer: one 2-D convolution (no padding) on NHWC images, the engine's only conv
// implementation, run by ConvStack (conv_stack.h: the world model's encoder and iwm.nn's
// Conv2d layer, which transposes CHW <-> NHWC at its boundary). Each operation
// picks its kernel at construction: Winograd (conv_winograd.h) for k5 s2 with ci and co
// multiples of 16; the direct kernels (conv_direct.h) for square images with co = 16, 32 or
// 64 (weight gradient: ci % 16 == 0 or ci = 1 with k7; input gradient: ci % 16 == 0); else
// im2col + GEMM over the chunk (rows (image, oy, ox) of (ky, kx, c) values).
// Weights come in PyTorch's layout [co][ci][k][k]; Prepare writes the copies the kernels read.
// The layer owns no buffers (callers size them once from the *Floats queries) and threads only
// inside its GEMMs (nn/parallel.h, bitwise the same for any count); callers split images over
// threads and sum per-thread gradient accumulators in a fixed order. Summation orders depend
// only on the geometry and the chunk, so results depend only on the callers' thread count.
#pragma once

#include <cstdint>

#include "nn/conv_direct.h"

namespace iwm::nn {

class ConvLayer {
 public:
  enum class Path { kGemm, kDirect, kWinograd };

  ConvLayer() = default;
  // direct = false forces im2col + GEMM, winograd = false the direct kernels instead of
  // Winograd (for tests comparing the paths).
  ConvLayer(int ci, int h, int w, int co, int k, int s, bool direct = true, bool winograd = true);

  int oh() const { return oh_; }
  int ow() const { return ow_; }
  int64_t in_floats() const { return int64_t{h_} * w_ * ci_; }     // one image
  int64_t out_floats() const { return int64_t{oh_} * ow_ * co_; }  // one image
  int64_t taps() const { return int64_t{k_} * k_ * ci_; }          // weights per output channel
  Path forward_path() const { return fwd_; }
  Path input_grad_path() const { return dgrad_; }

  // Forward weights: w [co][ci][k][k] -> prep (PreparedFloats).
  int64_t PreparedFloats() const;
  void Prepare(const float* w, float* prep) const;
  // Extra weights of the Winograd input gradient (0 floats on the other paths).
  int64_t BackwardPreparedFloats() const;
  void PrepareBackward(const float* w, float* prep_back) const;
  // Work buffer of the calls below for chunks of up to n images.
  int64_t WorkFloats(int n, bool input_grad) const;
  // Per-thread accumulator of the weight and bias gradients: zero it before the first chunk.
  int64_t GradFloats() const;

  // n images in (n x h x w x ci) -> out (n x oh x ow x co): conv + bias (nullptr: none),
  // ReLU'd if relu.
  void Forward(const float* prep, const float* bias, bool relu, const float* in, int n, float* work,
               float* out) const;
  // Adds the weight and bias gradients of dout (n x oh x ow x co) given the input to acc.
  void AccumulateGrad(const float* in, const float* dout, int n, float* work, float* acc) const;
  // din (n x h x w x ci, overwritten): the input gradient of dout.
  void BackwardData(const float* prep, const float* prep_back, const float* dout, int n,
                    float* work, float* din) const;
  // Finishes acc (it is consumed) and adds it to gw [co][ci][k][k] and gb [co] (each may be
  // nullptr to skip).
  void AddGrad(float* acc, float* gw, float* gb) const;

 private:
  ConvGeom Geom() const;
  template <class F>
  void ForPatchRuns(int n, F&& f) const;
  void Im2Col(const float* in, int n, float* col) const;
  void Col2Im(const float* col, int n, float* din) const;

  int ci_ = 1, h_ = 1, w_ = 1, co_ = 1, k_ = 1, s_ = 1, oh_ = 1, ow_ = 1;
  Path fwd_ = Path::kGemm, wgrad_ = Path::kGemm, dgrad_ = Path::kGemm;
};

// One image between PyTorch's (C, H, W) order and channels last; hw = H * W. With add the
// result is added to chw instead of written.
void ChwToHwc(const float* chw, int c, int64_t hw, float* hwc);
void HwcToChw(const float* hwc, int c, int64_t hw, float* chw, bool add = false);
// Backward of a ReLU from its output: d[i] = 0 where y[i] <= 0, over n values.
void ReluGradMask(const float* y, int64_t n, float* d);

}  // namespace iwm::nn
