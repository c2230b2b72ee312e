#include "nn/kernels.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "core/rng.h"
#include "nn/parallel.h"
#include "nn/tensor.h"

namespace iwm::nn {
namespace {
using Seg = Eigen::Map<Eigen::ArrayXf>;
using CSeg = Eigen::Map<const Eigen::ArrayXf>;
}  // namespace

int64_t GroupSize(int64_t cols, int64_t group, const char* name) {
  const int64_t g = group == 0 ? cols : group;
  IWM_CHECK(g > 0 && cols % g == 0, "nn.", name, ": ", cols,
            " columns do not split into groups of ", g, " (expected a divisor)");
  return g;
}

// Rows are independent, so splitting them over threads does not change any result. Bias and
// mask are applied in the same pass as the statistics (the same float operations as separate
// passes over the whole matrix).
void NormActForward(const NormAct& k, const float* h, float* xhat, const float* bias,
                    const float* mask, float* rstd, float* u, float* e, float* y) {
  IWM_CHECK(k.act != Act::kTanh, "nn: tanh is not a fused LayerNorm activation");
  const int64_t g = GroupSize(k.cols, k.group, "layer_norm"), ng = k.cols / g, cols = k.cols;
  IWM_CHECK(k.act != Act::kSimNorm || (k.simnorm_group > 0 && g % k.simnorm_group == 0),
            "nn.simnorm: ", g, " columns do not split into groups of ", k.simnorm_group,
            " (expected a divisor)");
  const float inv_g = 1.0f / float(g);
  const bool mish = k.act == Act::kMish;
  ParallelParts(k.rows, k.min_rows_per_part, [&](int, int64_t r0, int64_t r1) {
    for (int64_t r = r0; r < r1; ++r) {
      for (int64_t s = 0; s < ng; ++s) {
        const int64_t off = r * cols + s * g;
        Seg hr(xhat + off, g);
        if (xhat != h) hr = CSeg(h + off, g);
        if (bias) hr += CSeg(bias + s * g, g);
        if (mask) hr *= CSeg(mask + off, g);
        const float mu = hr.sum() * inv_g;
        hr -= mu;
        const float rs = 1.0f / std::sqrt(hr.square().sum() * inv_g + k.eps);
        rstd[r * ng + s] = rs;
        hr *= rs;
        Seg yr(y + off, g), ar(mish ? u + off : y + off, g);  // ar: the affine output
        if (k.gamma) {
          ar = hr * CSeg(k.gamma + s * g, g) + CSeg(k.beta + s * g, g);
        } else {
          ar = hr;
        }
        if (mish) MishForward(u + off, e + off, y + off, g);
        if (k.act == Act::kRelu) yr = yr.max(0.0f);
        if (k.act == Act::kSimNorm) SoftmaxGroups(y + off, g, k.simnorm_group);
      }
    }
  });
}

void NormActBackward(const NormAct& k, float* d, const float* y, const float* u, const float* e,
                     const float* xhat, const float* rstd, float* dgamma, float* dbeta) {
  const int64_t g = GroupSize(k.cols, k.group, "layer_norm"), ng = k.cols / g, cols = k.cols,
                n = k.rows * cols;
  if (k.act == Act::kMish) {
    MishBackwardMul(u, e, d, n);
  } else if (k.act == Act::kRelu) {
    Seg(d, n) *= (CSeg(y, n) > 0.0f).cast<float>();
  } else if (k.act == Act::kSimNorm) {
    SoftmaxGroupsBackward(y, d, n, k.simnorm_group);
  }
  // Column sums by Eigen's partial reduction (its summation order is part of the world model's
  // bits: a row-order loop differs in the last place).
  Eigen::Map<const Mat> dm(d, k.rows, cols), xm(xhat, k.rows, cols);
  if (dgamma)
    Eigen::Map<Eigen::RowVectorXf>(dgamma, cols) +=
        (dm.array() * xm.array()).colwise().sum().matrix();
  if (dbeta) Eigen::Map<Eigen::RowVectorXf>(dbeta, cols) += dm.colwise().sum();
  const float inv_g = 1.0f / float(g);
  ParallelParts(k.rows, k.min_rows_per_part, [&](int, int64_t r0, int64_t r1) {
    for (int64_t r = r0; r < r1; ++r) {
      for (int64_t s = 0; s < ng; ++s) {
        const int64_t off = r * cols + s * g;
        Seg dr(d + off, g);
        if (k.gamma) dr *= CSeg(k.gamma + s * g, g);
        CSeg xr(xhat + off, g);
        const float m1 = dr.sum() * inv_g;
        const float m2 = (dr * xr).sum() * inv_g;
        dr = rstd[r * ng + s] * (dr - m1 - xr * m2);
      }
    }
  });
}

void MishForward(const float* u, float* e, float* y, int64_t n) {
  CSeg ua(u, n);
  Seg ea(e, n), ya(y, n);
  ea = ua.min(20.0f).exp();
  ya = ea * (ea + 2.0f);
  ya = ua * ya / (ya + 2.0f);
}

void MishBackwardMul(const float* up, const float* ep, float* dp, int64_t n) {
  // Elementwise: any split over threads gives the same bits.
  ParallelParts(n, 16384, [&](int, int64_t i0, int64_t i1) {
#pragma omp simd
    for (int64_t i = i0; i < i1; ++i) {
      const float ex = ep[i];
      const float q = ex * (ex + 2.0f);
      const float t = q / (q + 2.0f);
      const float sig = ex / (1.0f + ex);
      dp[i] *= t + up[i] * (1.0f - t * t) * sig;
    }
  });
}

void SoftmaxGroups(float* x, int64_t n, int g, float* lse) {
  if (g == 8) {  // one SIMD packet per group (SimNorm)
    for (int64_t s = 0, k = 0; s < n; s += 8, ++k) {
      Eigen::Map<Eigen::Array<float, 8, 1>> v(x + s);
      const float m = v.maxCoeff();
      v = (v - m).exp();
      const float z = v.sum();
      v /= z;
      if (lse) lse[k] = m + std::log(z);
    }
    return;
  }
  for (int64_t s = 0, k = 0; s < n; s += g, ++k) {
    float* v = x + s;
    float m = v[0];
    for (int j = 1; j < g; ++j) m = std::max(m, v[j]);
    float z = 0.0f;
    for (int j = 0; j < g; ++j) {
      v[j] = std::exp(v[j] - m);
      z += v[j];
    }
    const float inv = 1.0f / z;
    for (int j = 0; j < g; ++j) v[j] *= inv;
    if (lse) lse[k] = m + std::log(z);
  }
}

void SoftmaxGroupsBackward(const float* y, float* dy, int64_t n, int g) {
  for (int64_t s = 0; s < n; s += g) {
    float dot = 0.0f;
    for (int j = 0; j < g; ++j) dot += dy[s + j] * y[s + j];
    for (int j = 0; j < g; ++j) dy[s + j] = y[s + j] * (dy[s + j] - dot);
  }
}

// Bernoulli(p) drops drawn as the gaps between them: the number of kept entries before the
// next drop is geometric, G = floor(log(U) / log(1 - p)) with U uniform in (0, 1], since
// P(G >= g) = P(U <= (1 - p)^g) = (1 - p)^g. The same distribution as one uniform per entry,
// with about p n draws instead of n (3M mask entries per 5M update: 2.8% of its time).
void DropoutMask(Rng& rng, float p, float* d, int64_t n) {
  const float keep = 1.0f / (1.0f - p);
  std::fill(d, d + n, keep);
  if (p <= 0.0f) return;
  if (p >= 1.0f) {
    std::fill(d, d + n, 0.0f);
    return;
  }
  const double inv_log_keep = 1.0 / std::log1p(-double(p));
  for (int64_t i = 0;; ++i) {
    const double gap = std::floor(std::log(1.0 - rng.Uniform()) * inv_log_keep);
    if (gap >= double(n - i)) break;
    i += int64_t(gap);
    d[i] = 0.0f;
  }
}

double SquaredNorm(const float* gp, int64_t total) {
  constexpr int kParts = 64;
  double part[kParts];
  ParallelParts(kParts, 8, [&](int, int64_t q0, int64_t q1) {
    for (int64_t q = q0; q < q1; ++q) {
      // Eight interleaved sums (lane i % 8 from the part's start), added in lane order: a
      // fixed order that vectorizes.
      const int64_t e0 = total * q / kParts, e1 = total * (q + 1) / kParts;
      double lane[8] = {0, 0, 0, 0, 0, 0, 0, 0};
      int64_t i = e0;
      for (; i + 8 <= e1; i += 8)
        for (int j = 0; j < 8; ++j) lane[j] += double(gp[i + j]) * gp[i + j];
      for (int j = 0; i < e1; ++i, ++j) lane[j] += double(gp[i]) * gp[i];
      double acc = 0.0;
      for (int j = 0; j < 8; ++j) acc += lane[j];
      part[q] = acc;
    }
  });
  double sq = 0.0;
  for (int q = 0; q < kParts; ++q) sq += part[q];
  return sq;
}

float ClipCoef(float norm, float max_norm) { return std::min(1.0f, max_norm / (norm + 1e-6f)); }

AdamStepScale::AdamStepScale(double beta1, double beta2, float epsilon, int64_t step)
    : b1(float(beta1)), b2(float(beta2)), eps(epsilon) {
  bc1 = 1.0f - static_cast<float>(std::pow(beta1, double(step)));
  bc2s = std::sqrt(1.0f - static_cast<float>(std::pow(beta2, double(step))));
}

// kernels.cpp builds with -fno-math-errno, so the square roots vectorize.
void SquashedGaussianForward(const float* out, const float* eps, int64_t n, int A, float lo,
                             float hi, float* a, float* log_std, int64_t ld) {
  const float span = hi - lo;
  for (int64_t r = 0; r < n; ++r) {
    for (int j = 0; j < A; ++j) {
      const float ls = lo + 0.5f * span * (std::tanh(out[r * 2 * A + A + j]) + 1.0f);
      if (log_std) log_std[r * ld + j] = ls;
      a[r * ld + j] = std::tanh(out[r * 2 * A + j] + std::exp(ls) * eps[r * A + j]);
    }
  }
}

void SquashedGaussianBackward(const float* out, const float* eps, const float* a,
                              const float* log_std, const float* da, const float* dls, int64_t ld,
                              int64_t n, int A, float lo, float hi, float* dout) {
  const float span = hi - lo;
  for (int64_t r = 0; r < n; ++r) {
    for (int j = 0; j < A; ++j) {
      const int64_t i = r * ld + j;
      const float du = da[i] * (1.0f - a[i] * a[i]);  // through a = tanh(u)
      const float dl = dls[i] + du * std::exp(log_std[i]) * eps[r * A + j];
      const float tx = std::tanh(out[r * 2 * A + A + j]);
      dout[r * 2 * A + j] = du;
      dout[r * 2 * A + A + j] = dl * 0.5f * span * (1.0f - tx * tx);
    }
  }
}

void AdamUpdate(const AdamStepScale& s, float lr, float coef, const float* __restrict gr,
                float* __restrict m, float* __restrict v, float* __restrict p, int64_t lo,
                int64_t hi) {
  const float b1 = s.b1, b2 = s.b2, eps = s.eps, bc2s = s.bc2s;
  const float step_size = lr / s.bc1;
#pragma omp simd
  for (int64_t i = lo; i < hi; ++i) {
    const float gi = gr[i] * coef;
    const float mi = m[i] * b1 + (1.0f - b1) * gi;
    const float vi = v[i] * b2 + (1.0f - b2) * gi * gi;
    m[i] = mi;
    v[i] = vi;
    const float denom = std::sqrt(vi) / bc2s + eps;
    p[i] -= step_size * (mi / denom);
  }
}

void PolyakAverage(float* __restrict t, const float* __restrict s, int64_t n, float tau) {
  // Elementwise, so the parallel split does not change any bit.
  ParallelParts(n, 65536, [&](int, int64_t i0, int64_t i1) {
#pragma omp simd
    for (int64_t i = i0; i < i1; ++i) t[i] += tau * (s[i] - t[i]);
  });
}

}  // namespace iwm::nn
