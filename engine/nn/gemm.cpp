#include "nn/gemm.h"

#include <Eigen/Core>
#include <algorithm>
#include <cstdlib>
#include <cstring>

#include "core/error.h"
#include "core/thread_pool.h"
#include "nn/tensor.h"
#ifdef __AVX512F__
#include <immintrin.h>
#endif

namespace iwm::nn {

namespace {
// Below this many FLOPs a hand-off to the pool costs more than it saves.
constexpr double kSerialFlops = 4.0e6;

struct Job {
  Op op_a, op_b;
  int m, n, k;
  float alpha, beta;
  const float* a;
  int lda;
  const float* b;
  int ldb;
  float* c;
  int ldc;
};

void CheckArgs(const Job& g) {
  IWM_CHECK(g.m >= 0 && g.n >= 0 && g.k >= 0, "nn.gemm: negative size (got m=", g.m, " n=", g.n,
            " k=", g.k, ")");
  const int a_cols = g.op_a == Op::kN ? g.k : g.m, b_cols = g.op_b == Op::kN ? g.n : g.k;
  IWM_CHECK(
      g.lda >= std::max(1, a_cols) && g.ldb >= std::max(1, b_cols) && g.ldc >= std::max(1, g.n),
      "nn.gemm: leading dimension too small (got lda=", g.lda, " ldb=", g.ldb, " ldc=", g.ldc,
      ", expected >= ", a_cols, ", ", b_cols, ", ", g.n, ")");
}

// C = beta * C (k == 0: the product is empty).
void ScaleC(const Job& g) {
  for (int i = 0; i < g.m; ++i) {
    float* c = g.c + size_t(i) * g.ldc;
    if (g.beta == 0.0f) {
      std::fill(c, c + g.n, 0.0f);
    } else if (g.beta != 1.0f) {
      for (int j = 0; j < g.n; ++j) c[j] *= g.beta;
    }
  }
}

#ifdef __AVX512F__
constexpr int kMR = 14;  // rows per microkernel tile
constexpr int kNR = 32;  // columns per tile (two zmm)
// Largest K block. 256, 384 and 512 measured within noise of each other at the agent's
// shapes (1 thread, 2026-12-15); 512 keeps K <= 512 products in one pass over C.
constexpr int kKC = 512;
constexpr int kMC = kMR * 12;
constexpr int kNC = 512;

// Grow-only, 64-byte aligned packing buffers, one set per thread (the pool's workers live
// as long as the pool, so steady-state products do not allocate or page-fault).
struct PackBuf {
  float* p = nullptr;
  size_t cap = 0;
  ~PackBuf() { std::free(p); }
  float* Get(size_t n) {
    n += 32;  // slack: the 16-wide stores of a 14-row panel run 2 floats past its end
    if (n > cap) {
      std::free(p);
      cap = (n + 15) / 16 * 16;
      p = static_cast<float*>(std::aligned_alloc(64, cap * sizeof(float)));
      IWM_CHECK(p != nullptr, "nn.gemm: out of memory for a packing buffer (", cap, " floats)");
    }
    return p;
  }
};
thread_local PackBuf tl_a, tl_b;

inline __mmask16 Mask(int n) {
  return n >= 16 ? __mmask16(0xFFFF) : __mmask16((1u << std::max(n, 0)) - 1u);
}

// out[j] = column j of the 16 x 16 block in[0..15] (rows): unpack, shuffle within 128-bit
// lanes, then two rounds of lane shuffles.
inline void Transpose16(const __m512 in[16], __m512 out[16]) {
  __m512 t[16], u[16];
  for (int a = 0; a < 8; ++a) {
    t[2 * a] = _mm512_unpacklo_ps(in[2 * a], in[2 * a + 1]);
    t[2 * a + 1] = _mm512_unpackhi_ps(in[2 * a], in[2 * a + 1]);
  }
  for (int b = 0; b < 4; ++b) {  // u[4b + c], lane l: column 4l + c of rows 4b..4b+3
    u[4 * b + 0] = _mm512_shuffle_ps(t[4 * b], t[4 * b + 2], 0x44);
    u[4 * b + 1] = _mm512_shuffle_ps(t[4 * b], t[4 * b + 2], 0xEE);
    u[4 * b + 2] = _mm512_shuffle_ps(t[4 * b + 1], t[4 * b + 3], 0x44);
    u[4 * b + 3] = _mm512_shuffle_ps(t[4 * b + 1], t[4 * b + 3], 0xEE);
  }
  for (int c = 0; c < 4; ++c) {
    const __m512 w1 = _mm512_shuffle_f32x4(u[c], u[4 + c], 0x88);
    const __m512 w2 = _mm512_shuffle_f32x4(u[c], u[4 + c], 0xDD);
    const __m512 w3 = _mm512_shuffle_f32x4(u[8 + c], u[12 + c], 0x88);
    const __m512 w4 = _mm512_shuffle_f32x4(u[8 + c], u[12 + c], 0xDD);
    out[c] = _mm512_shuffle_f32x4(w1, w3, 0x88);
    out[8 + c] = _mm512_shuffle_f32x4(w1, w3, 0xDD);
    out[4 + c] = _mm512_shuffle_f32x4(w2, w4, 0x88);
    out[12 + c] = _mm512_shuffle_f32x4(w2, w4, 0xDD);
  }
}

// cols[j] = src[0..15][j] for j < kr: `valid` rows of kr floats (stride ld), zero beyond.
inline void LoadTransposed(const float* src, int ld, int valid, int kr, __m512 cols[16]) {
  const __mmask16 km = Mask(kr);
  __m512 rows[16];
  for (int r = 0; r < 16; ++r)
    rows[r] = r < valid ? _mm512_maskz_loadu_ps(km, src + size_t(r) * ld) : _mm512_setzero_ps();
  Transpose16(rows, cols);
}

// Rows [i0, i0 + mc) x depth [p0, p0 + kc) of op(A) into panels of kMR rows, k-major
// (ap[panel * kc * kMR + p * kMR + r]); rows past mc are zero.
void PackA(const Job& g, int i0, int mc, int p0, int kc, float* ap) {
  for (int ir = 0; ir < mc; ir += kMR) {
    const int mr = std::min(kMR, mc - ir);
    const __mmask16 mask = Mask(mr);
    float* dst = ap + size_t(ir / kMR) * kc * kMR;
    if (g.op_a == Op::kT) {  // element (i, p) at a[p * lda + i]: rows are contiguous
      const float* src = g.a + size_t(p0) * g.lda + i0 + ir;
      for (int p = 0; p < kc; ++p)
        _mm512_storeu_ps(dst + p * kMR, _mm512_maskz_loadu_ps(mask, src + size_t(p) * g.lda));
    } else {  // element (i, p) at a[i * lda + p]: transpose 16 x 16 blocks
      const float* src = g.a + size_t(i0 + ir) * g.lda + p0;
      __m512 cols[16];
      for (int p = 0; p < kc; p += 16) {
        const int kr = std::min(16, kc - p);
        LoadTransposed(src + p, g.lda, mr, kr, cols);
        for (int j = 0; j < kr; ++j) _mm512_storeu_ps(dst + (p + j) * kMR, cols[j]);
      }
    }
  }
}

// Depth [p0, p0 + kc) x columns [j0, j0 + nc) of op(B) into panels of kNR columns, k-major
// (bp[panel * kc * kNR + p * kNR + j]); columns past nc are zero.
void PackB(const Job& g, int p0, int kc, int j0, int nc, float* bp) {
  for (int jr = 0; jr < nc; jr += kNR) {
    const int nr = std::min(kNR, nc - jr);
    const __mmask16 m0 = Mask(nr), m1 = Mask(nr - 16);
    float* dst = bp + size_t(jr / kNR) * kc * kNR;
    if (g.op_b == Op::kN) {  // element (p, j) at b[p * ldb + j]
      const float* src = g.b + size_t(p0) * g.ldb + j0 + jr;
      for (int p = 0; p < kc; ++p) {
        const float* s = src + size_t(p) * g.ldb;
        _mm512_store_ps(dst + p * kNR, _mm512_maskz_loadu_ps(m0, s));
        _mm512_store_ps(dst + p * kNR + 16, _mm512_maskz_loadu_ps(m1, s + 16));
      }
    } else {  // element (p, j) at b[j * ldb + p]: transpose 16 x 16 blocks per half panel
      __m512 cols[16];
      for (int h = 0; h < 2; ++h) {
        const int valid = std::min(16, nr - 16 * h);
        if (valid <= 0) {
          for (int p = 0; p < kc; ++p) _mm512_store_ps(dst + p * kNR + 16, _mm512_setzero_ps());
          continue;
        }
        const float* src = g.b + size_t(j0 + jr + 16 * h) * g.ldb + p0;
        for (int p = 0; p < kc; p += 16) {
          const int kr = std::min(16, kc - p);
          LoadTransposed(src + p, g.ldb, valid, kr, cols);
          for (int j = 0; j < kr; ++j) _mm512_store_ps(dst + (p + j) * kNR + 16 * h, cols[j]);
        }
      }
    }
  }
}

// One kMR x kNR tile: acc = A_panel * B_panel over kc, then
// C = alpha * acc (beta == 0) or alpha * acc + beta * C, for `rows` rows and masked columns.
void Kernel(int kc, const float* __restrict a, const float* __restrict b, float* c, int ldc,
            int rows, __mmask16 m0, __mmask16 m1, float alpha, float beta) {
  __m512 c0[kMR], c1[kMR];
#pragma GCC unroll 14
  for (int r = 0; r < kMR; ++r) c0[r] = c1[r] = _mm512_setzero_ps();
  for (int p = 0; p < kc; ++p) {
    const __m512 b0 = _mm512_load_ps(b), b1 = _mm512_load_ps(b + 16);
#pragma GCC unroll 14
    for (int r = 0; r < kMR; ++r) {
      const __m512 av = _mm512_set1_ps(a[r]);
      c0[r] = _mm512_fmadd_ps(av, b0, c0[r]);
      c1[r] = _mm512_fmadd_ps(av, b1, c1[r]);
    }
    a += kMR;
    b += kNR;
  }
  const __m512 va = _mm512_set1_ps(alpha), vb = _mm512_set1_ps(beta);
#pragma GCC unroll 14
  for (int r = 0; r < kMR; ++r) {
    if (r >= rows) break;
    float* cr = c + size_t(r) * ldc;
    __m512 x0 = c0[r], x1 = c1[r];
    if (beta == 0.0f) {
      if (alpha != 1.0f) {
        x0 = _mm512_mul_ps(va, x0);
        x1 = _mm512_mul_ps(va, x1);
      }
    } else {
      __m512 o0 = _mm512_maskz_loadu_ps(m0, cr), o1 = _mm512_maskz_loadu_ps(m1, cr + 16);
      if (beta != 1.0f) {
        o0 = _mm512_mul_ps(vb, o0);
        o1 = _mm512_mul_ps(vb, o1);
      }
      x0 = _mm512_fmadd_ps(va, x0, o0);
      x1 = _mm512_fmadd_ps(va, x1, o1);
    }
    _mm512_mask_storeu_ps(cr, m0, x0);
    _mm512_mask_storeu_ps(cr + 16, m1, x1);
  }
}

// C rows [i_begin, i_end) x columns [j_begin, j_end).
void GemmBlock(const Job& g, int i_begin, int i_end, int j_begin, int j_end) {
  if (i_begin >= i_end || j_begin >= j_end) return;
  const int nkb = (g.k + kKC - 1) / kKC;
  const int kc_even = (g.k + nkb - 1) / nkb;  // K blocks depend on k only (determinism)
  const int mc_max = std::min(kMC, i_end - i_begin);
  float* ap = tl_a.Get(size_t((mc_max + kMR - 1) / kMR) * kMR * kc_even);
  const int nc_max = std::min(kNC, j_end - j_begin);
  float* bp = tl_b.Get(size_t((nc_max + kNR - 1) / kNR) * kNR * kc_even);
  for (int jc = j_begin; jc < j_end; jc += kNC) {
    const int nc = std::min(kNC, j_end - jc);
    for (int pc = 0; pc < g.k; pc += kc_even) {
      const int kc = std::min(kc_even, g.k - pc);
      const float beta = pc == 0 ? g.beta : 1.0f;
      PackB(g, pc, kc, jc, nc, bp);
      for (int ic = i_begin; ic < i_end; ic += kMC) {
        const int mc = std::min(kMC, i_end - ic);
        PackA(g, ic, mc, pc, kc, ap);
        for (int jr = 0; jr < nc; jr += kNR) {
          const __mmask16 m0 = Mask(nc - jr), m1 = Mask(nc - jr - 16);
          const float* bpan = bp + size_t(jr / kNR) * kc * kNR;
          for (int ir = 0; ir < mc; ir += kMR)
            Kernel(kc, ap + size_t(ir / kMR) * kc * kMR, bpan,
                   g.c + size_t(ic + ir) * g.ldc + jc + jr, g.ldc, std::min(kMR, mc - ir), m0, m1,
                   g.alpha, beta);
        }
      }
    }
  }
}

void Run(const Job& g, int nt) {
  const int tiles_n = (g.n + kNR - 1) / kNR, tiles_m = (g.m + kMR - 1) / kMR;
  if (nt <= 1) {
    GemmBlock(g, 0, g.m, 0, g.n);
    return;
  }
  // Split the dimension whose packing each thread would otherwise repeat: splitting rows
  // repeats B's packing (n k), splitting columns repeats A's (m k).
  struct Split {
    const Job* g;
    int nt, tiles_m, tiles_n;
    bool rows;
  } sp{&g, nt, tiles_m, tiles_n, tiles_n < 2 * nt || (g.m > g.n && tiles_m >= 2 * nt)};
  // One captured pointer, so the std::function stays inline (no allocation per product).
  GlobalPool().ParallelFor(size_t(nt), [s = &sp](size_t t, int) {
    const Job& g = *s->g;
    if (s->rows) {
      const int b = int(s->tiles_m * t / s->nt), e = int(s->tiles_m * (t + 1) / s->nt);
      GemmBlock(g, b * kMR, std::min(g.m, e * kMR), 0, g.n);
    } else {
      const int b = int(s->tiles_n * t / s->nt), e = int(s->tiles_n * (t + 1) / s->nt);
      GemmBlock(g, 0, g.m, b * kNR, std::min(g.n, e * kNR));
    }
  });
}
#endif

using CMap = Eigen::Map<const Mat, 0, Eigen::OuterStride<>>;
using MMap = Eigen::Map<Mat, 0, Eigen::OuterStride<>>;

// Rows [i0, i1) of C with Eigen's (single-threaded) product.
void EigenRows(const Job& g, int i0, int i1) {
  const int rows = i1 - i0;
  if (rows <= 0) return;
  MMap C(g.c + size_t(i0) * g.ldc, rows, g.n, Eigen::OuterStride<>(g.ldc));
  if (g.beta == 0.0f) {
    C.setZero();
  } else if (g.beta != 1.0f) {
    C *= g.beta;
  }
  const int b_rows = g.op_b == Op::kN ? g.k : g.n, b_cols = g.op_b == Op::kN ? g.n : g.k;
  CMap B(g.b, b_rows, b_cols, Eigen::OuterStride<>(g.ldb));
  if (g.op_a == Op::kN) {
    CMap A(g.a + size_t(i0) * g.lda, rows, g.k, Eigen::OuterStride<>(g.lda));
    if (g.op_b == Op::kN)
      C.noalias() += g.alpha * (A * B);
    else
      C.noalias() += g.alpha * (A * B.transpose());
  } else {
    CMap A(g.a + i0, g.k, rows, Eigen::OuterStride<>(g.lda));
    if (g.op_b == Op::kN)
      C.noalias() += g.alpha * (A.transpose() * B);
    else
      C.noalias() += g.alpha * (A.transpose() * B.transpose());
  }
}

void RunEigen(const Job& g, int nt) {
  if (nt <= 1) {
    EigenRows(g, 0, g.m);
    return;
  }
  struct Split {
    const Job* g;
    int nt;
  } sp{&g, nt};
  GlobalPool().ParallelFor(size_t(nt), [s = &sp](size_t t, int) {
    EigenRows(*s->g, int(s->g->m * t / s->nt), int(s->g->m * (t + 1) / s->nt));
  });
}
}  // namespace

bool GemmNative() {
#ifdef __AVX512F__
  // IWM_GEMM_EIGEN=1 forces the Eigen path (for comparisons and for bisecting numerics).
  static const bool forced = [] {
    const char* e = std::getenv("IWM_GEMM_EIGEN");
    return e != nullptr && e[0] == '1';
  }();
  return !forced;
#else
  return false;
#endif
}

int GemmThreadsFor(int m, int n, int k, int threads) {
  if (threads <= 1 || 2.0 * m * n * k < kSerialFlops) return 1;
  threads = std::min(threads, GlobalThreads());
  // No more parts than row tiles or column tiles (whichever is larger) of 16.
  const int parts = std::max((m + 15) / 16, (n + 15) / 16);
  return std::max(1, std::min(threads, parts));
}

void Gemm(Op op_a, Op op_b, int m, int n, int k, float alpha, const float* a, int lda,
          const float* b, int ldb, float beta, float* c, int ldc, int threads) {
  const Job g{op_a, op_b, m, n, k, alpha, beta, a, lda, b, ldb, c, ldc};
  CheckArgs(g);
  if (m == 0 || n == 0) return;
  if (k == 0 || alpha == 0.0f) {
    ScaleC(g);
    return;
  }
  const int nt = GemmThreadsFor(m, n, k, threads);
#ifdef __AVX512F__
  if (GemmNative()) return Run(g, nt);
#endif
  RunEigen(g, nt);
}

}  // namespace iwm::nn
