// The SIMD steps of the SDF build's list rule (see sdf_build_lanes.h). Builds with
// -fno-math-errno (engine/assets/CMakeLists.txt): its square roots run across lanes.
#include "assets/sdf_build_lanes.h"

#include <immintrin.h>

#include <algorithm>
#include <cmath>
#include <limits>

namespace iwm::assets::sdf_build {
namespace {

using Eigen::Vector3d;

// Only a well-shaped triangle's computed distance is its distance to within rounding (a
// degenerate one, e.g. three corners on a line, takes corner a where the interior would be: not
// 1-Lipschitz), so ListFaces bounds only those whose every angle has a sine above 1e-3
// (|ab x ac| is each sine times the two sides around it). n: the unit normal.
inline bool WellShaped(const TriangleEdges& t, double* n) {
  const double nx = t.aby * t.acz - t.abz * t.acy, ny = t.abz * t.acx - t.abx * t.acz,
               nz = t.abx * t.acy - t.aby * t.acx;
  const double ab2 = t.abx * t.abx + t.aby * t.aby + t.abz * t.abz,
               ac2 = t.acx * t.acx + t.acy * t.acy + t.acz * t.acz;
  const double cb2 = t.cbx * t.cbx + t.cby * t.cby + t.cbz * t.cbz;
  const double n2 = nx * nx + ny * ny + nz * nz;
  if (!(n2 > 1e-6 * std::max({ab2 * ac2, ab2 * cb2, ac2 * cb2}))) return false;
  const double inv = 1 / std::sqrt(n2);
  n[0] = nx * inv;
  n[1] = ny * inv;
  n[2] = nz * inv;
  return true;
}

// A FaceBound in AVX-512 registers: Below(x, y, z, r) gives the lanes where the face's lower
// bound (the larger of the distance to its box and sqrt(plane^2 + outside^2), less a margin for
// rounding: lb^2 (1 - 1e-9) against (r + 1e-9)^2) is not above r, i.e. where the face may come
// within r (a NaN bound counts as within).
struct BoundLanes {
  __m512d lox, loy, loz, hix, hiy, hiz, nx, ny, nz, m0x, m0y, m0z, m1x, m1y, m1z, m2x, m2y, m2z;
  __m512d ax, ay, az, bx, by, bz, cx, cy, cz;
  __attribute__((target("avx512f"))) BoundLanes(const FaceBound& fb, const TriangleEdges& t) {
    lox = _mm512_set1_pd(fb.lo[0]);
    loy = _mm512_set1_pd(fb.lo[1]);
    loz = _mm512_set1_pd(fb.lo[2]);
    hix = _mm512_set1_pd(fb.hi[0]);
    hiy = _mm512_set1_pd(fb.hi[1]);
    hiz = _mm512_set1_pd(fb.hi[2]);
    nx = _mm512_set1_pd(fb.n[0]);
    ny = _mm512_set1_pd(fb.n[1]);
    nz = _mm512_set1_pd(fb.n[2]);
    m0x = _mm512_set1_pd(fb.m[0][0]);
    m0y = _mm512_set1_pd(fb.m[0][1]);
    m0z = _mm512_set1_pd(fb.m[0][2]);
    m1x = _mm512_set1_pd(fb.m[1][0]);
    m1y = _mm512_set1_pd(fb.m[1][1]);
    m1z = _mm512_set1_pd(fb.m[1][2]);
    m2x = _mm512_set1_pd(fb.m[2][0]);
    m2y = _mm512_set1_pd(fb.m[2][1]);
    m2z = _mm512_set1_pd(fb.m[2][2]);
    ax = _mm512_set1_pd(t.ax);
    ay = _mm512_set1_pd(t.ay);
    az = _mm512_set1_pd(t.az);
    bx = _mm512_set1_pd(t.bx);
    by = _mm512_set1_pd(t.by);
    bz = _mm512_set1_pd(t.bz);
    cx = _mm512_set1_pd(t.cx);
    cy = _mm512_set1_pd(t.cy);
    cz = _mm512_set1_pd(t.cz);
  }
  __attribute__((target("avx512f"), always_inline)) inline __mmask8 Below(__mmask8 k, __m512d x,
                                                                          __m512d y, __m512d z,
                                                                          __m512d r) const {
    const __m512d zero = _mm512_setzero_pd();
    const __m512d ex =
        _mm512_max_pd(_mm512_max_pd(_mm512_sub_pd(lox, x), _mm512_sub_pd(x, hix)), zero);
    const __m512d ey =
        _mm512_max_pd(_mm512_max_pd(_mm512_sub_pd(loy, y), _mm512_sub_pd(y, hiy)), zero);
    const __m512d ez =
        _mm512_max_pd(_mm512_max_pd(_mm512_sub_pd(loz, z), _mm512_sub_pd(z, hiz)), zero);
    const __m512d box2 = _mm512_fmadd_pd(ez, ez, _mm512_fmadd_pd(ey, ey, _mm512_mul_pd(ex, ex)));
    const __m512d pax = _mm512_sub_pd(x, ax), pay = _mm512_sub_pd(y, ay),
                  paz = _mm512_sub_pd(z, az);
    const __m512d pl = _mm512_fmadd_pd(nz, paz, _mm512_fmadd_pd(ny, pay, _mm512_mul_pd(nx, pax)));
    const __m512d o0 =
        _mm512_fmadd_pd(m0z, paz, _mm512_fmadd_pd(m0y, pay, _mm512_mul_pd(m0x, pax)));
    const __m512d o1 = _mm512_fmadd_pd(
        m1z, _mm512_sub_pd(z, bz),
        _mm512_fmadd_pd(m1y, _mm512_sub_pd(y, by), _mm512_mul_pd(m1x, _mm512_sub_pd(x, bx))));
    const __m512d o2 = _mm512_fmadd_pd(
        m2z, _mm512_sub_pd(z, cz),
        _mm512_fmadd_pd(m2y, _mm512_sub_pd(y, cy), _mm512_mul_pd(m2x, _mm512_sub_pd(x, cx))));
    const __m512d out = _mm512_max_pd(_mm512_max_pd(o0, o1), _mm512_max_pd(o2, zero));
    const __m512d prism2 = _mm512_fmadd_pd(out, out, _mm512_mul_pd(pl, pl));
    const __m512d lb2 = _mm512_mul_pd(_mm512_max_pd(box2, prism2), _mm512_set1_pd(1 - 1e-9));
    const __m512d rm = _mm512_add_pd(r, _mm512_set1_pd(1e-9));
    return _mm512_mask_cmp_pd_mask(k, lb2, _mm512_mul_pd(rm, rm), _CMP_NGT_UQ);
  }
};

}  // namespace

// (sdf_build_lanes.h)
__attribute__((target_clones("avx512f", "default"))) int64_t StopScans(
    double rj, double tie, size_t scanned, const double* gdelta, const double* gbest,
    double* gfinal, int64_t* gused) {
  int64_t active = 0;
  for (int m = 0; m < 64; ++m) {
    const bool act = gused[m] < 0;
    const bool stop = act && rj - gdelta[m] > gbest[m] + tie;
    gused[m] = stop ? static_cast<int64_t>(scanned) : gused[m];
    gfinal[m] = stop ? gbest[m] : gfinal[m];
    active += act && !stop;
  }
  return active;
}

// (sdf_build_lanes.h)
__attribute__((target_clones("avx512f", "default"))) unsigned FaceOctants(
    const double* gx, const double* gy, const double* gz, const int64_t* gused, const double* ox,
    const double* oy, const double* oz, const double* orad, bool bound, double tie,
    const Vector3d& a, const Vector3d& b, const Vector3d& c, double* row, double* gbest) {
  const TriangleEdges t = MakeTriangleEdges(a, b, c);
  double n[3];
  bound = bound && WellShaped(t, n);
  double lb[8];
  for (int o = 0; o < 8; ++o)
    lb[o] = bound ? std::sqrt(TriangleDist2At(t, ox[o], oy[o], oz[o])) * (1 - 1e-9) - orad[o]
                  : -std::numeric_limits<double>::infinity();
  unsigned mask = 0;
  for (int o = 0; o < 8; ++o) {
    bool keep = false;
    for (int l = 0; l < 8; ++l) keep |= (gused[8 * o + l] < 0) & !(lb[o] > gbest[8 * o + l] + tie);
    mask |= unsigned{keep} << o;
  }
  for (int o = 0; o < 8; ++o) {
    double* r = row + 8 * o;
    double* g = gbest + 8 * o;
    if (mask >> o & 1) {
      for (int l = 0; l < 8; ++l)
        r[l] = std::sqrt(TriangleDist2At(t, gx[8 * o + l], gy[8 * o + l], gz[8 * o + l]));
      for (int l = 0; l < 8; ++l) g[l] = std::min(g[l], r[l]);
    } else {
      for (int l = 0; l < 8; ++l) r[l] = std::numeric_limits<double>::infinity();
    }
  }
  return mask;
}

// (sdf_build_lanes.h)
FaceBound MakeFaceBound(const TriangleEdges& t) {
  FaceBound fb{};
  fb.ok = WellShaped(t, fb.n);
  if (!fb.ok) return fb;
  fb.lo[0] = std::min({t.ax, t.bx, t.cx});
  fb.hi[0] = std::max({t.ax, t.bx, t.cx});
  fb.lo[1] = std::min({t.ay, t.by, t.cy});
  fb.hi[1] = std::max({t.ay, t.by, t.cy});
  fb.lo[2] = std::min({t.az, t.bz, t.cz});
  fb.hi[2] = std::max({t.az, t.bz, t.cz});
  const double* n = fb.n;
  const double e[3][3] = {{t.abx, t.aby, t.abz}, {t.cbx, t.cby, t.cbz}, {-t.acx, -t.acy, -t.acz}};
  const double opp[3][3] = {{t.acx, t.acy, t.acz},
                            {t.ax - t.bx, t.ay - t.by, t.az - t.bz},
                            {t.bx - t.cx, t.by - t.cy, t.bz - t.cz}};
  for (int k = 0; k < 3; ++k) {
    const double v[3] = {e[k][1] * n[2] - e[k][2] * n[1], e[k][2] * n[0] - e[k][0] * n[2],
                         e[k][0] * n[1] - e[k][1] * n[0]};
    const double len = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    const double sgn =
        v[0] * opp[k][0] + v[1] * opp[k][1] + v[2] * opp[k][2] > 0 ? -1.0 : 1.0;  // outward
    for (int i = 0; i < 3; ++i) fb.m[k][i] = sgn * v[i] / len;
  }
  return fb;
}

// (sdf_build_lanes.h)
__attribute__((target("avx512f"))) void FacePointsAvx512(const double* gx, const double* gy,
                                                         const double* gz, const int64_t* gused,
                                                         const FaceBound* fb, double tie,
                                                         const Vector3d& a, const Vector3d& b,
                                                         const Vector3d& c, double* row,
                                                         double* gbest) {
  const TriangleEdges t = MakeTriangleEdges(a, b, c);
  const bool bound = fb != nullptr && fb->ok;
  const BoundLanes bl = bound ? BoundLanes(*fb, t) : BoundLanes(FaceBound{}, t);
  alignas(64) double px[72], py[72], pz[72], pr[72];
  __mmask8 keep[8];
  const __m512d vtie = _mm512_set1_pd(tie);
  int np = 0;
  for (int o = 0; o < 8; ++o) {
    const __m512d x = _mm512_loadu_pd(gx + 8 * o), y = _mm512_loadu_pd(gy + 8 * o),
                  z = _mm512_loadu_pd(gz + 8 * o);
    __mmask8 k = _mm512_cmplt_epi64_mask(_mm512_loadu_si512(gused + 8 * o), _mm512_setzero_si512());
    if (bound) k = bl.Below(k, x, y, z, _mm512_add_pd(_mm512_loadu_pd(gbest + 8 * o), vtie));
    keep[o] = k;
    _mm512_storeu_pd(px + np, _mm512_maskz_compress_pd(k, x));
    _mm512_storeu_pd(py + np, _mm512_maskz_compress_pd(k, y));
    _mm512_storeu_pd(pz + np, _mm512_maskz_compress_pd(k, z));
    np += __builtin_popcount(k);
  }
  for (int i = 0; i < np; i += 8)
    for (int l = 0; l < 8; ++l)
      pr[i + l] = std::sqrt(TriangleDist2At(t, px[i + l], py[i + l], pz[i + l]));
  const __m512d inf = _mm512_set1_pd(std::numeric_limits<double>::infinity());
  for (int o = 0, at = 0; o < 8; ++o) {
    const __m512d r = _mm512_mask_expand_pd(inf, keep[o], _mm512_loadu_pd(pr + at));
    _mm512_storeu_pd(row + 8 * o, r);
    const __m512d g = _mm512_loadu_pd(gbest + 8 * o);
    _mm512_storeu_pd(gbest + 8 * o, _mm512_mask_blend_pd(_mm512_cmp_pd_mask(r, g, _CMP_LT_OQ), g,
                                                         r));  // std::min(g, r)
    at += __builtin_popcount(keep[o]);
  }
}

// (sdf_build_lanes.h)
__attribute__((target("avx512f"))) void NearestStepAvx512(const double* px, const double* py,
                                                          const double* pz, const bool* pact, int n,
                                                          const FaceBound& fb, const Vector3d& a,
                                                          const Vector3d& b, const Vector3d& c,
                                                          double* pbest) {
  const TriangleEdges t = MakeTriangleEdges(a, b, c);
  const bool bound = fb.ok;
  const BoundLanes bl(fb, t);
  for (int v = 0; v < n; v += 8) {
    __mmask8 k = 0;
    for (int l = 0; l < 8; ++l) k |= static_cast<__mmask8>(pact[v + l]) << l;
    if (k == 0) continue;
    if (bound) {
      k = bl.Below(k, _mm512_loadu_pd(px + v), _mm512_loadu_pd(py + v), _mm512_loadu_pd(pz + v),
                   _mm512_sqrt_pd(_mm512_loadu_pd(pbest + v)));
      if (k == 0) continue;
    }
    double p2[8];
    for (int l = 0; l < 8; ++l) p2[l] = TriangleDist2At(t, px[v + l], py[v + l], pz[v + l]);
    for (int l = 0; l < 8; ++l)
      if (pact[v + l] && p2[l] < pbest[v + l]) pbest[v + l] = p2[l];
  }
}

// (sdf_build_lanes.h)
__attribute__((target_clones("avx512f", "default"))) int64_t TieHits(const double* row, int64_t j,
                                                                     const int64_t* gused,
                                                                     const double* gfinal,
                                                                     double tie) {
  int64_t hit = 0;
  for (int m = 0; m < 64; ++m) hit += (j < gused[m]) & (row[m] <= gfinal[m] + tie);
  return hit;
}

// (sdf_build_lanes.h)
void PadLanes(int n, int lanes, double* px, double* py, double* pz, double* pdelta, double* pbest,
              bool* pact) {
  for (int m = n; m < lanes; ++m) {
    px[m] = px[0];
    py[m] = py[0];
    pz[m] = pz[0];
    pdelta[m] = pdelta[0];
    pbest[m] = 1e300;
    pact[m] = false;
  }
}

// (sdf_build_lanes.h)
bool HasAvx512() {
  static const bool has = [] {
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx512f") != 0;
  }();
  return has;
}

}  // namespace iwm::assets::sdf_build
