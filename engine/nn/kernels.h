// The row and element kernels of the network math, each forward and backward side by side:
// LayerNorm with its affine and activation fused (Mish, ReLU, SimNorm or none), Mish,
// grouped softmax (SimNorm), the dropout mask, the squashed Gaussian policy sample, and the
// optimiser passes (squared gradient
// norm, Adam, Polyak averaging). They are the only implementation of these operations in
// the engine: the tape ops of nn (ops_norm.cpp, ops_basic.cpp, optim.cpp) and the fused
// blocks the world model is made of (block.h, conv_stack.h) both call them.
// Buffers are row-major float32 (rows x cols); a "group" is a run of consecutive columns
// normalised on its own (cols for a whole row, F for K ensemble members side by side).
// Summation orders are fixed by the data layout only, so results do not depend on the
// thread count (parallel splits are over independent rows or elements).
// Owner: nn. Threading: row and element passes split over core's ThreadPool (nn/parallel.h).
#pragma once

#include <cstdint>

namespace iwm {
class Rng;
}

namespace iwm::nn {

enum class Act { kNone, kMish, kRelu, kTanh, kSimNorm };

// The size of `group`-column groups of a row of cols (0: the whole row), checked to divide
// it ("nn.<name>: ... (expected a divisor)").
int64_t GroupSize(int64_t cols, int64_t group, const char* name);

// ---- LayerNorm + affine + activation ----
// Inputs of NormActForward / NormActBackward. Pointers to rows x cols buffers unless said.
struct NormAct {
  int64_t rows = 0, cols = 0, group = 0;  // group 0: the whole row
  const float* gamma = nullptr;           // cols (nullptr: 1)
  const float* beta = nullptr;            // cols (nullptr: 0)
  Act act = Act::kNone;                   // kTanh is not fused (NormActForward throws)
  int simnorm_group = 8;                  // SimNorm's group (act == kSimNorm)
  float eps = 1e-5f;
  // Rows per thread part at least (rows are independent: the split changes no result). The
  // world model's calls run inside a polling ThreadScope, where 32 rows pay; the tape's use
  // a larger one (a pool wake-up costs tens of microseconds otherwise).
  int64_t min_rows_per_part = 32;
};

// y = act(gamma * xhat + beta), xhat = LayerNorm(h + bias) * mask per group.
// h holds the pre-norm values; xhat receives the normalised ones (xhat == h: in place);
// bias (cols) and mask (rows x cols) are optional (nullptr). rstd receives
// rows x (cols / group) values.
// Mish layers also keep u = gamma * xhat + beta and e = exp(min(u, 20)) (both rows x cols;
// nullptr for other activations). y may not alias h.
void NormActForward(const NormAct& k, const float* h, float* xhat, const float* bias,
                    const float* mask, float* rstd, float* u, float* e, float* y);
// Backward of NormActForward: d holds dy and is overwritten with dh (the gradient of the
// pre-norm h + bias, before the mask). y, u, e, xhat, rstd are the forward's. dgamma and
// dbeta (cols) are accumulated when non-null.
void NormActBackward(const NormAct& k, float* d, const float* y, const float* u, const float* e,
                     const float* xhat, const float* rstd, float* dgamma, float* dbeta);

// ---- element and group kernels ----
// Mish with one exponential: tanh(softplus(x)) = q / (q + 2), q = e^x (e^x + 2), the
// exponent clamped at 20 (where mish(x) = x and mish'(x) = 1 in float32).
// y = mish(u), e = exp(min(u, 20)) over n elements.
void MishForward(const float* u, float* e, float* y, int64_t n);
// d *= mish'(u) over n elements, from u and the forward's e.
void MishBackwardMul(const float* u, const float* e, float* d, int64_t n);
// Softmax within consecutive groups of g values, in place over n values (TD-MPC2's SimNorm
// with g = 8); with lse non-null it receives each group's log-sum-exp (n / g values).
void SoftmaxGroups(float* x, int64_t n, int g, float* lse = nullptr);
// Backward of SoftmaxGroups: dy <- y * (dy - <dy, y>) per group.
void SoftmaxGroupsBackward(const float* y, float* dy, int64_t n, int g);
// An inverted-dropout keep mask over n values: 1/(1-p) with probability 1-p, else 0
// (drops drawn as geometric gaps: about p n uniform draws instead of n).
void DropoutMask(Rng& rng, float p, float* m, int64_t n);

// ---- TD-MPC2's squashed Gaussian policy ----
// From the policy head's rows [mu | x] (out, n x 2A) and noise eps (n x A): log sigma =
// lo + (hi - lo) / 2 (tanh(x) + 1) and a = tanh(mu + exp(log sigma) eps), A values a row at
// a row stride of ld floats (A, or 2A for [a | log sigma] side by side; log_std may be null).
void SquashedGaussianForward(const float* out, const float* eps, int64_t n, int A, float lo,
                             float hi, float* a, float* log_std, int64_t ld);
// Its backward: dout (n x 2A) = d[mu | x] from da and dls, the gradients of a and of log
// sigma (row stride ld as a and log_std), given the forward's out, eps, a and log_std.
void SquashedGaussianBackward(const float* out, const float* eps, const float* a,
                              const float* log_std, const float* da, const float* dls, int64_t ld,
                              int64_t n, int A, float lo, float hi, float* dout);

// ---- optimiser passes ----
// Sum of squares of g[0..n) in double, in 64 fixed parts of eight interleaved lanes each:
// the same bits for any thread count.
double SquaredNorm(const float* g, int64_t n);
// The clipping coefficient min(1, max_norm / (norm + 1e-6)) (torch.nn.utils.clip_grad_norm_).
float ClipCoef(float norm, float max_norm);
// Adam's bias corrections for step t (1-based): bc1 = 1 - b1^t, bc2s = sqrt(1 - b2^t).
struct AdamStepScale {
  float b1 = 0.9f, b2 = 0.999f, eps = 1e-8f;
  float bc1 = 1.0f, bc2s = 1.0f;
  // The powers are taken in double of the betas as given (0.9, not 0.9f, for the agent).
  AdamStepScale(double beta1, double beta2, float epsilon, int64_t step);
};
// One Adam step (PyTorch's, no weight decay) of p[lo, hi) from coef * g, with learning rate lr:
// m <- b1 m + (1 - b1) g', v <- b2 v + (1 - b2) g'^2, p -= lr / bc1 * m / (sqrt(v) / bc2s + eps).
void AdamUpdate(const AdamStepScale& s, float lr, float coef, const float* g, float* m, float* v,
                float* p, int64_t lo, int64_t hi);
// t <- t + tau (s - t) over n values.
void PolyakAverage(float* t, const float* s, int64_t n, float tau);

}  // namespace iwm::nn
