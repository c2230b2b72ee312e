// The differentiable ops of the nn layer. Each takes Vars of one tape, computes its
// output now and records its backward (nn/tape.h). Shapes are rows x cols, row-major,
// rows = batch. "group" arguments split the feature axis into consecutive chunks of that
// many columns treated independently (0 = the whole row): an ensemble of K members laid
// out as [B, K*F] normalises with group F. Every op checks its shapes and throws
// iwm::Error "nn.<op>: <what> (got X, expected Y)". The ops behind the Conv2d and LayerNorm
// layers carry an Op suffix so the layer classes keep the plain names.
// Element-wise ops make one pass over their data forward and one backward; row ops
// (layer norm, softmax, SimNorm) work row by row in cache (one pass over memory).
// Owner: nn. Threading: see tape.h; large products split over the global ThreadPool.
#pragma once

#include <cstdint>
#include <initializer_list>

#include "nn/kernels.h"
#include "nn/tape.h"
#include "nn/two_hot.h"

namespace iwm {
class Rng;
}

namespace iwm::nn {

// ---- products ----
// The linear and MLP layers are one op, nn/block.h's MlpBlockOp (the layers nn::Linear, Mlp,
// Ensemble in nn/layers.h); convolutions nn/conv_stack.h's ConvStackOp (nn::Conv2d).

// ---- element-wise arithmetic (same shapes; b may also be [1, cols], broadcast over rows,
// for Add/Sub/Mul) ----
Var Add(Var a, Var b);
Var Sub(Var a, Var b);
Var Mul(Var a, Var b);
Var Scale(Var x, float s);      // s * x
Var AddScalar(Var x, float s);  // x + s
Var Square(Var x);
inline Var operator+(Var a, Var b) { return Add(a, b); }
inline Var operator-(Var a, Var b) { return Sub(a, b); }
inline Var operator*(Var a, Var b) { return Mul(a, b); }
inline Var operator*(Var a, float s) { return Scale(a, s); }
inline Var operator*(float s, Var a) { return Scale(a, s); }
inline Var operator+(Var a, float s) { return AddScalar(a, s); }
inline Var operator-(Var a, float s) { return AddScalar(a, -s); }

// ---- activations ----
Var Relu(Var x);
Var Tanh(Var x);
Var Sigmoid(Var x);
Var Exp(Var x);
Var Log(Var x);       // inputs must be > 0 (NaN otherwise, as in PyTorch)
Var Softplus(Var x);  // log(1 + e^x); x above 20 passes through (PyTorch)
Var Mish(Var x);      // x * tanh(softplus(x))

// ---- shape ----
// Concatenation on the feature axis (all inputs have the same rows).
Var Concat(std::initializer_list<Var> parts);
Var Concat(const Var* parts, size_t n);
// Columns [begin, begin + n).
Var SliceCols(Var x, int64_t begin, int64_t n);
// Concatenation on the batch axis (all inputs have the same columns): parts[0]'s rows first.
Var StackRows(const Var* parts, size_t n);
// Rows [begin, begin + n).
Var SliceRows(Var x, int64_t begin, int64_t n);
// Splits the columns into consecutive parts of the given widths (their sum must equal
// x.cols()), writing one Var per part to out[0..sizes.size()). E.g. (mu, log_std) of the
// policy head: Var parts[2]; Split(y, {A, A}, parts).
void Split(Var x, std::initializer_list<int64_t> sizes, Var* out);
// Same data viewed as rows x cols (row-major order kept; rows*cols must match).
// [B, K*F] -> [B*K, F] puts member k of sample b in row b*K + k.
Var Reshape(Var x, int64_t rows, int64_t cols);
// Identity forward, no gradient backward (sg[] of TD-MPC2).
Var StopGradient(Var x);

// ---- reductions ----
Var Sum(Var x);       // 1 x 1
Var Mean(Var x);      // 1 x 1
Var SumRows(Var x);   // [B, 1], sum of each row
Var MeanRows(Var x);  // [B, 1]

// ---- normalisation and softmax ----
// Layer norm over each group of columns, eps inside the square root (PyTorch), then
// gamma * xhat + beta with gamma, beta [1, cols] (invalid Vars: no affine).
Var LayerNormOp(Var x, Var gamma, Var beta, int64_t group = 0, float eps = 1e-5f);
// act(LayerNormOp(x, gamma, beta)) as one node (NormActForward: what a NormedLinear layer
// of the world model runs); act is kNone, kMish, kRelu or kSimNorm (groups of 8).
Var NormActOp(Var x, Var gamma, Var beta, Act act, int64_t group = 0, float eps = 1e-5f);
// Softmax within consecutive groups of `group` columns (TD-MPC2 SimNorm, V = 8).
Var SimNorm(Var x, int64_t group = 8);
Var Softmax(Var x, int64_t group = 0);
Var LogSoftmax(Var x, int64_t group = 0);

// ---- losses ----
// Per-row cross-entropy against soft targets: [B, 1] with -sum_j target_j log_softmax(x)_j.
// target [B, C] (e.g. two-hot) receives no gradient. A composition of the ops above.
Var SoftCrossEntropy(Var logits, Var target);
// Per-row two-hot cross-entropy against scalar targets ([B, 1], no gradient), the world
// model's reward and value loss (nn/two_hot.h SoftCE, the same kernel): logits [B, bins] ->
// [B, 1] with -sum_j twohot(symlog(target))_j log_softmax(logits)_j.
Var TwoHotCrossEntropy(Var logits, Var targets, const TwoHotSpec& spec);
// Per-row two-hot decode, the world model's reward and Q value read-out: logits [B, bins] ->
// [B, 1] with symexp(sum_j softmax(logits)_j bin_j) (nn/two_hot.h DecodeRows, the same kernel).
Var TwoHotDecode(Var logits, const TwoHotSpec& spec);
// Mean over all elements of (a - b)^2: 1 x 1. Gradients flow to both sides that need them.
Var Mse(Var a, Var b);

// ---- policy ----
// TD-MPC2's squashed Gaussian sample (nn/kernels.h SquashedGaussianForward) of the policy
// head's output [mu | x] ([B, 2A]) with noise eps ([B, A], no gradient): [a | log sigma]
// ([B, 2A]), a = tanh(mu + sigma eps), log sigma = lo + (hi - lo) / 2 (tanh(x) + 1).
Var SquashedGaussian(Var out, Var eps, float lo, float hi);

// ---- regularisation ----
// Inverted dropout: zeroes each element with probability p (one rng.UniformF() per element,
// row-major order) and scales the rest by 1/(1-p). p = 0 is the identity. Members of an
// ensemble laid out side by side get independent masks because every element draws its own.
Var Dropout(Var x, float p, Rng& rng);

// ---- augmentation (no gradient) ----
// DrQ shift: replicate-pad each image by pad pixels, then crop the original size at an
// integer offset (dx, dy) in [0, 2*pad] drawn per sample (rng.Below(2*pad+1), x first).
// in: image batch; out is resized to match (in-place not allowed).
void ShiftAugment(const Tensor& in, Tensor& out, int pad, Rng& rng);
// Its kernel, also the world model update's: n images of c x h x w (CHW rows) shifted by
// given offsets, shift[2i], shift[2i+1] in [0, 2*pad] for image i (x, y); null: a copy.
// Images in parallel (pure copies: any split gives the same result).
void ShiftImages(const float* src, int64_t n, int c, int h, int w, const int32_t* shift, int pad,
                 float* dst);

// Throws "<what>: non-finite value at row r, col c" if t holds a NaN or infinity.
void CheckFinite(const Tensor& t, const char* what);

}  // namespace iwm::nn
