// Winograd forward for the conv stack's k5 s2 layer (conv1: C -> C channels, 45x45 -> 21x21
// with 96x96 depth): exact in real arithmetic, float rounding differs from the direct kernel.
// A stride-2 convolution is the sum of four stride-1 convolutions on the polyphase components
// of its input (X_pq[y][x] = X[2y+p][2x+q], kernels W[2a+p][2b+q], 3x3 with zero taps where
// 2a+p or 2b+q reaches 5), so it is one stride-1 3x3 convolution with 4 x ci input channels.
// That runs as Winograd F(3x3, 3x3): 5x5 input tiles (overlapping by 2) go through
// V = B^T d B, the 25 points are 25 small products V (tiles x 4ci) * U (4ci x co) in
// registers, and Y = A^T M A gives 3x3 outputs: 25 x 4 / 9 = 11.1 multiplies per output and
// (ci, co) pair instead of 25. Transform points 0, 1, -1, 2 and infinity; the fractions are
// moved into the weight transform (done in double), so B^T and A^T hold small integers.
// Summation order is fixed, so results do not depend on threads or image grouping.
// AVX-512 builds only (WinogradSupported is false otherwise). Threading is the caller's.
#pragma once

#include <cstddef>

#include "nn/conv_direct.h"

namespace iwm::nn {

// True for k = 5, s = 2, ci and co multiples of 16 (co <= 64), AVX-512.
bool WinogradSupported(const ConvGeom& g);

// Floats of the transformed weights (25 x 4ci x co).
size_t WinogradWeightSize(const ConvGeom& g);
// w in PyTorch layout [co][ci][5][5] -> u [25][4 ci][co].
void WinogradTransformWeights(const ConvGeom& g, const float* w, float* u);

// Floats of per-call scratch (one image's transformed input and products).
size_t WinogradScratchSize(const ConvGeom& g);
// One image: in (hi x hi x ci, NHWC) -> out (ho x ho x co), + bias, ReLU'd if relu.
void WinogradForward(const ConvGeom& g, const float* in, const float* u, const float* bias,
                     bool relu, float* scratch, float* out);

// Weight gradient, the same transform with the roles of the tiles swapped: per image,
// mw[pt][4ci][co] += sum_tiles (B^T X_t B)[pt] (G dY_t G^T)[pt] (mw holds
// WinogradGradAccSize floats, zeroed by the caller before the first image); after the last
// image, Finish adds A^T mw A to dw [co][5][5][ci] (the direct kernels' layout). Order of
// sums: tiles in order within an image, images in call order.
size_t WinogradGradAccSize(const ConvGeom& g);
void WinogradWeightGradAccumulate(const ConvGeom& g, const float* in, const float* dout,
                                  float* scratch, float* mw);
void WinogradWeightGradFinish(const ConvGeom& g, const float* mw, float* dw);

// Input gradient: din (hi x hi x ci, overwritten) of dout (ho x ho x co), a stride-1 3x3
// Winograd convolution of dout padded by 2 with the flipped phase kernels, whose outputs are
// the 4 ci (phase, channel) values; ub from WinogradTransformBackwardWeights ([25][co][4ci]).
size_t WinogradBackwardWeightSize(const ConvGeom& g);
void WinogradTransformBackwardWeights(const ConvGeom& g, const float* w, float* ub);
size_t WinogradBackwardScratchSize(const ConvGeom& g);
void WinogradBackwardData(const ConvGeom& g, const float* dout, const float* ub, float* scratch,
                          float* din);

}  // namespace iwm::nn
