// Sdf's file side: the options key, the cache key (a hash of the mesh and the options), the
// safetensors format (iwm-sdf-9, every index checked on load) and BuildCached. The build is
// in sdf.cpp and sdf_build_block.cpp, the queries in sdf_query.cpp and sdf_query_batch.cpp.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <map>
#include <type_traits>

#include "assets/mesh_props.h"
#include "assets/mesh_query.h"
#include "assets/sdf.h"
#include "core/atomic_file.h"
#include "core/error.h"
#include "core/log.h"
#include "core/safetensors.h"
#include "core/thread_pool.h"

namespace iwm::assets {
namespace {

using Eigen::Vector3d;
constexpr const char* kFormat = "iwm-sdf-9";

uint64_t Fnv(uint64_t h, const void* data, size_t n) {
  const auto* p = static_cast<const unsigned char*>(data);
  for (size_t i = 0; i < n; ++i) {
    h ^= p[i];
    h *= 1099511628211ull;
  }
  return h;
}

}  // namespace

std::string SdfOptions::Key() const {
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "%s voxel=%.9g gap=%.9g band=%.9g margin=%.9g min=%.9g max=%.9g mem=%.9g", kFormat,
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

void Sdf::Save(const std::string& path) const {
  const double meta[8] = {origin_[0], origin_[1], origin_[2], h_, band_, scale_, build_s_, 1.0};
  TensorMap t;
  t["meta"] = TensorView{DType::kF64, {8}, meta};
  t["block"] = TensorView{DType::kI32, {nb_[0], nb_[1], nb_[2]}, block_.data()};
  t["coarse"] = TensorView{DType::kF32, {nb_[0] + 1, nb_[1] + 1, nb_[2] + 1}, coarse_.data()};
  t["fine"] = TensorView{DType::kI16, {num_fine_, kBlockPts, kBlockPts, kBlockPts}, fine_.data()};
  t["xbase"] = TensorView{DType::kI32, {num_fine_}, xbase_.data()};
  t["xoff"] = TensorView{DType::kU32, {static_cast<int64_t>(xoff_.size())}, xoff_.data()};
  t["xidx"] = TensorView{DType::kU16, {static_cast<int64_t>(xidx_.size())}, xidx_.data()};
  t["list_begin"] = TensorView{DType::kI32, {num_fine_ + 1}, list_begin_.data()};
  t["list"] = TensorView{DType::kI32, {static_cast<int64_t>(list_.size())}, list_.data()};
  const int64_t nf = static_cast<int64_t>(trusted_.size());
  t["triangles"] = TensorView{DType::kF64, {nf, kTriStride}, tri_.data()};
  t["suspect"] = TensorView{DType::kU8, {nf}, trusted_.data()};
  t["exact"] = TensorView{DType::kU64, {num_fine_, 8}, exact_.data()};
  const int64_t nw = static_cast<int64_t>(wcell_.size());
  t["wcell"] = TensorView{DType::kI32, {nw}, wcell_.data()};
  t["wref"] = TensorView{DType::kU8, {nw}, wref_.data()};
  t["wval"] = TensorView{DType::kF32, {nw}, wval_.data()};
  const uint8_t open = open_winding_ ? 1 : 0;
  t["open"] = TensorView{DType::kU8, {1}, &open};
  SaveSafetensors(path, t, {{"format", kFormat}, {"name", name_}});
}

std::shared_ptr<const Sdf> Sdf::Load(const std::string& path) {
  auto file = SafetensorsFile::Open(path);
  const auto md = file->metadata();
  IWM_CHECK(md.count("format") && md.at("format") == kFormat, "assets.sdf: ", path,
            " is not an SDF file of format ", kFormat, " (got ",
            md.count("format") ? md.at("format") : std::string("none"), ")");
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
  IWM_CHECK(std::isfinite(s.h_) && s.h_ > 0 && std::isfinite(s.scale_) && s.scale_ > 0 &&
                s.origin_.allFinite(),
            "assets.sdf: ", path, " has a bad voxel, scale or origin");
  auto copy = [&](const char* name, DType dt, auto* vec,
                  std::vector<int64_t> shape = {}) -> const TensorView& {
    const TensorView& t = shape.empty() ? file->Get(name) : file->Get(name, dt, shape);
    IWM_CHECK(t.dtype == dt, "assets.sdf: ", path, " tensor '", name, "' has dtype ",
              DTypeName(t.dtype), " (expected ", DTypeName(dt), ")");
    using T = typename std::remove_pointer_t<decltype(vec)>::value_type;
    vec->assign(static_cast<const T*>(t.data),
                static_cast<const T*>(t.data) + NumElements(t.shape));
    return t;
  };
  const TensorView& block = copy("block", DType::kI32, &s.block_);
  IWM_CHECK(block.shape.size() == 3, "assets.sdf: ", path, " tensor 'block' has shape ",
            ShapeString(block.shape));
  for (int k = 0; k < 3; ++k) s.nb_[k] = static_cast<int>(block.shape[k]);
  copy("coarse", DType::kF32, &s.coarse_, {s.nb_[0] + 1, s.nb_[1] + 1, s.nb_[2] + 1});
  for (float v : s.coarse_)
    IWM_CHECK(std::isfinite(v), "assets.sdf: ", path, " has a non-finite coarse value");
  const TensorView& fine = copy("fine", DType::kI16, &s.fine_);
  IWM_CHECK(fine.shape.size() == 4 && fine.shape[1] == kBlockPts && fine.shape[2] == kBlockPts &&
                fine.shape[3] == kBlockPts,
            "assets.sdf: ", path, " tensor 'fine' has shape ", ShapeString(fine.shape));
  s.num_fine_ = static_cast<int>(fine.shape[0]);
  for (int32_t b : s.block_)
    IWM_CHECK(b >= -1 && b < s.num_fine_, "assets.sdf: ", path, " has a block index out of range (",
              b, ")");
  copy("exact", DType::kU64, &s.exact_, {s.num_fine_, 8});
  copy("xbase", DType::kI32, &s.xbase_, {s.num_fine_});
  const TensorView& xoff = copy("xoff", DType::kU32, &s.xoff_);
  IWM_CHECK(xoff.shape.size() == 1 && !s.xoff_.empty() && s.xoff_[0] == 0, "assets.sdf: ", path,
            " tensor 'xoff' malformed");
  const TensorView& xidx = copy("xidx", DType::kU16, &s.xidx_);
  IWM_CHECK(xidx.shape.size() == 1, "assets.sdf: ", path, " tensor 'xidx' malformed");
  copy("list_begin", DType::kI32, &s.list_begin_, {s.num_fine_ + 1});
  const TensorView& list = copy("list", DType::kI32, &s.list_);
  IWM_CHECK(list.shape.size() == 1, "assets.sdf: ", path, " tensor 'list' malformed");
  const TensorView& tri = copy("triangles", DType::kF64, &s.tri_);
  IWM_CHECK(tri.shape.size() == 2 && tri.shape[1] == kTriStride, "assets.sdf: ", path,
            " tensor 'triangles' has shape ", ShapeString(tri.shape));
  copy("suspect", DType::kU8, &s.trusted_, {tri.shape[0]});
  // Cross-checks: every index the query follows stays in range.
  for (size_t i = 1; i < s.xoff_.size(); ++i)
    IWM_CHECK(s.xoff_[i] >= s.xoff_[i - 1] && s.xoff_[i] <= s.xidx_.size(), "assets.sdf: ", path,
              " has a malformed exact-cell list");
  IWM_CHECK(s.list_begin_[0] == 0, "assets.sdf: ", path, " has a malformed face table");
  int64_t rank = 0;
  for (int i = 0; i < s.num_fine_; ++i) {
    IWM_CHECK(s.list_begin_[i] <= s.list_begin_[i + 1] &&
                  s.list_begin_[i + 1] <= static_cast<int32_t>(s.list_.size()),
              "assets.sdf: ", path, " has a malformed face table");
    IWM_CHECK(s.xbase_[i] == rank, "assets.sdf: ", path, " block ", i,
              " has a bad exact-cell base");
    int count = 0;
    for (int w = 0; w < 8; ++w)
      count += __builtin_popcountll(s.exact_[8 * static_cast<size_t>(i) + w]);
    IWM_CHECK(rank + count < static_cast<int64_t>(s.xoff_.size()), "assets.sdf: ", path,
              " has more exact cells than lists");
    const int table = s.list_begin_[i + 1] - s.list_begin_[i];
    for (uint32_t j = s.xoff_[rank]; j < s.xoff_[rank + count]; ++j)
      IWM_CHECK(s.xidx_[j] < table, "assets.sdf: ", path, " block ", i,
                " names a face outside its table");
    rank += count;
  }
  IWM_CHECK(rank + 1 == static_cast<int64_t>(s.xoff_.size()), "assets.sdf: ", path, " has ",
            s.xoff_.size() - 1, " exact-cell lists for ", rank, " exact cells");
  const TensorView& wcell = copy("wcell", DType::kI32, &s.wcell_);
  IWM_CHECK(wcell.shape.size() == 1, "assets.sdf: ", path, " tensor 'wcell' malformed");
  copy("wref", DType::kU8, &s.wref_, {wcell.shape[0]});
  copy("wval", DType::kF32, &s.wval_, {wcell.shape[0]});
  for (size_t j = 0; j < s.wcell_.size(); ++j)
    IWM_CHECK(s.wcell_[j] >= 0 && s.wcell_[j] < rank && (j == 0 || s.wcell_[j] > s.wcell_[j - 1]) &&
                  s.wref_[j] < 9 && std::isfinite(s.wval_[j]),
              "assets.sdf: ", path, " has a malformed winding-cell table (entry ", j, ")");
  for (int32_t f : s.list_)
    IWM_CHECK(f >= 0 && f < tri.shape[0], "assets.sdf: ", path, " names triangle ", f,
              " out of range");
  for (double v : s.tri_)
    IWM_CHECK(std::isfinite(v), "assets.sdf: ", path, " has a non-finite triangle");
  const uint8_t open = *static_cast<const uint8_t*>(file->Get("open", DType::kU8, {1}).data);
  IWM_CHECK(open <= 1, "assets.sdf: ", path, " tensor 'open' must be 0 or 1 (got ", int(open), ")");
  if (open) {
    // The winding-number BVH of a mesh with open boundaries, rebuilt from the stored triangles
    // (same triangles in the same order: the same hierarchy and the same values). Corners at
    // the same position become one vertex again, so the query sees the built mesh's edges
    // (unwelded, every edge would be a boundary edge: 00471 loaded 28.5 MB, built 25.4 MB).
    TriMesh m;
    m.name = s.name_;
    const int64_t nf = tri.shape[0];
    std::map<std::array<double, 3>, int> index;
    std::vector<std::array<double, 3>> verts;
    m.faces.resize(nf, 3);
    for (int64_t f = 0; f < nf; ++f)
      for (int c = 0; c < 3; ++c) {
        const double* x = &s.tri_[kTriStride * f + 3 * c];
        const auto [it, added] =
            index.try_emplace({x[0], x[1], x[2]}, static_cast<int>(verts.size()));
        if (added) verts.push_back(it->first);
        m.faces(f, c) = it->second;
      }
    m.vertices.resize(static_cast<Eigen::Index>(verts.size()), 3);
    for (size_t v = 0; v < verts.size(); ++v)
      for (int k = 0; k < 3; ++k) m.vertices(static_cast<Eigen::Index>(v), k) = verts[v][k];
    s.open_winding_ = std::make_shared<const MeshQuery>(m);
  }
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
