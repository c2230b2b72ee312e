#include "nn/two_hot.h"

#include <Eigen/Dense>
#include <algorithm>
#include <vector>

#include "nn/parallel.h"
#include "nn/tensor.h"

namespace iwm::nn {

void TwoHotIndex(const TwoHotSpec& s, float x, int* k, float* w) {
  const float y = std::clamp(Symlog(x), s.vmin, s.vmax);
  const float pos = (y - s.vmin) / s.BinSize();
  int kk = static_cast<int>(std::floor(pos));
  float ww = pos - static_cast<float>(kk);
  if (kk < 0 || kk >= s.num_bins - 1) {  // at or past an end: all weight on the end bin
    kk = std::clamp(kk, 0, s.num_bins - 1);
    ww = 0.0f;
  }
  *k = kk;
  *w = ww;
}

void TwoHot(const TwoHotSpec& s, float x, float* p) {
  std::fill(p, p + s.num_bins, 0.0f);
  int k;
  float w;
  TwoHotIndex(s, x, &k, &w);
  p[k] = 1.0f - w;
  if (k + 1 < s.num_bins) p[k + 1] += w;
}

void DecodeRows(const TwoHotSpec& s, const float* logits, int n, float* out, float* probs,
                float* ys) {
  using Row = Eigen::Map<Eigen::Array<float, 1, Eigen::Dynamic>, Eigen::AlignedMax>;
  using Buf = std::vector<float, Eigen::aligned_allocator<float>>;
  const int nb = s.num_bins;
  Eigen::Map<const Mat> L(logits, n, nb);
  // Per-thread scratch (allocated once per thread and size), aligned as a heap Eigen array
  // is, so the reductions run the same way (same bits).
  thread_local Buf bins_buf;
  bins_buf.resize(size_t(nb));
  Row bins(bins_buf.data(), nb);
  for (int j = 0; j < nb; ++j) bins(j) = s.Bin(j);
  // Rows are independent: splitting them over threads changes no result.
  ParallelParts(n, 64, [&](int, int64_t r0, int64_t r1) {
    thread_local Buf e_buf;
    e_buf.resize(size_t(nb));
    Row e(e_buf.data(), nb);
    for (int64_t r = r0; r < r1; ++r) {
      const float m = L.row(r).maxCoeff();
      e = (L.row(r).array() - m).exp();
      const float z = e.sum();
      const float y = (e * bins).sum() / z;
      if (probs) Eigen::Map<Eigen::RowVectorXf>(probs + size_t(r) * nb, nb) = (e / z).matrix();
      if (ys) ys[r] = y;
      out[r] = Symexp(y);
    }
  });
}

float SoftCE(const TwoHotSpec& s, const float* l, float x, float scale, float* dl) {
  float m = l[0];
  for (int j = 1; j < s.num_bins; ++j) m = std::max(m, l[j]);
  float z = 0.0f;
  for (int j = 0; j < s.num_bins; ++j) z += std::exp(l[j] - m);
  const float lse = m + std::log(z);
  int k;
  float w;
  TwoHotIndex(s, x, &k, &w);
  float loss = -(1.0f - w) * (l[k] - lse);
  if (k + 1 < s.num_bins) loss -= w * (l[k + 1] - lse);
  if (dl) {
    for (int j = 0; j < s.num_bins; ++j) dl[j] = scale * std::exp(l[j] - lse);
    dl[k] -= scale * (1.0f - w);
    if (k + 1 < s.num_bins) dl[k + 1] -= scale * w;
  }
  return loss;
}

}  // namespace iwm::nn
