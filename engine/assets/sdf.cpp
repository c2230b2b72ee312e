// Sdf::Build: the field's construction as named steps (sdf_build.h). PrepareMesh, then per
// voxel candidate LayOut (the lattice over the box), CoarseLattice (exact signed distances at
// block corners), FineBlocks (blocks that can hold a point within the band) and the memory
// estimates that grow the voxel; BuildFineBlock per fine block (sdf_build_block.cpp); then
// MergeLists (the blocks' lists into the field's flat arrays) and StoreTriangles.
#include "assets/sdf.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>

#include "assets/mesh_props.h"
#include "assets/mesh_query.h"
#include "assets/sdf_build.h"
#include "core/error.h"
#include "core/log.h"
#include "core/thread_pool.h"

namespace iwm::assets {
namespace sdf_build {

using Eigen::Vector3d;

double Lattice::half_diag() const { return 0.5 * std::sqrt(3.0) * block_size(); }

PreparedMesh PrepareMesh(const TriMesh& mesh) {
  PreparedMesh pm;
  pm.mesh = &mesh;
  pm.query = std::make_shared<const MeshQuery>(mesh);
  const int nf = mesh.num_faces();
  pm.a.resize(nf);
  pm.b.resize(nf);
  pm.c.resize(nf);
  for (int f = 0; f < nf; ++f) {
    pm.a[f] = mesh.vertices.row(mesh.faces(f, 0)).transpose();
    pm.b[f] = mesh.vertices.row(mesh.faces(f, 1)).transpose();
    pm.c[f] = mesh.vertices.row(mesh.faces(f, 2)).transpose();
  }
  return pm;
}

namespace {

void For(int threads, size_t n, const std::function<void(size_t)>& fn) {
  if (threads == 1 || n < 2) {
    for (size_t i = 0; i < n; ++i) fn(i);
  } else {
    GlobalPool().ParallelFor(n, [&](size_t i, int) { fn(i); });
  }
}

// The lattice of voxel h over the box lo + ext, centred on it.
Lattice LayOut(const Vector3d& lo, const Vector3d& ext, double h, const std::string& name) {
  Lattice lat;
  lat.h = h;
  const double bs = lat.block_size();
  for (int k = 0; k < 3; ++k) lat.nb[k] = std::max(1, static_cast<int>(std::ceil(ext[k] / bs)));
  const double cells = double(lat.nb[0]) * lat.nb[1] * lat.nb[2] * Sdf::kBlockVals;
  IWM_CHECK(cells < 4e9, "assets.sdf: lattice too large for '", name, "' (voxel ", h, " m)");
  for (int k = 0; k < 3; ++k) lat.origin[k] = lo[k] - 0.5 * (lat.nb[k] * bs - ext[k]);
  return lat;
}

// Exact signed distances at the block corners ((nb+1)^3, k fastest), each search bounded by
// the previous point's distance plus the step.
std::vector<double> CoarseLattice(const PreparedMesh& pm, const Lattice& lat, int threads) {
  const int c1 = lat.nb[1] + 1, c2 = lat.nb[2] + 1;
  const double bs = lat.block_size();
  std::vector<double> d(static_cast<size_t>(lat.nb[0] + 1) * c1 * c2, 0.0);
  For(threads, static_cast<size_t>(lat.nb[0] + 1) * c1, [&](size_t ij) {
    const int i = static_cast<int>(ij / c1), j = static_cast<int>(ij % c1);
    double prev = -1;
    Vector3d prev_p;
    for (int k = 0; k < c2; ++k) {
      const Vector3d p = lat.origin + bs * Vector3d(i, j, k);
      const double hint = prev >= 0 ? prev + (p - prev_p).norm() : -1;
      const double v = pm.query->SignedDistance(p, hint);
      d[ij * c2 + k] = v;
      prev = std::abs(v);
      prev_p = p;
    }
  });
  return d;
}

// The blocks that may hold a point with |d| <= band, in block order. The field is
// 1-Lipschitz, so |d| >= |d(centre)| - half_diag inside a block; only distances are needed
// (no sign).
std::vector<int> FineBlocks(const PreparedMesh& pm, const Lattice& lat,
                            const std::vector<double>& coarse_d, double band, int threads) {
  const int c1 = lat.nb[1] + 1, c2 = lat.nb[2] + 1;
  const double bs = lat.block_size(), half_diag = lat.half_diag();
  std::vector<unsigned char> flag(lat.num_blocks(), 0);
  For(threads, static_cast<size_t>(lat.nb[0]) * lat.nb[1], [&](size_t ij) {
    const int i = static_cast<int>(ij / lat.nb[1]), j = static_cast<int>(ij % lat.nb[1]);
    for (int k = 0; k < lat.nb[2]; ++k) {
      double m = 1e300;
      for (int c = 0; c < 8; ++c) {
        const int ii = i + (c >> 2), jj = j + ((c >> 1) & 1), kk = k + (c & 1);
        m = std::min(m, std::abs(coarse_d[(static_cast<size_t>(ii) * c1 + jj) * c2 + kk]));
      }
      if (m - 2 * half_diag > band) continue;  // no corner is near: the centre cannot be
      const Vector3d centre = lat.origin + bs * Vector3d(i + 0.5, j + 0.5, k + 0.5);
      const double bound = m + half_diag;
      MeshQuery::Closest cl = pm.query->ClosestPoint(centre, bound * bound * (1 + 1e-9) + 1e-30);
      if (cl.face < 0) cl = pm.query->ClosestPoint(centre);
      flag[(static_cast<size_t>(i) * lat.nb[1] + j) * lat.nb[2] + k] =
          std::sqrt(cl.dist2) - half_diag <= band;
    }
  });
  std::vector<int> fine;
  for (size_t b = 0; b < flag.size(); ++b)
    if (flag[b]) fine.push_back(static_cast<int>(b));
  return fine;
}

}  // namespace
}  // namespace sdf_build

using sdf_build::BlockLists;
using sdf_build::Lattice;

double SdfOptions::ResolvedVoxel(double longest_side_m) const {
  if (voxel_m > 0) return voxel_m;
  const double want = gap_m > 0 ? gap_m / 2.0 : longest_side_m / 256.0;
  return std::clamp(want, min_voxel_m, max_voxel_m);
}

namespace {

using Eigen::Vector3d;

// The fine blocks' lists as the field's flat arrays (the blocks' lists are freed on the way).
void MergeLists(std::vector<BlockLists>* lists, std::vector<int32_t>* list,
                std::vector<int32_t>* list_begin, std::vector<int32_t>* xbase,
                std::vector<uint32_t>* xoff, std::vector<uint16_t>* xidx,
                std::vector<int32_t>* wcell, std::vector<uint8_t>* wref, std::vector<float>* wval) {
  const size_t nfine = lists->size();
  list_begin->assign(1, 0);
  xbase->assign(nfine, 0);
  xoff->assign(1, 0);
  list->clear();
  xidx->clear();
  wcell->clear();
  wref->clear();
  wval->clear();
  for (size_t fi = 0; fi < nfine; ++fi) {
    BlockLists& l = (*lists)[fi];
    (*xbase)[fi] = static_cast<int32_t>(xoff->size() - 1);
    list->insert(list->end(), l.table.begin(), l.table.end());
    list_begin->push_back(static_cast<int32_t>(list->size()));
    for (size_t j = 0; j < l.wcell.size(); ++j) {
      wcell->push_back((*xbase)[fi] + l.wcell[j]);
      wref->push_back(l.wref[j]);
      wval->push_back(l.wval[j]);
    }
    for (uint32_t n : l.cell_len) xoff->push_back(xoff->back() + n);
    xidx->insert(xidx->end(), l.idx.begin(), l.idx.end());
    l = BlockLists{};
  }
}

// Per face: its corners and 7 pseudo-normals (face, 3 edges, 3 vertices), stride 30; its
// suspect bits.
void StoreTriangles(const sdf_build::PreparedMesh& pm, int stride, std::vector<double>* tri,
                    std::vector<uint8_t>* trusted) {
  const TriMesh& mesh = *pm.mesh;
  tri->resize(static_cast<size_t>(mesh.num_faces()) * stride);
  trusted->resize(mesh.num_faces());
  for (int f = 0; f < mesh.num_faces(); ++f) {
    double* t = &(*tri)[static_cast<size_t>(stride) * f];
    for (int c = 0; c < 3; ++c)
      for (int k = 0; k < 3; ++k) t[3 * c + k] = mesh.vertices(mesh.faces(f, c), k);
    for (int feature = 0; feature < 7; ++feature) {
      const Vector3d n = pm.query->FeatureNormal(f, feature);
      for (int k = 0; k < 3; ++k) t[9 + 3 * feature + k] = n[k];
    }
    (*trusted)[f] = pm.query->SuspectBits(f);
  }
}

bool Trace() { return std::getenv("IWM_SDF_TRACE") != nullptr; }

}  // namespace

std::shared_ptr<const Sdf> Sdf::Build(const TriMesh& mesh, const SdfOptions& opt) {
  IWM_CHECK(mesh.num_faces() > 0, "assets.sdf: mesh '", mesh.name, "' is empty");
  IWM_CHECK(opt.band_m > 0 && opt.margin_m >= 0 && opt.min_voxel_m > 0 &&
                opt.max_voxel_m >= opt.min_voxel_m,
            "assets.sdf: bad options for '", mesh.name, "' (", opt.Key(), ")");
  const double t0 = ClockSeconds();
  auto sdf = std::shared_ptr<Sdf>(new Sdf());
  Sdf& s = *sdf;
  s.name_ = mesh.name;
  const sdf_build::PreparedMesh pm = sdf_build::PrepareMesh(mesh);
  const MeshQuery& query = *pm.query;
  const Aabb box = BoundingBox(mesh);
  double h = opt.ResolvedVoxel(box.size().maxCoeff());
  IWM_CHECK(std::isfinite(h) && h > 0, "assets.sdf: voxel must be > 0 (got ", h, ")");
  const Vector3d lo = box.lo - Vector3d::Constant(opt.margin_m);
  const Vector3d ext = box.size() + Vector3d::Constant(2 * opt.margin_m);
  const int threads = opt.threads;
  Lattice lat;
  std::vector<int> fine_list;
  std::vector<BlockLists> lists;
  // Choose the voxel, then build. The voxel grows when the field would not fit in
  // max_memory_mb: first (at most 4 times) by a rough estimate from the fine-block count, then
  // (at most 3 times) by the exact-cell lists measured on a sample of 1 in `stride` blocks,
  // whose results are kept when the voxel stands.
  for (int pass = 0;; ++pass) {
    for (int attempt = 0;; ++attempt) {
      lat = sdf_build::LayOut(lo, ext, h, mesh.name);
      const std::vector<double> coarse_d = sdf_build::CoarseLattice(pm, lat, threads);
      s.coarse_.assign(coarse_d.size(), 0.f);
      for (size_t i = 0; i < coarse_d.size(); ++i) s.coarse_[i] = static_cast<float>(coarse_d[i]);
      fine_list = sdf_build::FineBlocks(pm, lat, coarse_d, opt.band_m, threads);
      // Per fine block: values, exact-cell bits, bases, and exact-cell lists (measured on the
      // AutoMate sockets: 300-600 bytes per block; 800 allowed).
      const double estimate_mb =
          (fine_list.size() * (kBlockVals * 2.0 + 64.0 + 12.0 + 800.0) + lat.num_blocks() * 4.0 +
           s.coarse_.size() * 4.0 + mesh.num_faces() * (kTriStride * 8.0 + 1)) /
          1e6;
      if (opt.max_memory_mb <= 0 || estimate_mb <= opt.max_memory_mb || attempt == 4) break;
      h *= std::pow(estimate_mb / opt.max_memory_mb, 0.4) * 1.02;
    }
    s.origin_ = lat.origin;
    for (int k = 0; k < 3; ++k) s.nb_[k] = lat.nb[k];
    s.h_ = h;
    s.inv_h_ = 1.0 / h;
    s.band_ = opt.band_m;
    s.block_.assign(lat.num_blocks(), -1);
    for (size_t i = 0; i < fine_list.size(); ++i) s.block_[fine_list[i]] = static_cast<int32_t>(i);
    s.num_fine_ = static_cast<int>(fine_list.size());
    s.scale_ = (opt.band_m + 3 * lat.half_diag()) / 32000.0;
    s.fine_.assign(static_cast<size_t>(s.num_fine_) * kBlockVals, 0);
    s.exact_.assign(static_cast<size_t>(s.num_fine_) * 8, 0);
    lists.assign(fine_list.size(), BlockLists{});
    if (Trace())
      std::fprintf(stderr, "sdf trace: lattice %.2f s, voxel %.4g, %zu fine blocks\n",
                   ClockSeconds() - t0, h, fine_list.size());
    const size_t nfine = fine_list.size();
    const size_t stride = std::max<size_t>(1, nfine / 256);
    std::vector<unsigned char> done(nfine, 0);
    auto process = [&](size_t fi) {
      sdf_build::BuildFineBlock(pm, lat, fine_list[fi], s.scale_, opt.band_m,
                                {&s.fine_[fi * kBlockVals], &s.exact_[fi * 8], &lists[fi]});
    };
    if (opt.max_memory_mb > 0 && pass < 3) {
      const size_t ns = (nfine + stride - 1) / stride;
      sdf_build::For(threads, ns, [&](size_t i) { process(i * stride); });
      double bytes = 0;
      for (size_t i = 0; i < ns; ++i) {
        bytes += lists[i * stride].Bytes();
        done[i * stride] = 1;
      }
      const double est = (nfine * (kBlockVals * 2.0 + 64 + 8 + bytes / std::max<size_t>(ns, 1)) +
                          s.block_.size() * 4.0 + s.coarse_.size() * 4.0 +
                          mesh.num_faces() * (kTriStride * 8.0 + 1) +
                          (query.balanced() ? 0.0 : static_cast<double>(query.MemoryBytes()))) /
                         1e6;
      if (Trace())
        std::fprintf(stderr, "sdf trace: pass %d voxel %.4g sample %zu blocks: estimate %.1f MB\n",
                     pass, h, ns, est);
      if (est > opt.max_memory_mb * 0.99) {
        // Measured: memory goes as about h^-1.6 (fine blocks as h^-2, exact cells per block grow).
        h *= std::pow(est / (0.99 * opt.max_memory_mb), 0.65) * 1.01;
        continue;
      }
    }
    sdf_build::For(threads, nfine, [&](size_t fi) {
      if (!done[fi]) process(fi);
    });
    break;
  }
  MergeLists(&lists, &s.list_, &s.list_begin_, &s.xbase_, &s.xoff_, &s.xidx_, &s.wcell_, &s.wref_,
             &s.wval_);
  StoreTriangles(pm, kTriStride, &s.tri_, &s.trusted_);
  if (!query.balanced()) s.open_winding_ = pm.query;
  s.build_s_ = ClockSeconds() - t0;
  if (Trace())
    std::fprintf(stderr, "sdf trace: built in %.2f s, %.1f MB\n", s.build_s_,
                 s.MemoryBytes() / 1e6);
  // The estimate above can undershoot (exact-cell lists vary): rebuild coarser if over the cap.
  const double cap = opt.max_memory_mb * 1e6;
  if (opt.max_memory_mb > 0 && static_cast<double>(s.MemoryBytes()) > cap &&
      h < 4 * opt.max_voxel_m) {
    SdfOptions coarser = opt;
    coarser.voxel_m = h * std::pow(s.MemoryBytes() / cap, 0.5) * 1.02;
    auto again = std::const_pointer_cast<Sdf>(Build(mesh, coarser));
    again->build_s_ += s.build_s_;
    return again;
  }
  return sdf;
}

}  // namespace iwm::assets
