// Direct NHWC convolution kernels for the conv stack when the channel count is a multiple of
// 16 (16, 32, 64): no im2col buffer. In NHWC the k x ci input values one kernel row touches
// are contiguous, so an output pixel is sum_ky sum_j in[row(ky) + j] * w[ky][j][c] with
// j < k * ci, and a block of pixels of one output row is accumulated in vector registers
// (GCC vector extensions: one 512-bit register per 16 channels with AVX-512, two 256-bit
// ones with AVX2). Summation order is fixed (ky, then j), so results do not depend on the
// thread count or on how images are grouped. Used by ConvStack; threading is the caller's.
#pragma once

#include <cstddef>
#include <type_traits>

namespace iwm::nn {

struct ConvGeom {
  int k = 1, s = 1, ci = 1, hi = 1, ho = 1, co = 16;  // kernel, stride, channels, sizes
};

// True when the direct kernels handle co (a multiple of 16, at most 64).
bool DirectConvSupported(int co);

// Runs f(std::integral_constant<int, co / 16>{}) for the channel counts the vector kernels
// are instantiated for (16, 32, 64); nothing for others.
template <class F>
void ForVectorChannels(int co, F&& f) {
  if (co == 16) f(std::integral_constant<int, 1>{});
  if (co == 32) f(std::integral_constant<int, 2>{});
  if (co == 64) f(std::integral_constant<int, 4>{});
}

// One image: in (hi x hi x ci), wt [ky][kx][ci][co] (channels last), bias (co); writes out
// (ho x ho x co), ReLU'd if relu.
void DirectConvForward(const ConvGeom& g, const float* in, const float* wt, const float* bias,
                       bool relu, float* out);

// One image: the input gradient din (hi x hi x ci, overwritten) of dout (ho x ho x co), with
// wp [co][ky][kx][ci]; requires ci % 16 == 0.
void DirectConvBackwardData(const ConvGeom& g, const float* dout, const float* wp, float* din);

// One image: accumulates the weight gradient dw [co][ky][kx][ci] (ci = 1 or ci % 16 == 0;
// ci = 1 needs k = 7) of dout given the layer input in.
void DirectConvWeightGrad(const ConvGeom& g, const float* in, const float* dout, float* dw);

}  // namespace iwm::nn
