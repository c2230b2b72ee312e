// Symlog and two-hot discrete regression (tdmpc2.md section 3): scalars are encoded as a
// two-hot distribution over num_bins bins spaced evenly in symlog space on [vmin, vmax],
// and decoded as symexp of the expected bin value under softmax(logits). Pure functions,
// thread-safe.
#pragma once

#include <cmath>

namespace iwm::nn {

inline float Symlog(float x) { return std::copysign(std::log1p(std::fabs(x)), x); }
inline float Symexp(float y) { return std::copysign(std::expm1(std::fabs(y)), y); }

struct TwoHotSpec {
  int num_bins = 101;
  float vmin = -10.0f, vmax = 10.0f;
  float BinSize() const { return (vmax - vmin) / static_cast<float>(num_bins - 1); }
  float Bin(int j) const { return vmin + static_cast<float>(j) * BinSize(); }
};

// Writes the two-hot target of x into p[num_bins] (zeroed first).
void TwoHot(const TwoHotSpec& s, float x, float* p);
// Index k and upper weight w of x's two-hot encoding: p_k = 1-w, p_{k+1} = w.
void TwoHotIndex(const TwoHotSpec& s, float x, int* k, float* w);

// Decodes every row of logits (n x num_bins, row-major) at once (vectorised): out[n];
// optionally the softmax (probs, n x num_bins row-major) and the symlog values ys[n].
void DecodeRows(const TwoHotSpec& s, const float* logits, int n, float* out, float* probs = nullptr,
                float* ys = nullptr);

// Soft cross-entropy -sum_j p_j log softmax(l)_j against two-hot(x); if dlogits is non-null
// it receives scale * (softmax(l) - p) (the gradient of scale * loss).
float SoftCE(const TwoHotSpec& s, const float* logits, float x, float scale, float* dlogits);

}  // namespace iwm::nn
