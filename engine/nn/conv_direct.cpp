#include "nn/conv_direct.h"

#include <algorithm>
#include <cstring>

#include "core/error.h"
#include "nn/simd16.h"

namespace iwm::nn {

namespace {

using simd::Load;
using simd::Store;
using simd::v16;

#ifdef __AVX512F__
constexpr bool kWide = true;  // 32 registers of 16 floats
#else
constexpr bool kWide = false;  // 16 registers of 8 floats: a v16 takes two
#endif

// Pixels per register block for V vectors of 16 channels.
template <int V>
constexpr int BlockPixels() {
  if (kWide) return V == 1 ? 8 : V == 2 ? 6 : 3;
  return V == 1 ? 4 : V == 2 ? 3 : 1;
}

// P consecutive output pixels (oy, ox0 .. ox0+P-1) of one image.
template <int V, int P>
inline void ForwardBlock(const ConvGeom& g, const float* in, int oy, int ox0, const float* wt,
                         const float* bias, bool relu, float* out) {
  constexpr int CO = 16 * V;
  v16 acc[P][V];
#pragma GCC unroll 16
  for (int p = 0; p < P; ++p)
#pragma GCC unroll 4
    for (int v = 0; v < V; ++v) acc[p][v] = Load(bias + 16 * v);
  const int kci = g.k * g.ci;
  const size_t row = size_t(g.hi) * g.ci, pix = size_t(g.s) * g.ci;
  const float* base = in + (size_t(oy) * g.s * g.hi + size_t(ox0) * g.s) * g.ci;
  for (int ky = 0; ky < g.k; ++ky) {
    const float* src = base + ky * row;
    const float* w = wt + size_t(ky) * kci * CO;
    for (int j = 0; j < kci; ++j) {
      v16 wv[V];
#pragma GCC unroll 4
      for (int v = 0; v < V; ++v) wv[v] = Load(w + size_t(j) * CO + 16 * v);
#pragma GCC unroll 16
      for (int p = 0; p < P; ++p) {
        const float x = src[p * pix + j];
#pragma GCC unroll 4
        for (int v = 0; v < V; ++v) acc[p][v] += x * wv[v];
      }
    }
  }
  float* o = out + (size_t(oy) * g.ho + ox0) * CO;
  const v16 zero = {};
#pragma GCC unroll 16
  for (int p = 0; p < P; ++p)
#pragma GCC unroll 4
    for (int v = 0; v < V; ++v) {
      v16 r = acc[p][v];
      if (relu) r = r > zero ? r : zero;
      Store(o + p * CO + 16 * v, r);
    }
}

template <int V, int P>
void ForwardRows(const ConvGeom& g, const float* in, const float* wt, const float* bias, bool relu,
                 float* out) {
  for (int oy = 0; oy < g.ho; ++oy) {
    if (g.ho < P) {
      for (int ox = 0; ox < g.ho; ++ox) ForwardBlock<V, 1>(g, in, oy, ox, wt, bias, relu, out);
      continue;
    }
    // Full blocks; the last one is shifted left to end at the row's end (it recomputes a
    // few pixels with the same arithmetic instead of running a slow one-pixel tail).
    for (int ox = 0; ox < g.ho; ox += P)
      ForwardBlock<V, P>(g, in, oy, std::min(ox, g.ho - P), wt, bias, relu, out);
  }
}

template <int V>
void ForwardImage(const ConvGeom& g, const float* in, const float* wt, const float* bias, bool relu,
                  float* out) {
  if constexpr (kWide && V == 2) {
    // 32 channels: up to 12 pixels x 2 vectors = 24 accumulators. The block width is chosen
    // per layer to cover a row with the least work (ceil(ho / P) blocks of P + ~2 pixels of
    // fixed cost each); every pixel gets the same arithmetic whatever P is.
    using Rows = void (*)(const ConvGeom&, const float*, const float*, const float*, bool, float*);
    constexpr int kP[] = {12, 10, 8, 7, 6};
    constexpr Rows kRows[] = {ForwardRows<V, 12>, ForwardRows<V, 10>, ForwardRows<V, 8>,
                              ForwardRows<V, 7>, ForwardRows<V, 6>};
    int best = 4;  // 6 pixels when the row is narrower than every block
    long best_cost = 1L << 30;
    for (int i = 0; i < 5; ++i) {
      if (kP[i] > g.ho) continue;
      const long cost = long((g.ho + kP[i] - 1) / kP[i]) * (kP[i] + 2);
      if (cost < best_cost) {
        best_cost = cost;
        best = i;
      }
    }
    kRows[best](g, in, wt, bias, relu, out);
  } else {
    ForwardRows<V, BlockPixels<V>()>(g, in, wt, bias, relu, out);
  }
}

// Input gradient of P consecutive output pixels (oy, ox0 ..) for kernel row ky and 2 x 16
// inputs starting at j: the sums over c stay in registers (acc[p][b]), then each pixel's
// part is added to din in pixel order (their input windows overlap when s < k).
template <int CO, int P>
inline void BackwardDataBlock(const ConvGeom& g, const float* dout, const float* wp, int oy,
                              int ox0, int ky, int j, int nb, float* din) {
  const int kci = g.k * g.ci;
  const size_t row = size_t(g.hi) * g.ci, wstride = size_t(g.k) * kci;
  v16 acc[P][2];
#pragma GCC unroll 8
  for (int p = 0; p < P; ++p) acc[p][0] = acc[p][1] = v16{};
  const float* d = dout + (size_t(oy) * g.ho + ox0) * CO;
  const float* w = wp + size_t(ky) * kci + j;
  for (int c = 0; c < CO; ++c) {
    const v16 w0 = Load(w + size_t(c) * wstride);
    const v16 w1 = nb > 1 ? Load(w + size_t(c) * wstride + 16) : v16{};
#pragma GCC unroll 8
    for (int p = 0; p < P; ++p) {
      const float dv = d[p * CO + c];
      acc[p][0] += dv * w0;
      acc[p][1] += dv * w1;
    }
  }
  float* base = din + (size_t(oy) * g.s + ky) * row + size_t(ox0) * g.s * g.ci + j;
  for (int p = 0; p < P; ++p) {
    float* dst = base + size_t(p) * g.s * g.ci;
    Store(dst, Load(dst) + acc[p][0]);
    if (nb > 1) Store(dst + 16, Load(dst + 16) + acc[p][1]);
  }
}

// Pixels [ox, ox + P) of output row oy, all kernel rows and input blocks.
template <int CO, int P>
inline void BackwardPixels(const ConvGeom& g, const float* dout, const float* wp, int oy, int ox,
                           float* din) {
  const int kci = g.k * g.ci;
  for (int ky = 0; ky < g.k; ++ky)
    for (int j = 0; j < kci; j += 32)
      BackwardDataBlock<CO, P>(g, dout, wp, oy, ox, ky, j, j + 32 <= kci ? 2 : 1, din);
}

// Each din element receives its pixels' parts in (oy, ox) order; blocks of 8, then 4, then
// single pixels (the block width is fixed by ho, so results do not depend on anything else).
template <int CO>
void BackwardImage(const ConvGeom& g, const float* dout, const float* wp, float* din) {
  constexpr int P = kWide ? 8 : 2;  // 8 pixels x 2 vectors: 16 accumulators
  constexpr int Q = kWide ? 4 : 1;  // tail blocks
  std::memset(din, 0, sizeof(float) * size_t(g.hi) * g.hi * g.ci);
  for (int oy = 0; oy < g.ho; ++oy) {
    int ox = 0;
    for (; ox + P <= g.ho; ox += P) BackwardPixels<CO, P>(g, dout, wp, oy, ox, din);
    for (; ox + Q <= g.ho; ox += Q) BackwardPixels<CO, Q>(g, dout, wp, oy, ox, din);
    for (; ox < g.ho; ++ox) BackwardPixels<CO, 1>(g, dout, wp, oy, ox, din);
  }
}

// Weight gradient, layers with ci % 16 == 0: dW[c][ky][j] += sum_p d_p[c] in_p[row(ky) + j]
// for 8 output channels x 2 x 16 inputs held in registers over all pixels of the image.
template <int CO>
void WeightGradImage(const ConvGeom& g, const float* in, const float* dout, float* dw) {
  const int kci = g.k * g.ci;
  const size_t row = size_t(g.hi) * g.ci, pix = size_t(g.s) * g.ci, wstride = size_t(g.k) * kci;
  const int np = g.ho * g.ho;
  for (int ky = 0; ky < g.k; ++ky)
    for (int j = 0; j < kci; j += 32) {
      const bool two = j + 32 <= kci;
      for (int c0 = 0; c0 < CO; c0 += 8) {
        v16 acc[8][2];
#pragma GCC unroll 8
        for (int c = 0; c < 8; ++c) acc[c][0] = acc[c][1] = v16{};
        for (int p = 0; p < np; ++p) {
          const int oy = p / g.ho, ox = p % g.ho;
          const float* src = in + (size_t(oy) * g.s + ky) * row + size_t(ox) * pix + j;
          const v16 x0 = Load(src);
          const v16 x1 = two ? Load(src + 16) : v16{};
          const float* d = dout + size_t(p) * CO + c0;
#pragma GCC unroll 8
          for (int c = 0; c < 8; ++c) {
            acc[c][0] += d[c] * x0;
            acc[c][1] += d[c] * x1;
          }
        }
        for (int c = 0; c < 8; ++c) {
          float* dst = dw + size_t(c0 + c) * wstride + size_t(ky) * kci + j;
          Store(dst, Load(dst) + acc[c][0]);
          if (two) Store(dst + 16, Load(dst + 16) + acc[c][1]);
        }
      }
    }
}

// Weight gradient of a one-channel first layer: per kernel row, k x CO sums in registers.
template <int CO, int K>
void WeightGradImage1(const ConvGeom& g, const float* in, const float* dout, float* dw) {
  constexpr int V = CO / 16;
  const int np = g.ho * g.ho;
  for (int ky = 0; ky < K; ++ky) {
    v16 acc[K][V];
#pragma GCC unroll 8
    for (int kx = 0; kx < K; ++kx)
      for (int v = 0; v < V; ++v) acc[kx][v] = v16{};
    for (int p = 0; p < np; ++p) {
      const int oy = p / g.ho, ox = p % g.ho;
      const float* src = in + (size_t(oy) * g.s + ky) * g.hi + size_t(ox) * g.s;
      v16 d[V];
      for (int v = 0; v < V; ++v) d[v] = Load(dout + size_t(p) * CO + 16 * v);
#pragma GCC unroll 8
      for (int kx = 0; kx < K; ++kx)
        for (int v = 0; v < V; ++v) acc[kx][v] += src[kx] * d[v];
    }
    // dw layout [co][ky][kx] (ci = 1): scatter the channel vectors.
    for (int kx = 0; kx < K; ++kx)
      for (int v = 0; v < V; ++v)
        for (int c = 0; c < 16; ++c) dw[size_t(16 * v + c) * K * K + ky * K + kx] += acc[kx][v][c];
  }
}

}  // namespace

// Only with AVX-512: compiled for AVX2, the 16-float vectors go through memory (GCC warns
// -Wpsabi) and a 5M encoder update measured 30x slower than im2col + GEMM (Encode256:
// 5051 ms vs 169 ms, x86-64-v3 build, 2026-12-14), so such builds keep im2col + GEMM.
bool DirectConvSupported(int co) {
#if defined(__AVX512F__)
  return co == 16 || co == 32 || co == 64;
#else
  (void)co;
  return false;
#endif
}

void DirectConvForward(const ConvGeom& g, const float* in, const float* wt, const float* bias,
                       bool relu, float* out) {
  ForVectorChannels(g.co,
                    [&](auto v) { ForwardImage<decltype(v)::value>(g, in, wt, bias, relu, out); });
}

void DirectConvWeightGrad(const ConvGeom& g, const float* in, const float* dout, float* dw) {
  IWM_CHECK(g.ci != 1 || g.k == 7, "DirectConvWeightGrad: first layer kernel ", g.k,
            " (expected 7)");
  ForVectorChannels(g.co, [&](auto v) {
    constexpr int kCo = 16 * decltype(v)::value;
    if (g.ci == 1) {
      WeightGradImage1<kCo, 7>(g, in, dout, dw);
    } else {
      WeightGradImage<kCo>(g, in, dout, dw);
    }
  });
}

void DirectConvBackwardData(const ConvGeom& g, const float* dout, const float* wp, float* din) {
  ForVectorChannels(g.co,
                    [&](auto v) { BackwardImage<16 * decltype(v)::value>(g, dout, wp, din); });
}

}  // namespace iwm::nn
