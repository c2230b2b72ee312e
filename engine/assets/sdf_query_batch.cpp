// The SDF's batched query (Sdf::Query): eight points at a time across SIMD lanes (AVX-512
// builds; the portable build keeps a scalar loop, see below). Every value
// and gradient is bit-identical to the scalar Sample (Value, ValueAndGradient): the lanes run
// the same expressions in the same order (so the compiler contracts them into the same fused
// multiply-adds), and what is not the same for all lanes (the block table, the corner loads,
// the exact cells, points beyond the lattice) runs per lane with Sample's own code.
// Threading: const, no shared scratch (all buffers are on the stack).
#include <immintrin.h>

#include <algorithm>

#include "assets/sdf.h"
#include "core/thread_pool.h"

// The lane helpers below are inline in this file only: their vector ABI does not matter.
#pragma GCC diagnostic ignored "-Wpsabi"

namespace iwm::assets {

#if defined(__AVX512F__) && defined(__AVX512DQ__)
namespace {

constexpr int kW = 8;  // lanes: one AVX-512 register of doubles
typedef double VD __attribute__((vector_size(8 * kW)));
typedef int64_t VL __attribute__((vector_size(8 * kW)));

inline VD Splat(double d) {
  VD r;
  for (int l = 0; l < kW; ++l) r[l] = d;
  return r;
}
inline VL SplatL(int64_t d) {
  VL r;
  for (int l = 0; l < kW; ++l) r[l] = d;
  return r;
}

// Hardware gathers; the lanes' 64-bit indices count elements of base.
inline VD GatherF64(const double* base, const VL& idx) {
  return (VD)_mm512_i64gather_pd((__m512i)idx, base, 8);
}
inline VL GatherI32(const int32_t* base, const VL& idx) {
  return (VL)_mm512_cvtepi32_epi64(_mm512_i64gather_epi32((__m512i)idx, base, 4));
}
inline VD Sqrt(const VD& x) { return (VD)_mm512_sqrt_pd((__m512d)x); }
// The int16 pairs base[idx], base[idx + 1] of the lanes, as doubles (exact).
inline void GatherPairs(const int16_t* base, const VL& idx, VD* first, VD* second) {
  const int* b = reinterpret_cast<const int*>(base);
  const __m256i w = _mm512_i64gather_epi32((__m512i)idx, b, 2);
  *first = (VD)_mm512_cvtepi32_pd(_mm256_srai_epi32(_mm256_slli_epi32(w, 16), 16));
  *second = (VD)_mm512_cvtepi32_pd(_mm256_srai_epi32(w, 16));
}

}  // namespace

void Sdf::Query(const double* points, int64_t n, double* values, double* gradients) const {
  constexpr int sx = kBlockPts * kBlockPts, sy = kBlockPts;
  const int c1 = nb_[1] + 1, c2 = nb_[2] + 1;
  const int csx = c1 * c2, csy = c2;
  const VD zero = Splat(0.0), one = Splat(1.0);
  VD org[3], hi[3];
  VL last[3];
  for (int k = 0; k < 3; ++k) {
    org[k] = Splat(origin_[k]);
    const double nk = nb_[k] * kBlock;
    hi[k] = Splat(nk * (1 - 1e-12));
    last[k] = SplatL(nb_[k] * kBlock - 1);
  }
  const VD inv_h = Splat(inv_h_), h = Splat(h_);
  const VD inv_fine = Splat(1.0 / h_), inv_coarse = Splat(1.0 / (kBlock * h_));
  const VD scale = Splat(scale_);
  const VL nb1 = SplatL(nb_[1]), nb2 = SplatL(nb_[2]);
  const int64_t groups = n / kW;
  VL stride3;
  for (int l = 0; l < kW; ++l) stride3[l] = 3 * l;
  // Large scattered batches: the next group's block entries are requested ahead.
  const bool prefetch = n >= 4096;
  double gscratch[3 * kW];
  // Exact cells are answered after each chunk of groups, in stages that request each level of
  // their chain of lookups (cell rank -> face-list range -> face indices -> triangles) for all
  // of the chunk's exact points before any is used, so the cache misses overlap.
  struct Pending {
    int64_t i;
    int fb, cell, rank;
    double corner[8], frac[3];
  };
  constexpr int kChunkGroups = 8;
  Pending pending[kChunkGroups * kW];
  int num_pending = 0;
  auto finish = [&] {
    for (int j = 0; j < num_pending; ++j) {
      Pending& e = pending[j];
      e.rank = ExactRank(e.fb, e.cell);
      __builtin_prefetch(&xoff_[e.rank]);
      __builtin_prefetch(&list_begin_[e.fb]);
    }
    for (int j = 0; j < num_pending; ++j) __builtin_prefetch(&xidx_[xoff_[pending[j].rank]]);
    for (int j = 0; j < num_pending; ++j) {
      const Pending& e = pending[j];
      const int32_t* table = &list_[list_begin_[e.fb]];
      const uint16_t* idx = &xidx_[xoff_[e.rank]];
      const int nf = static_cast<int>(xoff_[e.rank + 1] - xoff_[e.rank]);
      for (int k = 0; k < nf; ++k) __builtin_prefetch(&table[idx[k]]);
    }
    for (int j = 0; j < num_pending; ++j) {
      const Pending& e = pending[j];
      const int32_t* table = &list_[list_begin_[e.fb]];
      const uint16_t* idx = &xidx_[xoff_[e.rank]];
      const int nf = static_cast<int>(xoff_[e.rank + 1] - xoff_[e.rank]);
      for (int k = 0; k < nf; ++k) {
        const double* t = &tri_[kTriStride * static_cast<size_t>(table[idx[k]])];
        __builtin_prefetch(t);
        __builtin_prefetch(t + 8);
      }
    }
    for (int j = 0; j < num_pending; ++j) {
      const Pending& e = pending[j];
      const double* x = points + 3 * e.i;
      values[e.i] = Exact(x, e.fb, e.cell, e.corner, e.frac, values[e.i],
                          gradients ? gradients + 3 * e.i : nullptr);
    }
    num_pending = 0;
  };
  for (int64_t gi = 0; gi < groups; ++gi) {
    if (gi % kChunkGroups == 0 && num_pending > 0) {
      finish();
    }
    const double* P = points + 3 * kW * gi;
    double* V = values + kW * gi;
    double* G = gradients ? gradients + 3 * kW * gi : gscratch;
    if (prefetch && gi + 2 < groups) {
      // Block entries two groups ahead, the cells of the next group (its entries came one
      // group ago).
      const double* Q = P + 6 * kW;
      for (int l = 0; l < kW; ++l) __builtin_prefetch(BlockEntry(Q + 3 * l));
      const double* R = P + 3 * kW;
      for (int l = 0; l < kW; ++l) {
        const double* q = R + 3 * l;
        const int32_t fb = *static_cast<const int32_t*>(BlockEntry(q));
        if (fb < 0) continue;
        int lc[3];
        for (int k = 0; k < 3; ++k) {
          const double u = (q[k] - origin_[k]) * inv_h_;
          lc[k] = ClampCell(u, nb_[k] * kBlock) & 7;
        }
        const int16_t* cell = &fine_[static_cast<size_t>(fb) * kBlockVals] +
                              (lc[0] * kBlockPts + lc[1]) * kBlockPts + lc[2];
        __builtin_prefetch(cell);
        __builtin_prefetch(cell + sx);
      }
    }
    VD x[3];
    for (int k = 0; k < 3; ++k) x[k] = GatherF64(P + k, stride3);
    // A lane with a NaN or infinite coordinate: the whole group takes the scalar path.
    const VL finite = ((x[0] - x[0]) == zero) & ((x[1] - x[1]) == zero) & ((x[2] - x[2]) == zero);
    bool all_finite = true;
    for (int l = 0; l < kW; ++l) all_finite &= finite[l] != 0;
    if (!all_finite) {
      for (int l = 0; l < kW; ++l) V[l] = Sample(P[3 * l], P[3 * l + 1], P[3 * l + 2], G + 3 * l);
      continue;
    }
    VD c[3], out[3], f[3];
    VL ci[3];
    VL outside = SplatL(0);
    for (int k = 0; k < 3; ++k) {
      const VD u = (x[k] - org[k]) * inv_h;
      // std::clamp(u, 0, hi): u < 0 ? 0 : (hi < u ? hi : u).
      c[k] = u < zero ? zero : (hi[k] < u ? hi[k] : u);
      out[k] = (u - c[k]) * h;
      outside |= out[k] != zero;
      VL t = __builtin_convertvector(c[k], VL);
      ci[k] = t < last[k] ? t : last[k];
      f[k] = c[k] - __builtin_convertvector(ci[k], VD);
    }
    const VL bidx = ((ci[0] >> 3) * nb1 + (ci[1] >> 3)) * nb2 + (ci[2] >> 3);
    const VL lcell = ((ci[0] & 7) * kBlockPts + (ci[1] & 7)) * kBlockPts + (ci[2] & 7);
    const VL cidx = ((ci[0] >> 3) * c1 + (ci[1] >> 3)) * c2 + (ci[2] >> 3);
    VD v[8];
    const VL fbv = GatherI32(block_.data(), bidx);
    const VL fine = fbv >= SplatL(0);
    bool all_fine = true;
    for (int l = 0; l < kW; ++l) all_fine &= fine[l] != 0;
    if (all_fine) {
      const VL base = fbv * kBlockVals + lcell;
      GatherPairs(fine_.data(), base, &v[0], &v[1]);
      GatherPairs(fine_.data(), base + sy, &v[2], &v[3]);
      GatherPairs(fine_.data(), base + sx, &v[4], &v[5]);
      GatherPairs(fine_.data(), base + (sx + sy), &v[6], &v[7]);
    } else {
      for (int l = 0; l < kW; ++l) {
        const int32_t fb = static_cast<int32_t>(fbv[l]);
        if (fb >= 0) {
          const int16_t* p = &fine_[static_cast<size_t>(fb) * kBlockVals] + lcell[l];
          v[0][l] = p[0];
          v[1][l] = p[1];
          v[2][l] = p[sy];
          v[3][l] = p[sy + 1];
          v[4][l] = p[sx];
          v[5][l] = p[sx + 1];
          v[6][l] = p[sx + sy];
          v[7][l] = p[sx + sy + 1];
        } else {
          const float* p = &coarse_[cidx[l]];
          v[0][l] = p[0];
          v[1][l] = p[1];
          v[2][l] = p[csy];
          v[3][l] = p[csy + 1];
          v[4][l] = p[csx];
          v[5][l] = p[csx + 1];
          v[6][l] = p[csx + csy];
          v[7][l] = p[csx + csy + 1];
        }
      }
    }
    for (int k = 0; k < 8; ++k) v[k] = fine ? v[k] * scale : v[k];
    for (int k = 0; k < 3; ++k) {
      const VD fc =
          (c[k] - __builtin_convertvector(ci[k] & SplatL(~int64_t{7}), VD)) / Splat(kBlock);
      f[k] = fine ? f[k] : fc;
    }
    // Sample's trilinear value and gradient; v index bits: x (4), y (2), z (1).
    const VD fx = f[0], fy = f[1], fz = f[2];
    const VD gx = one - fx, gy = one - fy, gz = one - fz;
    const VD y00 = v[0] * gz + v[1] * fz, y01 = v[2] * gz + v[3] * fz;
    const VD y10 = v[4] * gz + v[5] * fz, y11 = v[6] * gz + v[7] * fz;
    const VD x0 = y00 * gy + y01 * fy, x1 = y10 * gy + y11 * fy;
    VD val = x0 * gx + x1 * fx;
    const VD inv = fine ? inv_fine : inv_coarse;
    VD g[3];
    g[0] = (x1 - x0) * inv;
    g[1] = ((y01 - y00) * gx + (y11 - y10) * fx) * inv;
    const VD z00 = v[1] - v[0], z01 = v[3] - v[2], z10 = v[5] - v[4], z11 = v[7] - v[6];
    g[2] = ((z00 * gy + z01 * fy) * gx + (z10 * gy + z11 * fy) * fx) * inv;
    // Beyond the lattice (the clamped point's value plus the distance to it), as Sample does.
    bool any_outside = false;
    for (int l = 0; l < kW; ++l) any_outside |= outside[l] != 0;
    if (any_outside) {
      const VD o = Sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2]);
      val = outside ? val + o : val;
      for (int k = 0; k < 3; ++k) g[k] = outside ? out[k] / o : g[k];
    }
    for (int l = 0; l < kW; ++l) {
      V[l] = val[l];
      for (int k = 0; k < 3; ++k) G[3 * l + k] = g[k][l];
    }
    // Per lane: exact cells (inside the lattice) and points beyond it.
    for (int l = 0; l < kW; ++l) {
      const int64_t fb = fbv[l];
      if (fb < 0 || outside[l]) continue;
      const int cell =
          static_cast<int>((((ci[0][l] & 7) * kBlock + (ci[1][l] & 7)) * kBlock) + (ci[2][l] & 7));
      if (!((exact_[static_cast<size_t>(fb) * 8 + (cell >> 6)] >> (cell & 63)) & 1)) continue;
      Pending& e = pending[num_pending++];
      e.i = kW * gi + l;
      e.fb = static_cast<int>(fb);
      e.cell = cell;
      for (int k = 0; k < 8; ++k) e.corner[k] = v[k][l];
      for (int k = 0; k < 3; ++k) e.frac[k] = f[k][l];
    }
  }
  if (num_pending > 0) finish();
  for (int64_t i = groups * kW; i < n; ++i) {
    const double* p = points + 3 * i;
    values[i] = Sample(p[0], p[1], p[2], gradients ? gradients + 3 * i : nullptr);
  }
}

#else
// Without AVX-512 (the portable x86-64-v3 build) the lanes lose: AVX2 has no conversions
// between 64-bit integers and doubles nor 64-bit multiplies, and its gathers are slow on the
// project's Zen cores (measured: the lanes ran the contact benchmark at 2x the scalar time).
// So this build keeps the scalar loop, with the block entry of point i + 16 and the cell of
// point i + 8 requested ahead for large batches.
void Sdf::Query(const double* points, int64_t n, double* values, double* gradients) const {
  const bool prefetch = n >= 4096;
  const int64_t kFar = prefetch ? 16 : n, kNear = prefetch ? 8 : n;
  for (int64_t i = 0; i < n; ++i) {
    if (i + kFar < n) __builtin_prefetch(BlockEntry(points + 3 * (i + kFar)));
    if (i + kNear < n) {
      const double* q = points + 3 * (i + kNear);
      const int32_t fb = *static_cast<const int32_t*>(BlockEntry(q));
      if (fb >= 0) {
        int l[3];
        for (int k = 0; k < 3; ++k)
          l[k] = ClampCell((q[k] - origin_[k]) * inv_h_, nb_[k] * kBlock) & 7;
        const int16_t* cell = &fine_[static_cast<size_t>(fb) * kBlockVals] +
                              (l[0] * kBlockPts + l[1]) * kBlockPts + l[2];
        __builtin_prefetch(cell);
        __builtin_prefetch(cell + kBlockPts * kBlockPts);
      }
    }
    const double* p = points + 3 * i;
    values[i] = Sample(p[0], p[1], p[2], gradients ? gradients + 3 * i : nullptr);
  }
}
#endif

void Sdf::QueryParallel(const double* points, int64_t n, double* values, double* gradients,
                        int threads) const {
  constexpr int64_t kMinBlock = 4096;
  ThreadPool& pool = GlobalPool();
  int64_t parts = std::min<int64_t>(threads > 0 ? threads : pool.size(), n / kMinBlock);
  if (parts <= 1) return Query(points, n, values, gradients);
  // Block boundaries on multiples of the lane width, so each block runs whole groups.
  const int64_t per = (n / parts + 7) / 8 * 8;
  pool.ParallelFor(static_cast<size_t>(parts), [&](size_t b, int) {
    const int64_t at = static_cast<int64_t>(b) * per, len = std::min(per, n - at);
    if (len > 0) Query(points + 3 * at, len, values + at, gradients ? gradients + 3 * at : nullptr);
  });
}

}  // namespace iwm::assets
