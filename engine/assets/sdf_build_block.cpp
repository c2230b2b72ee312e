// One fine block of Sdf::Build (see sdf_build.h): its lattice values, the class of each cell
// (trilinear or exact) and the face lists of its exact cells. The steps, in order:
// SampleLattice (9^3 exact signed distances, serpentine, with the sign carried inside the
// previous point's distance ball), then per cell Classify (bounds, candidate faces, measured
// interpolation error), and for exact cells ListFaces (the 4^3 grid rule) and WindingCell.
#include <algorithm>
#include <cmath>
#include <immintrin.h>
#include <limits>

#include "assets/sdf_build.h"
#include "assets/sdf_internal.h"
#include "core/error.h"

namespace iwm::assets::sdf_build {
namespace {

using Eigen::Vector3d;
using sdf_internal::kWindingRefs;
using sdf_internal::WindingRef;
constexpr int kBlock = Sdf::kBlock, kBlockPts = Sdf::kBlockPts, kBlockVals = Sdf::kBlockVals;
// A cell whose trilinear interpolant errs by more than this (bounded analytically, or measured
// at 7 points against the exact distance) takes the exact path. 6 um keeps the measured maximum
// over dense random samples of all 90 AutoMate sockets under 0.02 mm (docs/assets.md).
constexpr double kCellTolerance = 6e-6;
// A face within a cell that no corner sees, at more than this angle to all the faces they see,
// makes the cell exact (cos 20 degrees).
constexpr double kCosSeen = 0.9397;
// Open meshes: a lattice point takes the side of the last evaluated winding number when the
// bound on how far w moved since leaves it farther than this from 0.5 (more than the
// hierarchical evaluation's error).
constexpr double kWindingMargin = 0.2;

// ListFaces' per-face steps over the 64 grid points, cloned as TriangleDist2Lanes is.
// Which points stop scanning before face `scanned` (at distance rj from the centre): those
// whose best cannot be come within `tie` of any more; returns how many still scan.
__attribute__((target_clones("avx512f", "default")))
int64_t StopScans(double rj, double tie, size_t scanned, const double* gdelta, const double* gbest, double* gfinal,
                  int64_t* gused) {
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

// Only a well-shaped triangle's computed distance is its distance to within rounding (a
// degenerate one, e.g. three corners on a line, takes corner a where the interior would be: not
// 1-Lipschitz), so ListFaces bounds only those whose every angle has a sine above 1e-3
// (|ab x ac| is each sine times the two sides around it). n: the unit normal.
inline bool WellShaped(const TriangleEdges& t, double* n) {
  const double nx = t.aby * t.acz - t.abz * t.acy, ny = t.abz * t.acx - t.abx * t.acz, nz = t.abx * t.acy - t.aby * t.acx;
  const double ab2 = t.abx * t.abx + t.aby * t.aby + t.abz * t.abz, ac2 = t.acx * t.acx + t.acy * t.acy + t.acz * t.acz;
  const double cb2 = t.cbx * t.cbx + t.cby * t.cby + t.cbz * t.cbz;
  const double n2 = nx * nx + ny * ny + nz * nz;
  if (!(n2 > 1e-6 * std::max({ab2 * ac2, ab2 * cb2, ac2 * cb2}))) return false;
  const double inv = 1 / std::sqrt(n2);
  n[0] = nx * inv; n[1] = ny * inv; n[2] = nz * inv;
  return true;
}

// ListFaces' work on one face (abc) at the 64 grid points, octant-major (8 octants of 2x2x2
// points, one 8-lane vector each). An octant is evaluated only when some point of it still
// scans (gused < 0) and, with `bound`, the face's distance at the octant's centre (o*) minus
// its radius orad (a lower bound at its points: the distance is 1-Lipschitz; orad holds a
// margin for rounding) is within that point's gbest + tie: otherwise the face can neither
// lower a point's best nor come within `tie` of it. (A NaN bound keeps the octant: a face with
// coincident corners is NaN at some points, not at others.) Evaluated: row = sqrt(d2), gbest =
// min(gbest, row); skipped: row = +infinity. std::sqrt is vectorized because this file builds
// with -fno-math-errno (CMakeLists.txt): vsqrtpd, correctly rounded in every build (not Eigen's
// packet sqrt: with AVX-512 enabled at compile time (IWM_NATIVE) and EIGEN_FAST_MATH, its
// default, that is rsqrt14 plus two Newton steps). Returns the evaluated octants' bits.
__attribute__((target_clones("avx512f", "default")))
unsigned FaceOctants(const double* gx, const double* gy, const double* gz, const int64_t* gused, const double* ox,
                     const double* oy, const double* oz, const double* orad, bool bound, double tie, const Vector3d& a,
                     const Vector3d& b, const Vector3d& c, double* row, double* gbest) {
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
      for (int l = 0; l < 8; ++l) r[l] = std::sqrt(TriangleDist2At(t, gx[8 * o + l], gy[8 * o + l], gz[8 * o + l]));
      for (int l = 0; l < 8; ++l) g[l] = std::min(g[l], r[l]);
    } else {
      for (int l = 0; l < 8; ++l) r[l] = std::numeric_limits<double>::infinity();
    }
  }
  return mask;
}

// What FacePointsAvx512 bounds a face with (its point-independent part): whether it is
// well-shaped (WellShaped), its bounding box, unit normal and the in-plane outward unit normals
// of its edges ab, bc, ca: a point's distance to the plane and to the edge line it lies farthest
// outside (in the plane) bound its distance, d^2 >= plane^2 + outside^2.
struct FaceBound {
  bool ok = false;
  double lo[3], hi[3], n[3], m[3][3];
};
FaceBound MakeFaceBound(const TriangleEdges& t) {
  FaceBound fb{};
  fb.ok = WellShaped(t, fb.n);
  if (!fb.ok) return fb;
  fb.lo[0] = std::min({t.ax, t.bx, t.cx}); fb.hi[0] = std::max({t.ax, t.bx, t.cx});
  fb.lo[1] = std::min({t.ay, t.by, t.cy}); fb.hi[1] = std::max({t.ay, t.by, t.cy});
  fb.lo[2] = std::min({t.az, t.bz, t.cz}); fb.hi[2] = std::max({t.az, t.bz, t.cz});
  const double* n = fb.n;
  const double e[3][3] = {{t.abx, t.aby, t.abz}, {t.cbx, t.cby, t.cbz}, {-t.acx, -t.acy, -t.acz}};
  const double opp[3][3] = {{t.acx, t.acy, t.acz}, {t.ax - t.bx, t.ay - t.by, t.az - t.bz}, {t.bx - t.cx, t.by - t.cy, t.bz - t.cz}};
  for (int k = 0; k < 3; ++k) {
    const double v[3] = {e[k][1] * n[2] - e[k][2] * n[1], e[k][2] * n[0] - e[k][0] * n[2], e[k][0] * n[1] - e[k][1] * n[0]};
    const double len = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    const double sgn = v[0] * opp[k][0] + v[1] * opp[k][1] + v[2] * opp[k][2] > 0 ? -1.0 : 1.0;  // outward
    for (int i = 0; i < 3; ++i) fb.m[k][i] = sgn * v[i] / len;
  }
  return fb;
}

// A FaceBound in AVX-512 registers: Below(x, y, z, r) gives the lanes where the face's lower
// bound (the larger of the distance to its box and sqrt(plane^2 + outside^2), less a margin for
// rounding: lb^2 (1 - 1e-9) against (r + 1e-9)^2) is not above r, i.e. where the face may come
// within r (a NaN bound counts as within).
struct BoundLanes {
  __m512d lox, loy, loz, hix, hiy, hiz, nx, ny, nz, m0x, m0y, m0z, m1x, m1y, m1z, m2x, m2y, m2z;
  __m512d ax, ay, az, bx, by, bz, cx, cy, cz;
  __attribute__((target("avx512f"))) BoundLanes(const FaceBound& fb, const TriangleEdges& t) {
    lox = _mm512_set1_pd(fb.lo[0]); loy = _mm512_set1_pd(fb.lo[1]); loz = _mm512_set1_pd(fb.lo[2]);
    hix = _mm512_set1_pd(fb.hi[0]); hiy = _mm512_set1_pd(fb.hi[1]); hiz = _mm512_set1_pd(fb.hi[2]);
    nx = _mm512_set1_pd(fb.n[0]); ny = _mm512_set1_pd(fb.n[1]); nz = _mm512_set1_pd(fb.n[2]);
    m0x = _mm512_set1_pd(fb.m[0][0]); m0y = _mm512_set1_pd(fb.m[0][1]); m0z = _mm512_set1_pd(fb.m[0][2]);
    m1x = _mm512_set1_pd(fb.m[1][0]); m1y = _mm512_set1_pd(fb.m[1][1]); m1z = _mm512_set1_pd(fb.m[1][2]);
    m2x = _mm512_set1_pd(fb.m[2][0]); m2y = _mm512_set1_pd(fb.m[2][1]); m2z = _mm512_set1_pd(fb.m[2][2]);
    ax = _mm512_set1_pd(t.ax); ay = _mm512_set1_pd(t.ay); az = _mm512_set1_pd(t.az);
    bx = _mm512_set1_pd(t.bx); by = _mm512_set1_pd(t.by); bz = _mm512_set1_pd(t.bz);
    cx = _mm512_set1_pd(t.cx); cy = _mm512_set1_pd(t.cy); cz = _mm512_set1_pd(t.cz);
  }
  __attribute__((target("avx512f"), always_inline)) inline __mmask8 Below(__mmask8 k, __m512d x, __m512d y, __m512d z,
                                                                          __m512d r) const {
    const __m512d zero = _mm512_setzero_pd();
    const __m512d ex = _mm512_max_pd(_mm512_max_pd(_mm512_sub_pd(lox, x), _mm512_sub_pd(x, hix)), zero);
    const __m512d ey = _mm512_max_pd(_mm512_max_pd(_mm512_sub_pd(loy, y), _mm512_sub_pd(y, hiy)), zero);
    const __m512d ez = _mm512_max_pd(_mm512_max_pd(_mm512_sub_pd(loz, z), _mm512_sub_pd(z, hiz)), zero);
    const __m512d box2 = _mm512_fmadd_pd(ez, ez, _mm512_fmadd_pd(ey, ey, _mm512_mul_pd(ex, ex)));
    const __m512d pax = _mm512_sub_pd(x, ax), pay = _mm512_sub_pd(y, ay), paz = _mm512_sub_pd(z, az);
    const __m512d pl = _mm512_fmadd_pd(nz, paz, _mm512_fmadd_pd(ny, pay, _mm512_mul_pd(nx, pax)));
    const __m512d o0 = _mm512_fmadd_pd(m0z, paz, _mm512_fmadd_pd(m0y, pay, _mm512_mul_pd(m0x, pax)));
    const __m512d o1 = _mm512_fmadd_pd(m1z, _mm512_sub_pd(z, bz),
                                       _mm512_fmadd_pd(m1y, _mm512_sub_pd(y, by), _mm512_mul_pd(m1x, _mm512_sub_pd(x, bx))));
    const __m512d o2 = _mm512_fmadd_pd(m2z, _mm512_sub_pd(z, cz),
                                       _mm512_fmadd_pd(m2y, _mm512_sub_pd(y, cy), _mm512_mul_pd(m2x, _mm512_sub_pd(x, cx))));
    const __m512d out = _mm512_max_pd(_mm512_max_pd(o0, o1), _mm512_max_pd(o2, zero));
    const __m512d prism2 = _mm512_fmadd_pd(out, out, _mm512_mul_pd(pl, pl));
    const __m512d lb2 = _mm512_mul_pd(_mm512_max_pd(box2, prism2), _mm512_set1_pd(1 - 1e-9));
    const __m512d rm = _mm512_add_pd(r, _mm512_set1_pd(1e-9));
    return _mm512_mask_cmp_pd_mask(k, lb2, _mm512_mul_pd(rm, rm), _CMP_NGT_UQ);
  }
};

// FaceOctants' work where the machine has AVX-512, point by point: a point is evaluated when
// it still scans and (given a well-shaped face's bound fb) the face's lower bound there (the
// larger of the distance to its bounding box and sqrt(plane^2 + outside^2); less a margin for
// rounding) is within gbest + tie.
// The evaluated points are packed into whole vectors (compress), run through the same kernel
// (Dist2At, lane for lane the same arithmetic) and unpacked into the row (expand; +infinity for
// the others).
__attribute__((target("avx512f")))
void FacePointsAvx512(const double* gx, const double* gy, const double* gz, const int64_t* gused, const FaceBound* fb,
                      double tie, const Vector3d& a, const Vector3d& b, const Vector3d& c, double* row, double* gbest) {
  const TriangleEdges t = MakeTriangleEdges(a, b, c);
  const bool bound = fb != nullptr && fb->ok;
  const BoundLanes bl = bound ? BoundLanes(*fb, t) : BoundLanes(FaceBound{}, t);
  alignas(64) double px[72], py[72], pz[72], pr[72];
  __mmask8 keep[8];
  const __m512d vtie = _mm512_set1_pd(tie);
  int np = 0;
  for (int o = 0; o < 8; ++o) {
    const __m512d x = _mm512_loadu_pd(gx + 8 * o), y = _mm512_loadu_pd(gy + 8 * o), z = _mm512_loadu_pd(gz + 8 * o);
    __mmask8 k = _mm512_cmplt_epi64_mask(_mm512_loadu_si512(gused + 8 * o), _mm512_setzero_si512());
    if (bound) k = bl.Below(k, x, y, z, _mm512_add_pd(_mm512_loadu_pd(gbest + 8 * o), vtie));
    keep[o] = k;
    _mm512_storeu_pd(px + np, _mm512_maskz_compress_pd(k, x));
    _mm512_storeu_pd(py + np, _mm512_maskz_compress_pd(k, y));
    _mm512_storeu_pd(pz + np, _mm512_maskz_compress_pd(k, z));
    np += __builtin_popcount(k);
  }
  for (int i = 0; i < np; i += 8)
    for (int l = 0; l < 8; ++l) pr[i + l] = std::sqrt(TriangleDist2At(t, px[i + l], py[i + l], pz[i + l]));
  const __m512d inf = _mm512_set1_pd(std::numeric_limits<double>::infinity());
  for (int o = 0, at = 0; o < 8; ++o) {
    const __m512d r = _mm512_mask_expand_pd(inf, keep[o], _mm512_loadu_pd(pr + at));
    _mm512_storeu_pd(row + 8 * o, r);
    const __m512d g = _mm512_loadu_pd(gbest + 8 * o);
    _mm512_storeu_pd(gbest + 8 * o, _mm512_mask_blend_pd(_mm512_cmp_pd_mask(r, g, _CMP_LT_OQ), g, r));  // std::min(g, r)
    at += __builtin_popcount(keep[o]);
  }
}

// NearestLanes' step on one face where the machine has AVX-512: for each vector of 8 points
// (n a multiple of 8) holding an active point the face's bound does not put beyond its best
// (sqrt(pbest)), the squared distances through the same kernel, and pbest lowered where
// active. A point the bound excludes could not have lowered its best.
__attribute__((target("avx512f")))
void NearestStepAvx512(const double* px, const double* py, const double* pz, const bool* pact, int n, const FaceBound& fb,
                       const Vector3d& a, const Vector3d& b, const Vector3d& c, double* pbest) {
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

// How many points that scanned face j (j < gused) have it within `tie` of their best.
__attribute__((target_clones("avx512f", "default")))
int64_t TieHits(const double* row, int64_t j, const int64_t* gused, const double* gfinal, double tie) {
  int64_t hit = 0;
  for (int m = 0; m < 64; ++m) hit += (j < gused[m]) & (row[m] <= gfinal[m] + tie);
  return hit;
}

// The winding numbers of pts, MeshQuery::kPacket per walk.
void WindingNumbersOf(const MeshQuery& q, const std::vector<Vector3d>& pts, std::vector<double>* w) {
  w->resize(pts.size());
  for (size_t i = 0; i < pts.size(); i += MeshQuery::kPacket) {
    const int n = static_cast<int>(std::min<size_t>(MeshQuery::kPacket, pts.size() - i));
    double xs[MeshQuery::kPacket], ys[MeshQuery::kPacket], zs[MeshQuery::kPacket];
    for (int m = 0; m < n; ++m) {
      xs[m] = pts[i + m][0];
      ys[m] = pts[i + m][1];
      zs[m] = pts[i + m][2];
    }
    q.WindingNumbers(xs, ys, zs, n, &(*w)[i]);
  }
}

// Lanes n..lanes-1 copy point 0 and never scan (so the kernel runs whole vectors).
void PadLanes(int n, int lanes, double* px, double* py, double* pz, double* pdelta, double* pbest, bool* pact) {
  for (int m = n; m < lanes; ++m) {
    px[m] = px[0]; py[m] = py[0]; pz[m] = pz[0];
    pdelta[m] = pdelta[0];
    pbest[m] = 1e300;
    pact[m] = false;
  }
}

// Whether this machine runs the AVX-512 paths (FacePointsAvx512, NearestStepAvx512).
bool HasAvx512() {
  static const bool has = [] {
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx512f") != 0;
  }();
  return has;
}

// Value v of corner k (bit 2: x, bit 1: y, bit 0: z) times its trilinear weight at fractional
// position fr (multiplied in this order).
double Weighted(double v, int k, const double* fr) {
  return v * ((k >> 2) ? fr[0] : 1 - fr[0]) * (((k >> 1) & 1) ? fr[1] : 1 - fr[1]) * ((k & 1) ? fr[2] : 1 - fr[2]);
}

// The work on one block; its members are the block's samples and the current cell.
class BlockBuilder {
 public:
  BlockBuilder(const PreparedMesh& pm, const Lattice& lat, int block, double scale, double band, BlockOut out)
      : pm_(pm), q_(*pm.query), lat_(lat), scale_(scale), inv_scale_(1.0 / scale), band_(band), out_(out), h_(lat.h),
        cell_r_(0.5 * std::sqrt(3.0) * lat.h), balanced_(q_.balanced()) {
    bi_ = block / (lat.nb[1] * lat.nb[2]);
    bj_ = (block / lat.nb[2]) % lat.nb[1];
    bk_ = block % lat.nb[2];
  }

  void Run() {
    SampleLattice();
    // Per-thread marks (generation counters never repeat, so no reset is needed between cells,
    // blocks or builds): a face already in the cell's list; its index in the block's table.
    if (stamp_.size() < static_cast<size_t>(q_.num_faces())) {
      stamp_.assign(q_.num_faces(), 0);
      table_pos_.assign(q_.num_faces(), {0, 0});
      bound_pos_.assign(q_.num_faces(), {0, 0});
    }
    block_gen_ = ++generation_;
    SearchCells();
    for (int a = 0; a < kBlock; ++a)
      for (int c = 0; c < kBlock; ++c)
        for (int e = 0; e < kBlock; ++e) {
          SetCell(a, c, e);
          if (!Classify()) continue;
          const int cell = cell_;
          out_.exact_bits[cell >> 6] |= uint64_t{1} << (cell & 63);
          ListFaces();
          WindingCell();
          StoreList();
        }
    FinishWinding();
  }

 private:
  void SampleLattice();
  Vector3d LatticePoint(int a, int c, int e) const {
    return lat_.origin + h_ * Vector3d(bi_ * kBlock + a, bj_ * kBlock + c, bk_ * kBlock + e);
  }
  void SetCell(int a, int c, int e);
  // The current cell's corners as Classify reads them.
  struct Corners {
    bool mixed = false, feature_seen = false, same_feature = false, defect = false, any_suspect = false;
    double dmin = 1e300, cos_min = 1;
  };
  Corners ReadCorners() const;
  // Whether Classify searches the faces near the cell (not settled by its corners alone), and
  // the squared bound on the distance from its centre to the surface.
  bool Searched(const Corners& k) const { return (k.mixed || k.defect) && !(k.dmin - cell_r_ > band_); }
  double CentreBound2(const Corners& k) const { return std::pow(k.dmin + cell_r_, 2) * (1 + 1e-9) + 1e-30; }
  void SearchCells();
  bool Classify();
  double Nearest(const Vector3d& x) const;
  static constexpr int kMaxLanes = 16;
  void NearestLanes(const double* px, const double* py, const double* pz, const double* pdelta, bool* pact, int n,
                    double* pbest);
  bool Intruder();
  bool MeasuredOff();
  bool UnseenFacesOff();
  void ListFaces();
  void WindingCell();
  void FinishWinding();
  void StoreList();
  void Add(int f) {
    if (stamp_[f] != stamp_id_) {
      stamp_[f] = stamp_id_;
      sel_.push_back(f);
    }
  }
  // The face's bound (FaceBound), made once per block.
  const FaceBound& BoundOf(int f) {
    std::pair<uint64_t, int>& at = bound_pos_[f];
    if (at.first != block_gen_) {
      at = {block_gen_, static_cast<int>(bounds_.size())};
      bounds_.push_back(MakeFaceBound(MakeTriangleEdges(pm_.a[f], pm_.b[f], pm_.c[f])));
    }
    return bounds_[at.second];
  }
  void Dist2(int f, const double* xs, const double* ys, const double* zs, int n, double* out) const {
    TriangleDist2Lanes(xs, ys, zs, n, pm_.a[f], pm_.b[f], pm_.c[f], out);
  }
  double DistTo(int f, const Vector3d& x) const {
    int feature;
    return (ClosestOnTriangle(x, pm_.a[f], pm_.b[f], pm_.c[f], &feature) - x).norm();
  }

  const PreparedMesh& pm_;
  const MeshQuery& q_;
  const Lattice& lat_;
  const double scale_, inv_scale_, band_;
  const BlockOut out_;
  const double h_, cell_r_;
  const bool balanced_;
  int bi_ = 0, bj_ = 0, bk_ = 0;
  uint64_t block_gen_ = 0;
  // The block's lattice points: the quantised value in metres, the closest face and feature,
  // whether the sign came from the winding number.
  double dv_[kBlockVals];
  int face_at_[kBlockVals];
  MeshQuery::Closest closest_[kBlockVals];
  double w_at_[kBlockVals];  // closed meshes: the winding number where the sign needs it
  unsigned char interior_[kBlockVals], feature_at_[kBlockVals], suspect_at_[kBlockVals];
  // The current cell: its corners' lattice indices, centre, nearest corner distance, whether a
  // corner's sign came from the winding number, the candidate faces by distance to the centre.
  int at_[8], cell_ = 0;
  Vector3d centre_;
  double dmin_ = 0;
  bool defect_ = false;
  std::vector<int> sel_;
  std::vector<std::pair<double, int>> ranked_;
  std::vector<double> dd_;
  uint64_t stamp_id_ = 0;
  static thread_local std::vector<uint64_t> stamp_;
  // Winding numbers evaluated in batches: the points, where the results go, the results.
  static thread_local std::vector<Vector3d> wpts_, cell_wpts_;
  static thread_local std::vector<int> wslot_, cell_wslot_;
  static thread_local std::vector<double> wres_;
  // Per cell of the block (cell order) that Classify searches: the faces within the search
  // radius of its centre with their squared distances (SearchCells).
  static thread_local std::vector<std::pair<double, int>> near_[kBlock * kBlock * kBlock];
  static thread_local std::vector<std::pair<uint64_t, int>> table_pos_;
  static thread_local std::vector<std::pair<uint64_t, int>> bound_pos_;  // a face's slot in bounds_
  std::vector<FaceBound> bounds_;
  static thread_local uint64_t generation_;
};

thread_local std::vector<uint64_t> BlockBuilder::stamp_;
thread_local std::vector<Vector3d> BlockBuilder::wpts_, BlockBuilder::cell_wpts_;
thread_local std::vector<int> BlockBuilder::wslot_, BlockBuilder::cell_wslot_;
thread_local std::vector<double> BlockBuilder::wres_;
thread_local std::vector<std::pair<double, int>> BlockBuilder::near_[kBlock * kBlock * kBlock];
thread_local std::vector<std::pair<uint64_t, int>> BlockBuilder::table_pos_;
thread_local std::vector<std::pair<uint64_t, int>> BlockBuilder::bound_pos_;
thread_local uint64_t BlockBuilder::generation_ = 0;

void BlockBuilder::SampleLattice() {
  // The closest points first, a 2x2x2 tile of lattice points per walk (MeshQuery::ClosestPoints:
  // the faces one search per point finds), seeded with the previous tile's faces; the tiles
  // snake through the block so that the seeds are near. Tiles at the far faces repeat points.
  static_assert((kBlockPts - 1) % 2 == 0, "tiles start at 0, 2, ..., kBlockPts - 1");
  int seeds[MeshQuery::kPacket], num_seeds = 0, row = 0;
  for (int ta = 0; ta < kBlockPts; ta += 2)
    for (int tc0 = 0; tc0 < kBlockPts; tc0 += 2, ++row) {
      const int tc = (ta & 2) ? kBlockPts - 1 - tc0 : tc0;
      for (int te0 = 0; te0 < kBlockPts; te0 += 2) {
        const int te = (row & 1) ? kBlockPts - 1 - te0 : te0;
        double xs[MeshQuery::kPacket], ys[MeshQuery::kPacket], zs[MeshQuery::kPacket], unbounded[MeshQuery::kPacket];
        int at[MeshQuery::kPacket];
        for (int m = 0; m < MeshQuery::kPacket; ++m) {
          const int a = std::min(ta + (m >> 2), kBlockPts - 1), c = std::min(tc + ((m >> 1) & 1), kBlockPts - 1),
                    e = std::min(te + (m & 1), kBlockPts - 1);
          const Vector3d p = LatticePoint(a, c, e);
          xs[m] = p[0];
          ys[m] = p[1];
          zs[m] = p[2];
          unbounded[m] = 1e300;
          at[m] = (a * kBlockPts + c) * kBlockPts + e;
        }
        MeshQuery::Closest found[MeshQuery::kPacket];
        q_.ClosestPoints(xs, ys, zs, MeshQuery::kPacket, unbounded, seeds, num_seeds, found);
        num_seeds = 0;
        for (int m = 0; m < MeshQuery::kPacket; ++m) {
          closest_[at[m]] = found[m];
          if (std::find(seeds, seeds + num_seeds, found[m].face) == seeds + num_seeds) seeds[num_seeds++] = found[m].face;
        }
      }
    }
  // Then the signs, point by point in serpentine order (consecutive points adjacent). On a
  // closed mesh, which points take the winding number's sign is known from the distances alone
  // (those outside the previous point's ball whose closest feature's normal is not trusted):
  // their winding numbers are evaluated first, 8 per walk.
  std::fill(w_at_, w_at_ + kBlockVals, std::numeric_limits<double>::quiet_NaN());
  if (balanced_) {
    wpts_.clear();
    wslot_.clear();
    double prev = -1;
    Vector3d prev_p;
    for (int a = 0; a < kBlockPts; ++a)
      for (int c = 0; c < kBlockPts; ++c)
        for (int e0 = 0; e0 < kBlockPts; ++e0) {
          const int e = (c & 1) ? kBlockPts - 1 - e0 : e0;
          const Vector3d p = LatticePoint(a, c, e);
          const int at = (a * kBlockPts + c) * kBlockPts + e;
          const bool carried = prev > 0 && prev > (p - prev_p).norm() * (1 + 1e-9);
          if (!carried && q_.SignNeedsWinding(p, closest_[at])) {
            wpts_.push_back(p);
            wslot_.push_back(at);
          }
          prev = std::sqrt(closest_[at].dist2);
          prev_p = p;
        }
    WindingNumbersOf(q_, wpts_, &wres_);
    for (size_t i = 0; i < wslot_.size(); ++i) w_at_[wslot_[i]] = wres_[i];
  }
  double prev = -1, prev_sign = 1;
  double w_ref = std::numeric_limits<double>::quiet_NaN(), w_slack = 0;  // open meshes: last w, its bound
  Vector3d prev_p;
  for (int a = 0; a < kBlockPts; ++a)
    for (int c = 0; c < kBlockPts; ++c) {
      for (int e0 = 0; e0 < kBlockPts; ++e0) {
        const int e = (c & 1) ? kBlockPts - 1 - e0 : e0;
        const Vector3d p = LatticePoint(a, c, e);
        const int at = (a * kBlockPts + c) * kBlockPts + e;
        const MeshQuery::Closest& cl = closest_[at];
        // Inside the previous point's distance ball the sign cannot change: only the unsigned
        // distance is needed (no winding number even near defects).
        MeshQuery::Signed sc;
        if (balanced_ && prev > 0 && prev > (p - prev_p).norm() * (1 + 1e-9)) {
          sc.d = std::sqrt(cl.dist2) * (prev_sign < 0 ? -1.0 : 1.0);
          sc.face = cl.face;
          sc.feature = cl.feature;
          sc.suspect = q_.SuspectBits(cl.face) != 0;
        } else if (!balanced_) {
          // Open boundaries: w varies, but by at most the step times WindingGradientBound
          // inside the previous point's (surface-free) ball; the side of the last evaluated w
          // is carried while that bound keeps it clear of 0.5.
          const double step = (p - prev_p).norm();
          int side = 0;
          if (std::isfinite(w_ref) && prev > step * (1 + 1e-9)) {
            const double room = std::abs(w_ref - 0.5) - kWindingMargin - w_slack;
            w_slack += step * q_.WindingGradientBound(p, step, std::max(room, 0.0) / step);
            if (std::abs(w_ref - 0.5) - kWindingMargin - w_slack > 0) side = w_ref >= 0.5 ? 1 : -1;
          } else {
            w_ref = std::numeric_limits<double>::quiet_NaN();
          }
          sc = q_.Sign(p, cl, side);
          if (std::isfinite(sc.w)) {
            w_ref = sc.w;
            w_slack = 0;
          }
        } else {
          sc = q_.Sign(p, cl, 0, w_at_[at]);  // (w_at_ is set wherever Sign needs it)
        }
        prev_sign = sc.d;
        const double d = sc.d;
        prev = std::abs(d);
        prev_p = p;
        out_.values[at] = static_cast<int16_t>(std::clamp(std::round(d * inv_scale_), -32767.0, 32767.0));
        dv_[at] = out_.values[at] * scale_;
        interior_[at] = sc.feature == 0;
        feature_at_[at] = static_cast<unsigned char>(sc.feature);
        face_at_[at] = sc.face;
        suspect_at_[at] = sc.suspect;
      }
    }
}

void BlockBuilder::SetCell(int a, int c, int e) {
  cell_ = (a * kBlock + c) * kBlock + e;
  const int at0 = (a * kBlockPts + c) * kBlockPts + e;
  for (int k = 0; k < 8; ++k) at_[k] = at0 + (k >> 2) * kBlockPts * kBlockPts + ((k >> 1) & 1) * kBlockPts + (k & 1);
  centre_ = lat_.origin + h_ * Vector3d(bi_ * kBlock + a + 0.5, bj_ * kBlock + c + 0.5, bk_ * kBlock + e + 0.5);
}

// The exact distance from x (|x - centre| <= delta) to the candidates, scanned by distance to
// the centre until the next cannot beat the best.
double BlockBuilder::Nearest(const Vector3d& x) const {
  const double delta = (x - centre_).norm() * (1 + 1e-12);
  double best = 1e300;
  for (const auto& [dist_c, f] : ranked_) {
    if (dist_c - delta > 0 && (dist_c - delta) * (dist_c - delta) >= best) break;
    int feature;
    const double d2 = (ClosestOnTriangle(x, pm_.a[f], pm_.b[f], pm_.c[f], &feature) - x).squaredNorm();
    best = std::min(best, d2);
  }
  return std::sqrt(best);
}

// Nearest's scan for n points at once across SIMD lanes (n a multiple of 8, so that the kernel
// runs full vectors; points not active from the start pad): the squared distance pbest from
// each active point to the candidates, scanned until the next cannot beat its best.
void BlockBuilder::NearestLanes(const double* px, const double* py, const double* pz, const double* pdelta, bool* pact,
                                int n, double* pbest) {
  double p2[kMaxLanes];
  for (const auto& [dist_c, f] : ranked_) {
    bool any = false;
    for (int m = 0; m < n; ++m)
      if (pact[m]) {
        if (dist_c - pdelta[m] > 0 && (dist_c - pdelta[m]) * (dist_c - pdelta[m]) >= pbest[m]) pact[m] = false;
        else any = true;
      }
    if (!any) break;
    if (HasAvx512()) {
      NearestStepAvx512(px, py, pz, pact, n, BoundOf(f), pm_.a[f], pm_.b[f], pm_.c[f], pbest);
      continue;
    }
    Dist2(f, px, py, pz, n, p2);
    for (int m = 0; m < n; ++m)
      if (pact[m] && p2[m] < pbest[m]) pbest[m] = p2[m];
  }
}

// A face meeting the cell's sphere that no corner sees and that turns away from all they see
// (a thin wall or slot inside the cell) voids the analytic bounds.
bool BlockBuilder::Intruder() {
  const double r2 = cell_r_ * cell_r_;  // (the faces FacesWithin(centre, cell_r) finds)
  for (const auto& [d2, f] : near_[cell_]) {
    if (!(d2 <= r2)) continue;
    bool parallel = false;
    for (int k = 0; k < 8 && !parallel; ++k)
      parallel = face_at_[at_[k]] == f || q_.face_normal(face_at_[at_[k]]).dot(q_.face_normal(f)) >= kCosSeen;
    if (!parallel) return true;
  }
  return false;
}

// The interpolation error measured at the centre, the 6 face centres and 8 points near the
// corners (where a kink can clip the cell), all 15 at once across SIMD lanes (NearestLanes; a
// 16th lane pads): true when any misses.
bool BlockBuilder::MeasuredOff() {
  constexpr int kPts = 15, kLanes = 16;
  double px[kLanes], py[kLanes], pz[kLanes], pdelta[kLanes], pbest[kLanes], pv[kLanes];
  bool pact[kLanes];
  for (int m = 0; m < kPts; ++m) {
    double fr[3];
    if (m < 7) {
      static constexpr int kFace[7][3] = {{1, 1, 1}, {0, 1, 1}, {2, 1, 1}, {1, 0, 1}, {1, 2, 1}, {1, 1, 0}, {1, 1, 2}};
      for (int k = 0; k < 3; ++k) fr[k] = 0.5 * kFace[m][k];
    } else {
      for (int k = 0; k < 3; ++k) fr[k] = (((m - 7) >> (2 - k)) & 1) ? 0.8 : 0.2;
    }
    double v = 0;
    for (int k = 0; k < 8; ++k) v += Weighted(dv_[at_[k]], k, fr);
    pv[m] = v;
    const Vector3d x = centre_ + h_ * Vector3d(fr[0] - 0.5, fr[1] - 0.5, fr[2] - 0.5);
    px[m] = x[0]; py[m] = x[1]; pz[m] = x[2];
    pdelta[m] = (x - centre_).norm() * (1 + 1e-12);
    pbest[m] = 1e300;
    pact[m] = true;
  }
  PadLanes(kPts, kLanes, px, py, pz, pdelta, pbest, pact);
  NearestLanes(px, py, pz, pdelta, pact, kLanes, pbest);
  for (int m = 0; m < kPts; ++m)
    if (std::abs(std::abs(pv[m]) - std::sqrt(pbest[m])) > kCellTolerance) return true;
  return false;
}

// Faces no corner sees can still be closest inside the cell (small faces, thin walls: at
// 0.4 mm voxels the 15 points miss some): measured again where each of the 12 nearest such
// faces comes closest to the cell, all at once (NearestLanes). True when the cell must be
// exact (whichever condition holds first: the answer is their "or").
bool BlockBuilder::UnseenFacesOff() {
  constexpr int kPts = 12, kLanes = 16;
  double px[kLanes], py[kLanes], pz[kLanes], pdelta[kLanes], pbest[kLanes], pv[kLanes];
  bool pact[kLanes];
  int n = 0;
  for (size_t j = 0; j < ranked_.size() && n < kPts; ++j) {
    const int f = ranked_[j].second;
    bool seen = false, parallel = false;
    for (int k = 0; k < 8; ++k) {
      seen |= face_at_[at_[k]] == f;
      parallel |= q_.face_normal(face_at_[at_[k]]).dot(q_.face_normal(f)) >= kCosSeen;
    }
    if (seen) continue;
    // A face that meets the cell's sphere and turns away from every face the corners see (a
    // thin wall, a sliver) bends the field inside the cell: exact.
    if (!parallel && ranked_[j].first <= cell_r_) return true;
    int feature;
    const Vector3d q = ClosestOnTriangle(centre_, pm_.a[f], pm_.b[f], pm_.c[f], &feature);
    double fr[3];
    for (int k = 0; k < 3; ++k) fr[k] = std::clamp((q[k] - centre_[k]) / h_ + 0.5, 0.02, 0.98);
    double v = 0;
    for (int k = 0; k < 8; ++k) v += Weighted(dv_[at_[k]], k, fr);
    pv[n] = v;
    const Vector3d x = centre_ + h_ * Vector3d(fr[0] - 0.5, fr[1] - 0.5, fr[2] - 0.5);
    px[n] = x[0]; py[n] = x[1]; pz[n] = x[2];
    pdelta[n] = (x - centre_).norm() * (1 + 1e-12);
    pbest[n] = 1e300;
    pact[n] = true;
    ++n;
  }
  if (n == 0) return false;
  const int lanes = n <= 8 ? 8 : kLanes;
  PadLanes(n, lanes, px, py, pz, pdelta, pbest, pact);
  NearestLanes(px, py, pz, pdelta, pact, lanes, pbest);
  for (int m = 0; m < n; ++m)
    if (std::abs(std::abs(pv[m]) - std::sqrt(pbest[m])) > kCellTolerance) return true;
  return false;
}

BlockBuilder::Corners BlockBuilder::ReadCorners() const {
  const int at0 = at_[0];
  Corners k;
  k.same_feature = !interior_[at0];
  const Vector3d n0 = q_.face_normal(face_at_[at0]);
  for (int c = 0; c < 8; ++c) {
    k.mixed |= face_at_[at_[c]] != face_at_[at0] || !interior_[at_[c]];
    k.feature_seen |= !interior_[at_[c]];
    k.same_feature &= face_at_[at_[c]] == face_at_[at0] && feature_at_[at_[c]] == feature_at_[at0];
    k.cos_min = std::min(k.cos_min, q_.face_normal(face_at_[at_[c]]).dot(n0));
    k.dmin = std::min(k.dmin, std::abs(dv_[at_[c]]));
    k.defect |= suspect_at_[at_[c]] != 0;
  }
  // All corners see the inside of one face: the field is linear in the cell. Where no corner
  // is within cell_r of the surface, no surface crosses the cell and its sign is every
  // corner's: the defect does not matter. (The bounds in Classify still need every corner's
  // faces to be clean: between a buried face and the one it duplicates the field is a tent,
  // not an envelope of planes.)
  k.any_suspect = k.defect;
  if (balanced_) k.defect &= k.dmin <= cell_r_;  // (open meshes: w changes off the surface too)
  return k;
}

// The face searches of the cells Classify will search, 8 cells per walk
// (MeshQuery::FacesWithinDist2s), 2x2x2 tiles of cells at a time: every face that can be
// closest to some point x of the cell. d(x) <= |d(centre)| + cell_r, and the closest face to x
// lies within d(x) + cell_r of the centre; one search gathers the faces within the largest
// radius this can need, with their distances (Classify takes the closest distance and the ball
// from them, Intruder the faces within cell_r).
void BlockBuilder::SearchCells() {
  constexpr int kPacket = MeshQuery::kPacket;
  double xs[kPacket], ys[kPacket], zs[kPacket], radius[kPacket];
  std::vector<std::pair<double, int>>* out[kPacket];
  int pending = 0;
  auto flush = [&]() {
    if (pending > 0) q_.FacesWithinDist2s(xs, ys, zs, pending, radius, out);
    pending = 0;
  };
  for (int ta = 0; ta < kBlock; ta += 2)
    for (int tc = 0; tc < kBlock; tc += 2)
      for (int te = 0; te < kBlock; te += 2)
        for (int m = 0; m < 8; ++m) {
          SetCell(ta + (m >> 2), tc + ((m >> 1) & 1), te + (m & 1));
          const Corners k = ReadCorners();
          if (!Searched(k)) continue;
          near_[cell_].clear();
          xs[pending] = centre_[0];
          ys[pending] = centre_[1];
          zs[pending] = centre_[2];
          radius[pending] = (std::sqrt(CentreBound2(k)) + 2 * cell_r_ + 1e-12) * (1 + 1e-9);
          out[pending] = &near_[cell_];
          if (++pending == kPacket) flush();
        }
  flush();
}

// True when the cell must be exact. Leaves the candidate faces in ranked_ (exact cells only).
bool BlockBuilder::Classify() {
  // A cell near a sharp or defective feature, or whose corners see faces bent by more than
  // kSharpDeg, is exact. One whose corners all see the inside of one face is trilinear (the
  // field is linear there). The rest ("mixed": several faces of a smooth piece, or a smooth
  // edge) are measured. A corner whose sign came from the winding number (a defect is near)
  // makes the cell exact, with the winding-number sign (WindingCell).
  const Corners k = ReadCorners();
  const int at0 = at_[0];
  const bool mixed = k.mixed, feature_seen = k.feature_seen, same_feature = k.same_feature, defect = k.defect,
             any_suspect = k.any_suspect;
  const double dmin = k.dmin, cos_min = k.cos_min;
  dmin_ = dmin;
  defect_ = defect;
  if (!mixed && !defect) return false;
  // Cells that hold no point within the band need no accuracy.
  if (dmin - cell_r_ > band_) return false;
  // Corners see the insides of faces bent by at most theta (and no edge or vertex): the field
  // is a lower envelope of planes whose gradients differ by <= theta, and the trilinear
  // interpolant errs by at most theta h sqrt(3) / 4 - when the corners' faces are all that is
  // near (no Intruder).
  const double theta = 2 * std::acos(std::clamp(cos_min, -1.0, 1.0));
  const bool bounded = !any_suspect && !Intruder();
  if (bounded && !feature_seen && theta * h_ * 0.45 <= kCellTolerance) return false;
  // All corners see one edge (or vertex) from afar: the field is the distance to a line
  // (point), smooth with Hessian trace 1/rho (2/rho), rho >= dmin - cell_r, and the trilinear
  // interpolant errs by at most h^2 trace / 8.
  if (same_feature && bounded) {
    const double rho = dmin - cell_r_;
    const double trace = (feature_at_[at0] >= 4 ? 2.0 : 1.0) / std::max(rho, 1e-12);
    if (rho > 0 && h_ * h_ * trace / 8 <= kCellTolerance) return false;
  }
  // The faces that can be closest to some point of the cell (SearchCells).
  IWM_CHECK(Searched(k), "assets.sdf: cell ", cell_, " of a block of '", pm_.mesh->name, "' was not searched");
  const std::vector<std::pair<double, int>>& near2 = near_[cell_];
  const double dc_bound2 = CentreBound2(k);
  double dc2 = dc_bound2;
  for (const auto& [d2, f] : near2) dc2 = std::min(dc2, d2);
  const double dc = std::sqrt(dc2);
  const double r_ball = dc + 2 * cell_r_ + 1e-12, r_ball2 = r_ball * r_ball;
  // Sorted by distance to the centre, so a search from x (|x - centre| <= delta) stops at the
  // first face with dist(centre) - delta >= the best found.
  ranked_.clear();
  for (const auto& [d2, f] : near2)
    if (d2 <= r_ball2) ranked_.emplace_back(std::sqrt(d2), f);
  if (ranked_.empty()) ranked_.emplace_back(DistTo(face_at_[at0], centre_), face_at_[at0]);
  std::sort(ranked_.begin(), ranked_.end());
  // Corners on faces bent by more than 25 degrees near the surface: a kink crosses the cell.
  // Otherwise the interpolation error is measured.
  if (defect || (theta > 25.0 * 3.14159265358979323846 / 180.0 && dmin - cell_r_ < 0.0005)) return true;
  return MeasuredOff() || UnseenFacesOff();
}

// The exact cell's list: the faces closest to the points of a 4^3 grid over the cell (of the
// candidates), and those within h/16 of closest at one of them (they can win between grid
// points), so that the list is short; plus the corners' own faces.
void BlockBuilder::ListFaces() {
  sel_.clear();
  stamp_id_ = ++generation_;
  for (int k = 0; k < 8; ++k) Add(face_at_[at_[k]]);
  // All 64 points at once, face by face (SIMD lanes); each point scans the ranked faces until
  // the next cannot come within `tie` of its best, as a point-by-point scan would.
  const double tie = h_ / 16;
  const size_t nr = ranked_.size();
  dd_.resize(64 * nr);
  // The points octant-major (point m: octant m >> 3, corner m & 7 of it; the order does not
  // change the result). gused: how many ranked faces a point scanned (-1 while it still
  // scans); gfinal: its best distance then.
  double gx[64], gy[64], gz[64], gdelta[64], gbest[64], gfinal[64];
  int64_t gused[64];
  double ox[8], oy[8], oz[8], orad[8];
  for (int m = 0; m < 64; ++m) {
    const int o = m >> 3, l = m & 7;
    const Vector3d x = centre_ + h_ * (Vector3d(2 * (o >> 2) + (l >> 2), 2 * ((o >> 1) & 1) + ((l >> 1) & 1),
                                                2 * (o & 1) + (l & 1)) / 3.0 - Vector3d::Constant(0.5));
    gx[m] = x[0]; gy[m] = x[1]; gz[m] = x[2];
    gdelta[m] = (x - centre_).norm() * (1 + 1e-12);
    gbest[m] = 1e300;
    gfinal[m] = 1e300;
    gused[m] = -1;
  }
  // Octant centres and radius (h sqrt(3) / 6): the distance to a face at an octant's point is
  // at least its distance at the centre minus the radius (1-Lipschitz); the radius holds a
  // margin for rounding (far above it, far below tie: it hardly costs a skip).
  const double orad1 = h_ * (std::sqrt(3.0) / 6) * (1 + 1e-9) + 1e-9;
  for (int o = 0; o < 8; ++o) {
    const Vector3d c = centre_ + h_ * (Vector3d(2 * (o >> 2) + 0.5, 2 * ((o >> 1) & 1) + 0.5, 2 * (o & 1) + 0.5) / 3.0 -
                                       Vector3d::Constant(0.5));
    ox[o] = c[0]; oy[o] = c[1]; oz[o] = c[2];
    orad[o] = orad1;
  }
  size_t scanned = 0;
  for (; scanned < nr; ++scanned) {
    if (StopScans(ranked_[scanned].first, tie, scanned, gdelta, gbest, gfinal, gused) == 0) break;
    const int f = ranked_[scanned].second;
    if (HasAvx512())
      FacePointsAvx512(gx, gy, gz, gused, scanned > 0 ? &BoundOf(f) : nullptr, tie, pm_.a[f], pm_.b[f], pm_.c[f],
                       &dd_[scanned * 64], gbest);
    else
      FaceOctants(gx, gy, gz, gused, ox, oy, oz, orad, scanned > 0, tie, pm_.a[f], pm_.b[f], pm_.c[f],
                  &dd_[scanned * 64], gbest);
  }
  for (int m = 0; m < 64; ++m)
    if (gused[m] < 0) {
      gused[m] = static_cast<int64_t>(scanned);
      gfinal[m] = gbest[m];
    }
  // A face joins when it comes within `tie` of the best at some point that scanned it.
  for (size_t j = 0; j < scanned; ++j)
    if (TieHits(&dd_[j * 64], static_cast<int64_t>(j), gused, gfinal, tie)) Add(ranked_[j].second);
}

// Near a defect the sign comes from the winding number: its value at a reference point of the
// cell plus the signed crossings of the segment from there to the query point with the faces
// that meet the cell (all of them join the list). (Elsewhere the corner whose distance ball
// holds the point gives the sign, and some corner's does when no surface crosses the cell.)
void BlockBuilder::WindingCell() {
  bool winding = defect_;
  if (dmin_ <= cell_r_ || !balanced_)
    for (int f : sel_) winding |= q_.SuspectBits(f) != 0;
  if (!winding) return;
  for (const auto& [dist_c, f] : ranked_)
    if (dist_c <= cell_r_ * (1 + 1e-9) + 1e-15) Add(f);
  int best_ref = 0;
  double best_clear = -1;
  for (int r = 0; r < kWindingRefs && best_clear < 0.05 * h_; ++r) {
    const double clear = Nearest(centre_ + h_ * WindingRef(r));
    if (clear > best_clear * 1.5) {  // prefer the centre unless another point is clearly freer
      best_clear = clear;
      best_ref = r;
    }
  }
  BlockLists& bl = *out_.lists;
  bl.wcell.push_back(static_cast<int32_t>(bl.cell_len.size()));
  bl.wref.push_back(static_cast<uint8_t>(best_ref));
  bl.wval.push_back(0.f);
  if (balanced_) {  // evaluated with the block's other cells' (FinishWinding)
    cell_wpts_.push_back(centre_ + h_ * WindingRef(best_ref));
    cell_wslot_.push_back(static_cast<int>(bl.wval.size() - 1));
  }
}

// The winding numbers of the block's winding cells (closed meshes), 8 per walk.
void BlockBuilder::FinishWinding() {
  WindingNumbersOf(q_, cell_wpts_, &wres_);
  for (size_t i = 0; i < cell_wslot_.size(); ++i) out_.lists->wval[cell_wslot_[i]] = static_cast<float>(wres_[i]);
  cell_wpts_.clear();
  cell_wslot_.clear();
}

// Appends the cell's list (sorted faces, as indices into the block's table).
void BlockBuilder::StoreList() {
  BlockLists& bl = *out_.lists;
  std::sort(sel_.begin(), sel_.end());
  for (int f : sel_) {
    if (table_pos_[f].first != block_gen_) {
      IWM_CHECK(bl.table.size() < 65535, "assets.sdf: too many faces near one block of '", pm_.mesh->name, "'");
      table_pos_[f] = {block_gen_, static_cast<int>(bl.table.size())};
      bl.table.push_back(f);
    }
    bl.idx.push_back(static_cast<uint16_t>(table_pos_[f].second));
  }
  bl.cell_len.push_back(static_cast<uint32_t>(sel_.size()));
}

}  // namespace

void BuildFineBlock(const PreparedMesh& pm, const Lattice& lat, int block, double scale, double band, BlockOut out) {
  BlockBuilder(pm, lat, block, scale, band, out).Run();
}

}  // namespace iwm::assets::sdf_build
