#include "assets/sdf.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>

#include "assets/mesh_props.h"
#include "assets/mesh_query.h"
#include "core/atomic_file.h"
#include "core/error.h"
#include "core/log.h"
#include "core/safetensors.h"
#include "core/thread_pool.h"

namespace iwm::assets {
namespace {

using Eigen::Vector3d;
constexpr const char* kFormat = "iwm-sdf-6";
constexpr double kCellTolerance = 1e-6;  // trilinear error at a cell centre that sends the cell exact

void For(int threads, size_t n, const std::function<void(size_t)>& fn) {
  if (threads == 1 || n < 2) {
    for (size_t i = 0; i < n; ++i) fn(i);
  } else {
    GlobalPool().ParallelFor(n, [&](size_t i, int) { fn(i); });
  }
}

uint64_t Fnv(uint64_t h, const void* data, size_t n) {
  const auto* p = static_cast<const unsigned char*>(data);
  for (size_t i = 0; i < n; ++i) {
    h ^= p[i];
    h *= 1099511628211ull;
  }
  return h;
}

}  // namespace

double SdfOptions::ResolvedVoxel(double longest_side_m) const {
  if (voxel_m > 0) return voxel_m;
  const double want = gap_m > 0 ? gap_m / 2.0 : longest_side_m / 256.0;
  return std::clamp(want, min_voxel_m, max_voxel_m);
}

std::string SdfOptions::Key() const {
  char buf[256];
  std::snprintf(buf, sizeof buf, "%s voxel=%.9g gap=%.9g band=%.9g margin=%.9g min=%.9g max=%.9g mem=%.9g", kFormat,
                voxel_m, gap_m, band_m, margin_m, min_voxel_m, max_voxel_m, max_memory_mb);
  return buf;
}

std::string Sdf::CacheKey(const TriMesh& mesh, const SdfOptions& options) {
  uint64_t h = 1469598103934665603ull;
  h = Fnv(h, mesh.vertices.data(), sizeof(double) * mesh.vertices.size());
  h = Fnv(h, mesh.faces.data(), sizeof(int) * mesh.faces.size());
  const std::string k = options.Key();
  h = Fnv(h, k.data(), k.size());
  char buf[32];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

std::shared_ptr<const Sdf> Sdf::Build(const TriMesh& mesh, const SdfOptions& opt) {
  IWM_CHECK(mesh.num_faces() > 0, "assets.sdf: mesh '", mesh.name, "' is empty");
  IWM_CHECK(opt.band_m > 0 && opt.margin_m >= 0 && opt.min_voxel_m > 0 && opt.max_voxel_m >= opt.min_voxel_m,
            "assets.sdf: bad options for '", mesh.name, "' (", opt.Key(), ")");
  const double t0 = ClockSeconds();
  auto sdf = std::shared_ptr<Sdf>(new Sdf());
  Sdf& s = *sdf;
  s.name_ = mesh.name;
  const MeshQuery query(mesh);
  const Aabb box = BoundingBox(mesh);
  double h = opt.ResolvedVoxel(box.size().maxCoeff());
  IWM_CHECK(std::isfinite(h) && h > 0, "assets.sdf: voxel must be > 0 (got ", h, ")");
  const Vector3d lo = box.lo - Vector3d::Constant(opt.margin_m);
  const Vector3d ext = box.size() + Vector3d::Constant(2 * opt.margin_m);
  const int threads = opt.threads;
  double bs = 0, half_diag = 0;
  int c0 = 0, c1 = 0, c2 = 0;
  std::vector<double> coarse_d;
  std::vector<int> fine_list;
  // The voxel grows (at most 4 times) when the fine blocks would not fit in max_memory_mb.
  for (int attempt = 0;; ++attempt) {
    bs = kBlock * h;
    for (int k = 0; k < 3; ++k) s.nb_[k] = std::max(1, static_cast<int>(std::ceil(ext[k] / bs)));
    const double cells = double(s.nb_[0]) * s.nb_[1] * s.nb_[2] * kBlockVals;
    IWM_CHECK(cells < 4e9, "assets.sdf: lattice too large for '", mesh.name, "' (voxel ", h, " m)");
    for (int k = 0; k < 3; ++k) s.origin_[k] = lo[k] - 0.5 * (s.nb_[k] * bs - ext[k]);
    s.h_ = h;
    s.inv_h_ = 1.0 / h;
    s.band_ = opt.band_m;
    half_diag = 0.5 * std::sqrt(3.0) * bs;

    // Coarse lattice at block corners.
    c0 = s.nb_[0] + 1; c1 = s.nb_[1] + 1; c2 = s.nb_[2] + 1;
    s.coarse_.assign(static_cast<size_t>(c0) * c1 * c2, 0.f);
    coarse_d.assign(s.coarse_.size(), 0.0);
    For(threads, static_cast<size_t>(c0) * c1, [&](size_t ij) {
      const int i = static_cast<int>(ij / c1), j = static_cast<int>(ij % c1);
      double prev = -1;
      Vector3d prev_p;
      for (int k = 0; k < c2; ++k) {
        const Vector3d p = s.origin_ + bs * Vector3d(i, j, k);
        const double hint = prev >= 0 ? prev + (p - prev_p).norm() : -1;
        const double d = query.SignedDistance(p, hint);
        coarse_d[(ij)*c2 + k] = d;
        prev = std::abs(d);
        prev_p = p;
      }
    });
    for (size_t i = 0; i < coarse_d.size(); ++i) s.coarse_[i] = static_cast<float>(coarse_d[i]);

    // Fine blocks: every block that may hold a point with |d| <= band. The field is
    // 1-Lipschitz, so |d| >= |d(centre)| - half_diag inside a block.
    s.block_.assign(static_cast<size_t>(s.nb_[0]) * s.nb_[1] * s.nb_[2], -1);
    std::vector<unsigned char> fine_flag(s.block_.size(), 0);
    For(threads, static_cast<size_t>(s.nb_[0]) * s.nb_[1], [&](size_t ij) {
      const int i = static_cast<int>(ij / s.nb_[1]), j = static_cast<int>(ij % s.nb_[1]);
      for (int k = 0; k < s.nb_[2]; ++k) {
        double m = 1e300;
        for (int c = 0; c < 8; ++c) {
          const int ii = i + (c >> 2), jj = j + ((c >> 1) & 1), kk = k + (c & 1);
          m = std::min(m, std::abs(coarse_d[(static_cast<size_t>(ii) * c1 + jj) * c2 + kk]));
        }
        if (m - 2 * half_diag > opt.band_m) continue;  // no corner is near: the centre cannot be
        const Vector3d centre = s.origin_ + bs * Vector3d(i + 0.5, j + 0.5, k + 0.5);
        const double dc = std::abs(query.SignedDistance(centre, m + half_diag));
        fine_flag[(static_cast<size_t>(i) * s.nb_[1] + j) * s.nb_[2] + k] = dc - half_diag <= opt.band_m;
      }
    });
    fine_list.clear();
    for (size_t b = 0; b < fine_flag.size(); ++b)
      if (fine_flag[b]) {
        s.block_[b] = static_cast<int32_t>(fine_list.size());
        fine_list.push_back(static_cast<int>(b));
      }

    const double estimate_mb = (fine_list.size() * (kBlockVals * 3.1 + 64.0) + s.block_.size() * 4.0 +
                                s.coarse_.size() * 4.0 + mesh.num_faces() * 241.0) / 1e6;
    if (opt.max_memory_mb <= 0 || estimate_mb <= opt.max_memory_mb || attempt == 4) break;
    h *= std::pow(estimate_mb / opt.max_memory_mb, 0.4) * 1.02;
  }
  s.num_fine_ = static_cast<int>(fine_list.size());
  s.scale_ = (opt.band_m + 3 * half_diag) / 32000.0;
  s.fine_.assign(static_cast<size_t>(s.num_fine_) * kBlockVals, 0);
  s.code_.assign(static_cast<size_t>(s.num_fine_) * kBlockVals, 0);
  std::vector<std::vector<int32_t>> lists(fine_list.size());
  s.exact_.assign(static_cast<size_t>(s.num_fine_) * 8, 0);
  const double cos_sharp = std::cos(MeshQuery::kSharpDeg * 3.14159265358979323846 / 180.0);
  const double inv_scale = 1.0 / s.scale_;
  For(threads, fine_list.size(), [&](size_t fi) {
    const int b = fine_list[fi];
    const int bi = b / (s.nb_[1] * s.nb_[2]), bj = (b / s.nb_[2]) % s.nb_[1], bk = b % s.nb_[2];
    int16_t* out = &s.fine_[fi * kBlockVals];
    uint8_t* code = &s.code_[fi * kBlockVals];
    std::vector<int32_t>& list = lists[fi];
    std::vector<unsigned char> sharp(kBlockVals);
    std::vector<int> face_at(kBlockVals);
    double prev = -1;
    Vector3d prev_p;
    for (int a = 0; a < kBlockPts; ++a)
      for (int c = 0; c < kBlockPts; ++c) {
        // Serpentine order keeps consecutive points adjacent, so the hint stays tight.
        for (int e0 = 0; e0 < kBlockPts; ++e0) {
          const int e = (c & 1) ? kBlockPts - 1 - e0 : e0;
          const Vector3d p = s.origin_ + h * Vector3d(bi * kBlock + a, bj * kBlock + c, bk * kBlock + e);
          const double hint = prev >= 0 ? prev + (p - prev_p).norm() : -1;
          const MeshQuery::Signed sc = query.SignedClosest(p, hint);
          const double d = sc.d;
          prev = std::abs(d);
          prev_p = p;
          const double qv = std::clamp(std::round(d * inv_scale), -32767.0, 32767.0);
          const int at = (a * kBlockPts + c) * kBlockPts + e;
          out[at] = static_cast<int16_t>(qv);
          uint8_t cc = kOverflow;
          auto it = std::find(list.begin(), list.end(), sc.face);
          if (it != list.end()) {
            cc = static_cast<uint8_t>(it - list.begin());
          } else if (list.size() < kOverflow) {
            cc = static_cast<uint8_t>(list.size());
            list.push_back(sc.face);
          }
          if (cc != kOverflow && sc.feature == 0) cc |= 0x80;
          code[at] = cc;
          sharp[at] = query.FeatureSharp(sc.face, sc.feature) || cc == kOverflow;
          face_at[at] = sc.face;
        }
      }
    // Cells near a sharp feature, or whose corners see faces bent by more than kSharpDeg.
    uint64_t* bits = &s.exact_[fi * 8];
    for (int a = 0; a < kBlock; ++a)
      for (int c = 0; c < kBlock; ++c)
        for (int e = 0; e < kBlock; ++e) {
          const int at0 = (a * kBlockPts + c) * kBlockPts + e;
          bool exact = false, overflow = false;
          const Vector3d n0 = query.face_normal(face_at[at0]);
          for (int k = 0; k < 8; ++k) {
            const int at = at0 + (k >> 2) * kBlockPts * kBlockPts + ((k >> 1) & 1) * kBlockPts + (k & 1);
            overflow |= (code[at] & 0x7f) == kOverflow;
            exact |= sharp[at] || query.face_normal(face_at[at]).dot(n0) < cos_sharp;
          }
          if (!exact && !overflow) {
            // Corners on different faces of a smooth piece: trilinear is close but not exact
            // (tight fillets). Check at the cell centre and go exact when it errs.
            bool mixed = false;
            for (int k = 1; k < 8 && !mixed; ++k) {
              const int at = at0 + (k >> 2) * kBlockPts * kBlockPts + ((k >> 1) & 1) * kBlockPts + (k & 1);
              mixed = face_at[at] != face_at[at0] || (code[at] & 0x80) == 0;
            }
            if (mixed) {
              double tri = 0;
              for (int k = 0; k < 8; ++k) {
                const int at = at0 + (k >> 2) * kBlockPts * kBlockPts + ((k >> 1) & 1) * kBlockPts + (k & 1);
                tri += out[at] * s.scale_;
              }
              tri *= 0.125;
              const Vector3d centre =
                  s.origin_ + h * Vector3d(bi * kBlock + a + 0.5, bj * kBlock + c + 0.5, bk * kBlock + e + 0.5);
              const double d = query.SignedDistance(centre, std::abs(tri) + h);
              exact = std::abs(d - tri) > kCellTolerance;
            }
          }
          if (exact && !overflow) {
            const int cell = (a * kBlock + c) * kBlock + e;
            bits[cell >> 6] |= uint64_t{1} << (cell & 63);
          }
        }
  });
  // Keep codes only for blocks that have exact cells (the others never read them).
  {
    s.code_block_.assign(s.num_fine_, -1);
    std::vector<uint8_t> packed;
    for (int fi = 0; fi < s.num_fine_; ++fi) {
      bool any = false;
      for (int w = 0; w < 8; ++w) any |= s.exact_[static_cast<size_t>(fi) * 8 + w] != 0;
      if (!any) continue;
      s.code_block_[fi] = static_cast<int32_t>(packed.size() / kBlockVals);
      packed.insert(packed.end(), s.code_.begin() + static_cast<size_t>(fi) * kBlockVals,
                    s.code_.begin() + static_cast<size_t>(fi + 1) * kBlockVals);
    }
    s.code_ = std::move(packed);
  }
  s.list_begin_.assign(1, 0);
  for (const auto& l : lists) {
    s.list_.insert(s.list_.end(), l.begin(), l.end());
    s.list_begin_.push_back(static_cast<int32_t>(s.list_.size()));
  }
  s.tri_.resize(static_cast<size_t>(mesh.num_faces()) * kTriStride);
  s.trusted_.resize(mesh.num_faces());
  for (int f = 0; f < mesh.num_faces(); ++f) {
    double* t = &s.tri_[static_cast<size_t>(kTriStride) * f];
    for (int c = 0; c < 3; ++c)
      for (int k = 0; k < 3; ++k) t[3 * c + k] = mesh.vertices(mesh.faces(f, c), k);
    for (int feature = 0; feature < 7; ++feature) {  // face, 3 edge and 3 vertex pseudo-normals
      const Vector3d n = query.FeatureNormal(f, feature);
      for (int k = 0; k < 3; ++k) t[9 + 3 * feature + k] = n[k];
    }
    s.trusted_[f] = query.FaceTrusted(f) ? 1 : 0;
  }
  s.build_s_ = ClockSeconds() - t0;
  return sdf;
}

Eigen::Vector3d Sdf::extent() const { return kBlock * h_ * Vector3d(nb_[0], nb_[1], nb_[2]); }

size_t Sdf::MemoryBytes() const {
  return sizeof(Sdf) + block_.size() * sizeof(int32_t) + coarse_.size() * sizeof(float) +
         fine_.size() * sizeof(int16_t) + code_.size() + code_block_.size() * 4 + list_begin_.size() * 4 + list_.size() * 4 +
         tri_.size() * sizeof(double) + trusted_.size() + exact_.size() * 8;
}

double Sdf::Exact(const double* x, int fb, const uint8_t* codes, double trilinear, double* g) const {
  const int32_t* list = &list_[list_begin_[fb]];
  uint8_t seen[8];
  int ns = 0;
  double best = 1e300;
  int best_face = -1, best_feature = 0;
  Vector3d best_q;
  const Vector3d p(x[0], x[1], x[2]);
  for (int k = 0; k < 8; ++k) {
    const uint8_t idx = codes[k] & 0x7f;
    if (idx == kOverflow) {
      return trilinear;  // gradient already set by the caller
    }
    bool dup = false;
    for (int j = 0; j < ns; ++j) dup |= seen[j] == idx;
    if (dup) continue;
    seen[ns++] = idx;
    const int f = list[idx];
    const double* t = &tri_[kTriStride * static_cast<size_t>(f)];
    int feature;
    const Vector3d q = ClosestOnTriangle(p, Vector3d(t[0], t[1], t[2]), Vector3d(t[3], t[4], t[5]),
                                         Vector3d(t[6], t[7], t[8]), &feature);
    const double d2 = (q - p).squaredNorm();
    if (d2 < best) {
      best = d2;
      best_face = f;
      best_feature = feature;
      best_q = q;
    }
  }
  const double u = std::sqrt(best);
  const double* t = &tri_[kTriStride * static_cast<size_t>(best_face)];
  const Vector3d n(t[9], t[10], t[11]);
  // Sign from the closest feature's pseudo-normal (exact on a clean mesh), checked as
  // MeshQuery does; near defects, or when the local evidence disagrees, from the lattice.
  double sign = trilinear < 0 ? -1.0 : 1.0;
  if (trusted_[best_face]) {
    const Vector3d r = p - best_q;
    const Vector3d pn(t[9 + 3 * best_feature], t[10 + 3 * best_feature], t[11 + 3 * best_feature]);
    const double sd = r.dot(pn);
    bool ok = sd != 0;
    if (best_feature >= 1 && best_feature <= 3) ok &= (r.dot(n) < 0) == (r.dot(pn - n) < 0);
    else if (best_feature >= 4) ok &= std::abs(sd) >= 0.5 * u * pn.norm();
    if (ok) sign = sd < 0 ? -1.0 : 1.0;
  }
  if (g) {
    Vector3d dir = u > 1e-12 ? Vector3d((p - best_q) * (sign / u)) : n;
    g[0] = dir[0]; g[1] = dir[1]; g[2] = dir[2];
  }
  return sign * u;
}

double Sdf::Sample(double x_in, double y_in, double z_in, double* g) const {
  const double x = x_in, y = y_in, z = z_in;
  const double u[3] = {(x - origin_[0]) * inv_h_, (y - origin_[1]) * inv_h_, (z - origin_[2]) * inv_h_};
  double cu[3], out[3];
  int ci[3];
  double f[3];
  bool outside = false;
  for (int k = 0; k < 3; ++k) {
    const double n = nb_[k] * kBlock;
    const double c = std::clamp(u[k], 0.0, n * (1 - 1e-12));
    out[k] = (u[k] - c) * h_;
    outside |= out[k] != 0;
    cu[k] = c;
    ci[k] = std::min(static_cast<int>(c), nb_[k] * kBlock - 1);
    f[k] = c - ci[k];
  }
  const int bi = ci[0] >> 3, bj = ci[1] >> 3, bk = ci[2] >> 3;
  const int32_t fb = block_[(bi * nb_[1] + bj) * nb_[2] + bk];
  double v[8];
  double cell;
  const uint8_t* codes = nullptr;
  uint8_t cc[8];
  if (fb >= 0) {
    const int16_t* base = &fine_[static_cast<size_t>(fb) * kBlockVals];
    const int li = ci[0] & 7, lj = ci[1] & 7, lk = ci[2] & 7;
    const int16_t* p = base + (li * kBlockPts + lj) * kBlockPts + lk;
    constexpr int sx = kBlockPts * kBlockPts, sy = kBlockPts;
    v[0] = p[0]; v[1] = p[1]; v[2] = p[sy]; v[3] = p[sy + 1];
    v[4] = p[sx]; v[5] = p[sx + 1]; v[6] = p[sx + sy]; v[7] = p[sx + sy + 1];
    for (double& e : v) e *= scale_;
    cell = h_;
    const int cell = (li * kBlock + lj) * kBlock + lk;
    if ((exact_[static_cast<size_t>(fb) * 8 + (cell >> 6)] >> (cell & 63)) & 1) {
      const uint8_t* q = &code_[static_cast<size_t>(code_block_[fb]) * kBlockVals] + (p - base);
      cc[0] = q[0]; cc[1] = q[1]; cc[2] = q[sy]; cc[3] = q[sy + 1];
      cc[4] = q[sx]; cc[5] = q[sx + 1]; cc[6] = q[sx + sy]; cc[7] = q[sx + sy + 1];
      codes = cc;
    }
  } else {
    const int c1 = nb_[1] + 1, c2 = nb_[2] + 1;
    const float* p = &coarse_[(static_cast<size_t>(bi) * c1 + bj) * c2 + bk];
    const int sx = c1 * c2, sy = c2;
    v[0] = p[0]; v[1] = p[1]; v[2] = p[sy]; v[3] = p[sy + 1];
    v[4] = p[sx]; v[5] = p[sx + 1]; v[6] = p[sx + sy]; v[7] = p[sx + sy + 1];
    for (int k = 0; k < 3; ++k) f[k] = (cu[k] - (ci[k] & ~7)) / kBlock;
    cell = kBlock * h_;
  }
  // v index bits: x (4), y (2), z (1).
  const double fx = f[0], fy = f[1], fz = f[2];
  const double gx = 1 - fx, gy = 1 - fy, gz = 1 - fz;
  const double y00 = v[0] * gz + v[1] * fz, y01 = v[2] * gz + v[3] * fz;
  const double y10 = v[4] * gz + v[5] * fz, y11 = v[6] * gz + v[7] * fz;
  const double x0 = y00 * gy + y01 * fy, x1 = y10 * gy + y11 * fy;
  double val = x0 * gx + x1 * fx;
  if (g) {
    const double inv = 1.0 / cell;
    g[0] = (x1 - x0) * inv;
    g[1] = ((y01 - y00) * gx + (y11 - y10) * fx) * inv;
    const double z00 = v[1] - v[0], z01 = v[3] - v[2], z10 = v[5] - v[4], z11 = v[7] - v[6];
    g[2] = ((z00 * gy + z01 * fy) * gx + (z10 * gy + z11 * fy) * fx) * inv;
  }
  if (codes && !outside) {
    const double x[3] = {x_in, y_in, z_in};
    return Exact(x, fb, codes, val, g);
  }
  if (outside) {
    const double o = std::sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2]);
    val += o;
    if (g)
      for (int k = 0; k < 3; ++k) g[k] = out[k] / o;
  }
  return val;
}

const void* Sdf::BlockEntry(const double* p) const {
  int b[3];
  for (int k = 0; k < 3; ++k) {
    const double u = (p[k] - origin_[k]) * inv_h_;
    const int c = u <= 0 ? 0 : std::min(static_cast<int>(u), nb_[k] * kBlock - 1);
    b[k] = c >> 3;
  }
  return &block_[(b[0] * nb_[1] + b[1]) * nb_[2] + b[2]];
}

void Sdf::Query(const double* points, int64_t n, double* values, double* gradients) const {
  // Software pipelining: the block index of point i + 16 and the values of point i + 8 are
  // requested ahead, so the memory latency of scattered points overlaps with the arithmetic.
  // Only large batches gain (measured: random 16k points 240 vs 275-360 ns; a 1k batch that
  // stays in cache loses 5-15 ns to the extra address arithmetic).
  const bool prefetch = n >= 4096;
  const int64_t kFar = prefetch ? 16 : n, kNear = prefetch ? 8 : n;
  for (int64_t i = 0; i < n; ++i) {
    if (i + kFar < n) __builtin_prefetch(BlockEntry(points + 3 * (i + kFar)));
    if (i + kNear < n) {
      const int32_t fb = *static_cast<const int32_t*>(BlockEntry(points + 3 * (i + kNear)));
      if (fb >= 0) {
        const double* q = points + 3 * (i + kNear);
        int l[3];
        for (int k = 0; k < 3; ++k) {
          const double u = (q[k] - origin_[k]) * inv_h_;
          l[k] = (u <= 0 ? 0 : std::min(static_cast<int>(u), nb_[k] * kBlock - 1)) & 7;
        }
        const int16_t* cell = &fine_[static_cast<size_t>(fb) * kBlockVals] + (l[0] * kBlockPts + l[1]) * kBlockPts + l[2];
        __builtin_prefetch(cell);
        __builtin_prefetch(cell + kBlockPts * kBlockPts);
      }
    }
    const double* p = points + 3 * i;
    values[i] = Sample(p[0], p[1], p[2], gradients ? gradients + 3 * i : nullptr);
  }
}

double Sdf::Value(const Vector3d& p) const { return Sample(p[0], p[1], p[2], nullptr); }

double Sdf::ValueAndGradient(const Vector3d& p, Vector3d* grad) const {
  double g[3];
  const double v = Sample(p[0], p[1], p[2], g);
  *grad = Vector3d(g[0], g[1], g[2]);
  return v;
}

void Sdf::Save(const std::string& path) const {
  const double meta[8] = {origin_[0], origin_[1], origin_[2], h_, band_, scale_, build_s_, 1.0};
  TensorMap t;
  t["meta"] = TensorView{DType::kF64, {8}, meta};
  t["block"] = TensorView{DType::kI32, {nb_[0], nb_[1], nb_[2]}, block_.data()};
  t["coarse"] = TensorView{DType::kF32, {nb_[0] + 1, nb_[1] + 1, nb_[2] + 1}, coarse_.data()};
  t["fine"] = TensorView{DType::kI16, {num_fine_, kBlockPts, kBlockPts, kBlockPts}, fine_.data()};
  const int64_t ncode = static_cast<int64_t>(code_.size() / kBlockVals);
  t["code"] = TensorView{DType::kU8, {ncode, kBlockPts, kBlockPts, kBlockPts}, code_.data()};
  t["code_block"] = TensorView{DType::kI32, {num_fine_}, code_block_.data()};
  t["list_begin"] = TensorView{DType::kI32, {num_fine_ + 1}, list_begin_.data()};
  t["list"] = TensorView{DType::kI32, {static_cast<int64_t>(list_.size())}, list_.data()};
  const int64_t nf = static_cast<int64_t>(trusted_.size());
  t["triangles"] = TensorView{DType::kF64, {nf, kTriStride}, tri_.data()};
  t["trusted"] = TensorView{DType::kU8, {nf}, trusted_.data()};
  t["exact"] = TensorView{DType::kU64, {num_fine_, 8}, exact_.data()};
  SaveSafetensors(path, t, {{"format", kFormat}, {"name", name_}});
}

std::shared_ptr<const Sdf> Sdf::Load(const std::string& path) {
  auto file = SafetensorsFile::Open(path);
  const auto md = file->metadata();
  IWM_CHECK(md.count("format") && md.at("format") == kFormat, "assets.sdf: ", path,
            " is not an SDF file of format ", kFormat);
  auto sdf = std::shared_ptr<Sdf>(new Sdf());
  Sdf& s = *sdf;
  const double* meta = static_cast<const double*>(file->Get("meta", DType::kF64, {8}).data);
  s.origin_ = Vector3d(meta[0], meta[1], meta[2]);
  s.h_ = meta[3];
  s.inv_h_ = 1.0 / s.h_;
  s.band_ = meta[4];
  s.scale_ = meta[5];
  s.build_s_ = meta[6];
  s.name_ = md.count("name") ? md.at("name") : path;
  IWM_CHECK(s.h_ > 0 && s.scale_ > 0, "assets.sdf: ", path, " has a bad voxel or scale");
  const TensorView& block = file->Get("block");
  IWM_CHECK(block.dtype == DType::kI32 && block.shape.size() == 3, "assets.sdf: ", path, " tensor 'block' malformed");
  for (int k = 0; k < 3; ++k) s.nb_[k] = static_cast<int>(block.shape[k]);
  s.block_.assign(static_cast<const int32_t*>(block.data),
                  static_cast<const int32_t*>(block.data) + NumElements(block.shape));
  const TensorView& coarse = file->Get("coarse", DType::kF32, {s.nb_[0] + 1, s.nb_[1] + 1, s.nb_[2] + 1});
  s.coarse_.assign(static_cast<const float*>(coarse.data),
                   static_cast<const float*>(coarse.data) + NumElements(coarse.shape));
  const TensorView& fine = file->Get("fine");
  IWM_CHECK(fine.dtype == DType::kI16 && fine.shape.size() == 4, "assets.sdf: ", path, " tensor 'fine' malformed");
  s.num_fine_ = static_cast<int>(fine.shape[0]);
  IWM_CHECK(fine.shape[1] == kBlockPts && fine.shape[2] == kBlockPts && fine.shape[3] == kBlockPts,
            "assets.sdf: ", path, " tensor 'fine' has shape ", ShapeString(fine.shape));
  s.fine_.assign(static_cast<const int16_t*>(fine.data),
                 static_cast<const int16_t*>(fine.data) + NumElements(fine.shape));
  for (int32_t b : s.block_)
    IWM_CHECK(b >= -1 && b < s.num_fine_, "assets.sdf: ", path, " has a block index out of range (", b, ")");
  const TensorView& code = file->Get("code");
  IWM_CHECK(code.dtype == DType::kU8 && code.shape.size() == 4 && code.shape[1] == kBlockPts, "assets.sdf: ", path,
            " tensor 'code' malformed");
  s.code_.assign(static_cast<const uint8_t*>(code.data), static_cast<const uint8_t*>(code.data) + NumElements(code.shape));
  const TensorView& cb = file->Get("code_block", DType::kI32, {s.num_fine_});
  s.code_block_.assign(static_cast<const int32_t*>(cb.data), static_cast<const int32_t*>(cb.data) + s.num_fine_);
  for (int32_t c : s.code_block_)
    IWM_CHECK(c >= -1 && c < code.shape[0], "assets.sdf: ", path, " code block index out of range (", c, ")");
  const TensorView& ex0 = file->Get("exact", DType::kU64, {s.num_fine_, 8});
  for (int i = 0; i < s.num_fine_; ++i) {
    bool any = false;
    for (int w = 0; w < 8; ++w) any |= static_cast<const uint64_t*>(ex0.data)[8 * i + w] != 0;
    IWM_CHECK(!any || s.code_block_[i] >= 0, "assets.sdf: ", path, " block ", i, " has exact cells but no codes");
  }
  const TensorView& lb = file->Get("list_begin", DType::kI32, {s.num_fine_ + 1});
  s.list_begin_.assign(static_cast<const int32_t*>(lb.data), static_cast<const int32_t*>(lb.data) + s.num_fine_ + 1);
  const TensorView& list = file->Get("list");
  IWM_CHECK(list.dtype == DType::kI32 && list.shape.size() == 1, "assets.sdf: ", path, " tensor 'list' malformed");
  s.list_.assign(static_cast<const int32_t*>(list.data), static_cast<const int32_t*>(list.data) + list.shape[0]);
  const TensorView& tri = file->Get("triangles");
  IWM_CHECK(tri.dtype == DType::kF64 && tri.shape.size() == 2 && tri.shape[1] == kTriStride, "assets.sdf: ", path,
            " tensor 'triangles' malformed");
  s.tri_.assign(static_cast<const double*>(tri.data), static_cast<const double*>(tri.data) + NumElements(tri.shape));
  const TensorView& tr = file->Get("trusted", DType::kU8, {tri.shape[0]});
  s.trusted_.assign(static_cast<const uint8_t*>(tr.data), static_cast<const uint8_t*>(tr.data) + tri.shape[0]);
  const TensorView& ex = file->Get("exact", DType::kU64, {s.num_fine_, 8});
  s.exact_.assign(static_cast<const uint64_t*>(ex.data), static_cast<const uint64_t*>(ex.data) + 8 * s.num_fine_);
  for (int i = 0; i < s.num_fine_; ++i)
    IWM_CHECK(s.list_begin_[i] >= 0 && s.list_begin_[i] <= s.list_begin_[i + 1] &&
                  s.list_begin_[i + 1] <= static_cast<int32_t>(s.list_.size()),
              "assets.sdf: ", path, " has a malformed triangle list");
  for (int32_t f : s.list_)
    IWM_CHECK(f >= 0 && f < tri.shape[0], "assets.sdf: ", path, " names triangle ", f, " out of range");
  return sdf;
}

std::shared_ptr<const Sdf> Sdf::BuildCached(const TriMesh& mesh, const SdfOptions& options,
                                            const std::string& cache_dir, bool* loaded) {
  if (loaded) *loaded = false;
  if (cache_dir.empty()) return Build(mesh, options);
  const std::string path = cache_dir + "/sdf_" + CacheKey(mesh, options) + ".safetensors";
  if (FileExists(path)) {
    try {
      auto s = Load(path);
      if (loaded) *loaded = true;
      return s;
    } catch (const Error& e) {
      LogWarn("assets.sdf: ignoring unreadable cache file (", e.what(), "), rebuilding");
    }
  }
  auto s = Build(mesh, options);
  MakeDirs(cache_dir);
  s->Save(path);
  return s;
}

}  // namespace iwm::assets
