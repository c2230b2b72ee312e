#include "nn/conv_winograd.h"

#include <algorithm>
#include <cstring>

#include "nn/simd16.h"

namespace iwm::nn {

namespace {

using simd::Load;
using simd::Store;
using simd::v16;

constexpr int kTile = 3;   // outputs per tile side
constexpr int kAlpha = 5;  // input tile side (kTile + 3 - 1)
constexpr int kPts = kAlpha * kAlpha;

// Weight transform G (5 x 3), with B^T's row scales folded in: rows of the Lagrange
// construction for points 0, 1, -1, 2, infinity, divided by 2, 2, 6, 6, 1.
constexpr double kG[kAlpha][3] = {{0.5, 0.0, 0.0},
                                  {0.5, 0.5, 0.5},
                                  {1.0 / 6.0, -1.0 / 6.0, 1.0 / 6.0},
                                  {1.0 / 6.0, 1.0 / 3.0, 2.0 / 3.0},
                                  {0.0, 0.0, 1.0}};

// G k3 G^T of one 3x3 (phase) kernel, in double: out[x * 5 + y] is transform point (x, y).
void TransformKernel(const double k3[3][3], double* out) {
  double t1[kAlpha][3];  // G k3
  for (int x = 0; x < kAlpha; ++x)
    for (int b = 0; b < 3; ++b)
      t1[x][b] = kG[x][0] * k3[0][b] + kG[x][1] * k3[1][b] + kG[x][2] * k3[2][b];
  for (int x = 0; x < kAlpha; ++x)
    for (int y = 0; y < kAlpha; ++y)
      out[x * kAlpha + y] = t1[x][0] * kG[y][0] + t1[x][1] * kG[y][1] + t1[x][2] * kG[y][2];
}

// t = B^T x (B^T = [2 -1 -2 1 0; 0 2 1 -1 0; 0 -2 3 -1 0; 0 -1 0 1 0; 0 2 -1 -2 1]).
inline void InputT(v16 x0, v16 x1, v16 x2, v16 x3, v16 x4, v16* t0, v16* t1, v16* t2, v16* t3,
                   v16* t4) {
  const v16 two = {2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2};
  const v16 d13 = x3 - x1;
  *t0 = two * (x0 - x2) + d13;
  *t1 = two * x1 + x2 - x3;
  *t2 = 3.0f * x2 - two * x1 - x3;
  *t3 = d13;
  *t4 = two * (x1 - x3) - x2 + x4;
}

// y = A^T x (A^T = [1 1 1 1 0; 0 1 -1 2 0; 0 1 1 4 1]).
inline void OutputT(v16 x0, v16 x1, v16 x2, v16 x3, v16 x4, v16* y0, v16* y1, v16* y2) {
  const v16 s12 = x1 + x2;
  *y0 = x0 + s12 + x3;
  *y1 = x1 - x2 + 2.0f * x3;
  *y2 = s12 + 4.0f * x3 + x4;
}

// V = B^T d B of one 5x5 tile, d[i][j] = load(i, j); point (i, j) goes to dst + (5 i + j)
// pt_stride.
template <class L>
inline void InputTile(L&& load, float* dst, size_t pt_stride) {
  v16 tm[kAlpha][kAlpha];
#pragma GCC unroll 5
  for (int j = 0; j < kAlpha; ++j)
    InputT(load(0, j), load(1, j), load(2, j), load(3, j), load(4, j), &tm[0][j], &tm[1][j],
           &tm[2][j], &tm[3][j], &tm[4][j]);
#pragma GCC unroll 5
  for (int i = 0; i < kAlpha; ++i) {
    v16 v[kAlpha];
    InputT(tm[i][0], tm[i][1], tm[i][2], tm[i][3], tm[i][4], &v[0], &v[1], &v[2], &v[3], &v[4]);
#pragma GCC unroll 5
    for (int j = 0; j < kAlpha; ++j) Store(dst + (i * kAlpha + j) * pt_stride, v[j]);
  }
}

// y = A^T M A: the 3x3 tile of the 25 points at src (point (i, j) at src + (5 i + j) pt_stride).
inline void OutputTile(const float* src, size_t pt_stride, v16 y[kTile][kTile]) {
  v16 s[kTile][kAlpha];
  for (int j = 0; j < kAlpha; ++j) {
    v16 x[kAlpha];
    for (int i = 0; i < kAlpha; ++i) x[i] = Load(src + (i * kAlpha + j) * pt_stride);
    OutputT(x[0], x[1], x[2], x[3], x[4], &s[0][j], &s[1][j], &s[2][j]);
  }
  for (int i = 0; i < kTile; ++i)
    OutputT(s[i][0], s[i][1], s[i][2], s[i][3], s[i][4], &y[i][0], &y[i][1], &y[i][2]);
}

struct Dims {
  int t1, tiles, kk;  // tiles per side, tiles per image, 4 ci
};
Dims DimsOf(const ConvGeom& g) {
  Dims d;
  d.t1 = (g.ho + kTile - 1) / kTile;
  d.tiles = d.t1 * d.t1;
  d.kk = 4 * g.ci;
  return d;
}

// V[pt][t - t0][(p q) ci + c] for tiles [t0, t0 + nt) of one image (row-major tile order).
void TransformInput(const ConvGeom& g, const Dims& dm, const float* in, int t0, int nt,
                    float* vbuf) {
  const int ci = g.ci, hi = g.hi;
  const size_t pt_stride = size_t(nt) * dm.kk;
  for (int t = 0; t < nt; ++t) {
    const int ty = (t0 + t) / dm.t1, tx = (t0 + t) % dm.t1;
    for (int pq = 0; pq < 4; ++pq) {
      const int p = pq >> 1, q = pq & 1;
      // Input rows/columns 2 (3 t + i) + p of this phase; past the image they are zero.
      int rows[kAlpha], cols[kAlpha];
      for (int i = 0; i < kAlpha; ++i) {
        rows[i] = 2 * (kTile * ty + i) + p;
        cols[i] = 2 * (kTile * tx + i) + q;
      }
      const bool inside = rows[kAlpha - 1] < hi && cols[kAlpha - 1] < hi;
      for (int c0 = 0; c0 < ci; c0 += 16) {
        // Rows rs and columns cs apart: the image itself, or at its edge a zero-padded copy.
        const float* base;
        size_t rs, cs;
        alignas(64) float patch[kAlpha][kAlpha][16];
        if (inside) {
          base = in + (size_t(rows[0]) * hi + cols[0]) * ci + c0;
          rs = size_t(2) * hi * ci;
          cs = size_t(2) * ci;
        } else {
          for (int i = 0; i < kAlpha; ++i)
            for (int j = 0; j < kAlpha; ++j) {
              if (rows[i] < hi && cols[j] < hi)
                std::memcpy(patch[i][j], in + (size_t(rows[i]) * hi + cols[j]) * ci + c0,
                            sizeof(patch[i][j]));
              else
                std::memset(patch[i][j], 0, sizeof(patch[i][j]));
            }
          base = &patch[0][0][0];
          rs = kAlpha * 16;
          cs = 16;
        }
        InputTile([&](int i, int j) { return Load(base + j * cs + i * rs); },
                  vbuf + size_t(t) * dm.kk + pq * ci + c0, pt_stride);
      }
    }
  }
}

// The register block of both products: P rows of 16 NV columns of M (rows ldm apart) =
// (M if Acc, else 0) + sum over k < kk in order of x(p, k) U[k], x(p, k) = a[p ars + k aks],
// U rows ldu apart. The forward's V x U per point has ars = 4ci, aks = 1; the weight
// gradient's V^T Gd has ars = 1, aks = 4ci, k over the tiles.
template <int NV, int P, bool Acc = false>
inline void PointBlock(const float* a, size_t ars, size_t aks, int kk, const float* u, size_t ldu,
                       float* m, size_t ldm) {
  v16 acc[P][NV];
#pragma GCC unroll 16
  for (int p = 0; p < P; ++p)
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) acc[p][v] = Acc ? Load(m + p * ldm + 16 * v) : v16{};
  for (int k = 0; k < kk; ++k) {
    v16 w[NV];
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) w[v] = Load(u + size_t(k) * ldu + 16 * v);
#pragma GCC unroll 16
    for (int p = 0; p < P; ++p) {
      const float x = a[p * ars + k * aks];
#pragma GCC unroll 4
      for (int v = 0; v < NV; ++v) acc[p][v] += x * w[v];
    }
  }
#pragma GCC unroll 16
  for (int p = 0; p < P; ++p)
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) Store(m + p * ldm + 16 * v, acc[p][v]);
}

// Rows [0, nt) of one point's product; blocks of P tiles, then 7, 4, 1.
template <int NV, int P>
inline void PointRows(int nt, const float* a, int lda, int kk, const float* u, int ldu, float* m,
                      int ldm) {
  int t = 0;
  for (; t + P <= nt; t += P)
    PointBlock<NV, P>(a + size_t(t) * lda, lda, 1, kk, u, ldu, m + size_t(t) * ldm, ldm);
  for (; t + 7 <= nt; t += 7)
    PointBlock<NV, 7>(a + size_t(t) * lda, lda, 1, kk, u, ldu, m + size_t(t) * ldm, ldm);
  for (; t + 4 <= nt; t += 4)
    PointBlock<NV, 4>(a + size_t(t) * lda, lda, 1, kk, u, ldu, m + size_t(t) * ldm, ldm);
  for (; t < nt; ++t)
    PointBlock<NV, 1>(a + size_t(t) * lda, lda, 1, kk, u, ldu, m + size_t(t) * ldm, ldm);
}

template <int NV>
void Products(const Dims& dm, int nt, const float* vbuf, const float* u, float* mbuf) {
  constexpr int CO = 16 * NV;
  // 28 accumulators at most (NV = 2: 14 tiles); the same arithmetic for every tile.
  constexpr int P = NV == 1 ? 24 : NV == 2 ? 14 : 6;
  for (int pt = 0; pt < kPts; ++pt) {
    const float* a = vbuf + size_t(pt) * nt * dm.kk;
    const float* w = u + size_t(pt) * dm.kk * CO;
    float* m = mbuf + size_t(pt) * nt * CO;
    PointRows<NV, P>(nt, a, dm.kk, dm.kk, w, CO, m, CO);
  }
}

void TransformOutput(const ConvGeom& g, const Dims& dm, const float* mbuf, int t0, int nt,
                     const float* bias, bool relu, float* out) {
  const int co = g.co;
  const size_t pt_stride = size_t(nt) * co;
  const v16 zero = {};
  for (int t = 0; t < nt; ++t) {
    const int ty = (t0 + t) / dm.t1, tx = (t0 + t) % dm.t1;
    for (int c0 = 0; c0 < co; c0 += 16) {
      v16 y[kTile][kTile];
      OutputTile(mbuf + size_t(t) * co + c0, pt_stride, y);
      const v16 b = Load(bias + c0);
      for (int i = 0; i < kTile; ++i) {
        const int oy = kTile * ty + i;
        if (oy >= g.ho) break;
        for (int j = 0; j < kTile; ++j) {
          const int ox = kTile * tx + j;
          if (ox >= g.ho) break;
          v16 r = y[i][j] + b;
          if (relu) r = r > zero ? r : zero;
          Store(out + (size_t(oy) * g.ho + ox) * co + c0, r);
        }
      }
    }
  }
}

// Gd[pt][t][co] = G dY_t G^T for the 3x3 output-gradient tiles of one image (zero past ho).
// G rows: g0/2, (g0+g1+g2)/2, (g0-g1+g2)/6, (g0+2g1+4g2)/6, g2 (as kG, in float).
inline void GradT(v16 g0, v16 g1, v16 g2, v16* u0, v16* u1, v16* u2, v16* u3, v16* u4) {
  const v16 s02 = g0 + g2;
  *u0 = 0.5f * g0;
  *u1 = 0.5f * (s02 + g1);
  *u2 = (s02 - g1) * (1.0f / 6.0f);
  *u3 = (g0 + 2.0f * g1 + 4.0f * g2) * (1.0f / 6.0f);
  *u4 = g2;
}

void TransformGrad(const ConvGeom& g, const Dims& dm, const float* dout, float* gbuf) {
  const int co = g.co;
  const size_t pt_stride = size_t(dm.tiles) * co;
  for (int t = 0; t < dm.tiles; ++t) {
    const int ty = t / dm.t1, tx = t % dm.t1;
    for (int c0 = 0; c0 < co; c0 += 16) {
      v16 d[kTile][kTile];
      for (int i = 0; i < kTile; ++i)
        for (int j = 0; j < kTile; ++j) {
          const int oy = kTile * ty + i, ox = kTile * tx + j;
          d[i][j] =
              oy < g.ho && ox < g.ho ? Load(dout + (size_t(oy) * g.ho + ox) * co + c0) : v16{};
        }
      v16 tm[kAlpha][kTile];
      for (int j = 0; j < kTile; ++j)
        GradT(d[0][j], d[1][j], d[2][j], &tm[0][j], &tm[1][j], &tm[2][j], &tm[3][j], &tm[4][j]);
      float* dst = gbuf + size_t(t) * co + c0;
      for (int i = 0; i < kAlpha; ++i) {
        v16 v[kAlpha];
        GradT(tm[i][0], tm[i][1], tm[i][2], &v[0], &v[1], &v[2], &v[3], &v[4]);
        for (int j = 0; j < kAlpha; ++j) Store(dst + (i * kAlpha + j) * pt_stride, v[j]);
      }
    }
  }
}

template <int NV>
void GradProducts(const Dims& dm, const float* vbuf, const float* gbuf, float* mw) {
  constexpr int CO = 16 * NV;
  constexpr int KB = NV == 1 ? 24 : NV == 2 ? 12 : 6;
  for (int pt = 0; pt < kPts; ++pt) {
    const float* v = vbuf + size_t(pt) * dm.tiles * dm.kk;
    const float* gd = gbuf + size_t(pt) * dm.tiles * CO;
    float* m = mw + size_t(pt) * dm.kk * CO;
    int k = 0;
    // mw[pt][k0 .. k0 + KB)[co] += sum_t V[pt][t][k] Gd[pt][t][co], tiles in order.
    for (; k + KB <= dm.kk; k += KB)
      PointBlock<NV, KB, true>(v + k, 1, dm.kk, dm.tiles, gd, CO, m + k * CO, CO);
    for (; k + 4 <= dm.kk; k += 4)
      PointBlock<NV, 4, true>(v + k, 1, dm.kk, dm.tiles, gd, CO, m + k * CO, CO);
  }
}

}  // namespace

bool WinogradSupported(const ConvGeom& g) {
#if defined(__AVX512F__)
  return g.k == 5 && g.s == 2 && g.ci % 16 == 0 && g.ci > 0 &&
         (g.co == 16 || g.co == 32 || g.co == 64) && g.ho == (g.hi - 5) / 2 + 1;
#else
  (void)g;
  return false;
#endif
}

size_t WinogradWeightSize(const ConvGeom& g) { return size_t(kPts) * 4 * g.ci * g.co; }

void WinogradTransformWeights(const ConvGeom& g, const float* w, float* u) {
  const int ci = g.ci, co = g.co, kk = 4 * ci;
  for (int c = 0; c < ci; ++c)
    for (int pq = 0; pq < 4; ++pq)
      for (int o = 0; o < co; ++o) {
        const float* wk = w + (size_t(o) * ci + c) * 25;
        const int p = pq >> 1, q = pq & 1;
        double k3[3][3];  // the phase kernel, zero where 2a+p or 2b+q reaches 5
        for (int a = 0; a < 3; ++a)
          for (int b = 0; b < 3; ++b) {
            const int ky = 2 * a + p, kx = 2 * b + q;
            k3[a][b] = ky < 5 && kx < 5 ? double(wk[ky * 5 + kx]) : 0.0;
          }
        double t[kPts];
        TransformKernel(k3, t);
        for (int pt = 0; pt < kPts; ++pt)
          u[(size_t(pt) * kk + pq * ci + c) * co + o] = float(t[pt]);
      }
}

// Tiles per group: the group's transformed input (25 x 14 x 4ci floats, 179 KB at ci = 32)
// stays in L2 beside the transformed weights (409 KB) between transform and products.
constexpr int kGroup = 14;

size_t WinogradScratchSize(const ConvGeom& g) {
  const Dims dm = DimsOf(g);
  // Forward: one group's V and M; weight gradient: the whole image's V and Gd.
  return size_t(kPts) * dm.tiles * (dm.kk + g.co);
}

void WinogradForward(const ConvGeom& g, const float* in, const float* u, const float* bias,
                     bool relu, float* scratch, float* out) {
  const Dims dm = DimsOf(g);
  float* vbuf = scratch;
  float* mbuf = scratch + size_t(kPts) * std::min(kGroup, dm.tiles) * dm.kk;
  for (int t0 = 0; t0 < dm.tiles; t0 += kGroup) {
    const int nt = std::min(kGroup, dm.tiles - t0);
    TransformInput(g, dm, in, t0, nt, vbuf);
    ForVectorChannels(g.co, [&](auto v) { Products<decltype(v)::value>(dm, nt, vbuf, u, mbuf); });
    TransformOutput(g, dm, mbuf, t0, nt, bias, relu, out);
  }
}

void WinogradWeightGradAccumulate(const ConvGeom& g, const float* in, const float* dout,
                                  float* scratch, float* mw) {
  const Dims dm = DimsOf(g);
  float* vbuf = scratch;
  float* gbuf = scratch + size_t(kPts) * dm.tiles * dm.kk;
  TransformInput(g, dm, in, 0, dm.tiles, vbuf);
  TransformGrad(g, dm, dout, gbuf);
  ForVectorChannels(g.co, [&](auto v) { GradProducts<decltype(v)::value>(dm, vbuf, gbuf, mw); });
}

void WinogradWeightGradFinish(const ConvGeom& g, const float* mw, float* dw) {
  const int ci = g.ci, co = g.co, kk = 4 * ci;
  const size_t pt_stride = size_t(kk) * co;
  for (int pq = 0; pq < 4; ++pq) {
    const int p = pq >> 1, q = pq & 1;
    for (int c = 0; c < ci; ++c)
      for (int o0 = 0; o0 < co; o0 += 16) {
        v16 y[kTile][kTile];
        OutputTile(mw + size_t(pq * ci + c) * co + o0, pt_stride, y);
        for (int a = 0; a < kTile; ++a) {
          const int ky = 2 * a + p;
          if (ky >= 5) continue;
          for (int b = 0; b < kTile; ++b) {
            const int kx = 2 * b + q;
            if (kx >= 5) continue;
            for (int l = 0; l < 16; ++l)
              dw[(size_t(o0 + l) * 25 + ky * 5 + kx) * ci + c] += y[a][b][l];
          }
        }
      }
  }
}

size_t WinogradGradAccSize(const ConvGeom& g) { return WinogradWeightSize(g); }

namespace {

// ---- input gradient ----
// dX_pq[y][x] = sum_{a', b'} Z[y + a'][x + b'] W_pq[2 - a'][2 - b'], Z = dY padded by 2: a
// stride-1 3x3 convolution from co channels to 4 ci (phase, channel) outputs on a grid of
// ceil(hi / 2) phase rows, again as F(3x3, 3x3).
struct BDims {
  int t1, tiles, nn;  // tiles per side, tiles per image, 4 ci
};
BDims BDimsOf(const ConvGeom& g) {
  BDims d;
  d.t1 = ((g.hi + 1) / 2 + kTile - 1) / kTile;
  d.tiles = d.t1 * d.t1;
  d.nn = 4 * g.ci;
  return d;
}
constexpr int kBGroup = 14;

// Vb[pt][t - t0][o] for tiles [t0, t0 + nt): 5x5 windows of Z at (3 ty, 3 tx).
void BTransformInput(const ConvGeom& g, const BDims& dm, const float* dout, int t0, int nt,
                     float* vbuf) {
  const int co = g.co;
  const size_t pt_stride = size_t(nt) * co;
  for (int t = 0; t < nt; ++t) {
    const int ty = (t0 + t) / dm.t1, tx = (t0 + t) % dm.t1;
    const int y0 = kTile * ty - 2, x0 = kTile * tx - 2;
    const bool inside = y0 >= 0 && x0 >= 0 && y0 + kAlpha <= g.ho && x0 + kAlpha <= g.ho;
    for (int c0 = 0; c0 < co; c0 += 16) {
      auto load = [&](int i, int j) {
        const int yy = y0 + i, xx = x0 + j;
        return inside || (yy >= 0 && yy < g.ho && xx >= 0 && xx < g.ho)
                   ? Load(dout + (size_t(yy) * g.ho + xx) * co + c0)
                   : v16{};
      };
      InputTile(load, vbuf + size_t(t) * co + c0, pt_stride);
    }
  }
}

// din[2 y + p][2 x + q][c] = (A^T M A) for output column (p q) ci + c; every element of din
// belongs to exactly one phase position, so din is overwritten completely.
void BTransformOutput(const ConvGeom& g, const BDims& dm, const float* mbuf, int t0, int nt,
                      float* din) {
  const int nn = dm.nn, ci = g.ci, hi = g.hi;
  const size_t pt_stride = size_t(nt) * nn;
  for (int t = 0; t < nt; ++t) {
    const int ty = (t0 + t) / dm.t1, tx = (t0 + t) % dm.t1;
    for (int n0 = 0; n0 < nn; n0 += 16) {
      const int pq = n0 / ci, c0 = n0 % ci, p = pq >> 1, q = pq & 1;
      v16 r[kTile][kTile];
      OutputTile(mbuf + size_t(t) * nn + n0, pt_stride, r);
      for (int i = 0; i < kTile; ++i) {
        const int y = 2 * (kTile * ty + i) + p;
        if (y >= hi) break;
        for (int j = 0; j < kTile; ++j) {
          const int x = 2 * (kTile * tx + j) + q;
          if (x >= hi) break;
          Store(din + (size_t(y) * hi + x) * ci + c0, r[i][j]);
        }
      }
    }
  }
}

}  // namespace

size_t WinogradBackwardWeightSize(const ConvGeom& g) { return size_t(kPts) * g.co * 4 * g.ci; }

void WinogradTransformBackwardWeights(const ConvGeom& g, const float* w, float* ub) {
  const int ci = g.ci, co = g.co, nn = 4 * ci;
  for (int o = 0; o < co; ++o)
    for (int pq = 0; pq < 4; ++pq) {
      const int p = pq >> 1, q = pq & 1;
      for (int c = 0; c < ci; ++c) {
        const float* wk = w + (size_t(o) * ci + c) * 25;
        double k3[3][3];  // flipped phase kernel: F[a'][b'] = W_pq[2 - a'][2 - b']
        for (int a = 0; a < 3; ++a)
          for (int b = 0; b < 3; ++b) {
            const int ky = 2 * (2 - a) + p, kx = 2 * (2 - b) + q;
            k3[a][b] = ky < 5 && kx < 5 ? double(wk[ky * 5 + kx]) : 0.0;
          }
        double t[kPts];
        TransformKernel(k3, t);
        for (int pt = 0; pt < kPts; ++pt)
          ub[(size_t(pt) * co + o) * nn + pq * ci + c] = float(t[pt]);
      }
    }
}

size_t WinogradBackwardScratchSize(const ConvGeom& g) {
  const BDims dm = BDimsOf(g);
  return size_t(kPts) * std::min(kBGroup, dm.tiles) * (g.co + dm.nn);
}

void WinogradBackwardData(const ConvGeom& g, const float* dout, const float* ub, float* scratch,
                          float* din) {
  const BDims dm = BDimsOf(g);
  const int gmax = std::min(kBGroup, dm.tiles);
  float* vbuf = scratch;
  float* mbuf = scratch + size_t(kPts) * gmax * g.co;
  for (int t0 = 0; t0 < dm.tiles; t0 += kBGroup) {
    const int nt = std::min(kBGroup, dm.tiles - t0);
    BTransformInput(g, dm, dout, t0, nt, vbuf);
    for (int pt = 0; pt < kPts; ++pt) {
      const float* a = vbuf + size_t(pt) * nt * g.co;
      const float* w = ub + size_t(pt) * g.co * dm.nn;
      float* m = mbuf + size_t(pt) * nt * dm.nn;
      for (int n0 = 0; n0 < dm.nn; n0 += 32)  // 32 output columns per pass (nn % 64 == 0)
        PointRows<2, 14>(nt, a, g.co, g.co, w + n0, dm.nn, m + n0, dm.nn);
    }
    BTransformOutput(g, dm, mbuf, t0, nt, din);
  }
}

}  // namespace iwm::nn
