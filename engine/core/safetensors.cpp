#include "core/safetensors.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <nlohmann/json.hpp>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/json.h"

namespace iwm {

namespace {
struct DTypeInfo {
  DType d;
  const char* name;
  size_t size;
};
constexpr DTypeInfo kDTypes[] = {
    {DType::kBool, "BOOL", 1}, {DType::kU8, "U8", 1},   {DType::kI8, "I8", 1},
    {DType::kI16, "I16", 2},   {DType::kU16, "U16", 2}, {DType::kF16, "F16", 2},
    {DType::kBF16, "BF16", 2}, {DType::kI32, "I32", 4}, {DType::kU32, "U32", 4},
    {DType::kF32, "F32", 4},   {DType::kF64, "F64", 8}, {DType::kI64, "I64", 8},
    {DType::kU64, "U64", 8},
};
constexpr uint64_t kMaxHeader = 100u << 20;  // the reference library's limit: 100 MB
}  // namespace

size_t DTypeSize(DType d) { return kDTypes[static_cast<int>(d)].size; }
const char* DTypeName(DType d) { return kDTypes[static_cast<int>(d)].name; }

DType DTypeFromName(const std::string& name, const std::string& context) {
  for (const auto& i : kDTypes)
    if (name == i.name) return i.d;
  Fail(context, ": unknown dtype (got '", name,
       "', expected one of BOOL U8 I8 I16 U16 F16 BF16 I32 U32 F32 F64 I64 U64)");
}

int64_t NumElements(const std::vector<int64_t>& shape) {
  for (int64_t s : shape)
    if (s == 0) return 0;  // [2^40, 2^40, 0] is empty; multiplying in order would overflow
  int64_t n = 1;
  for (int64_t s : shape) n *= s;
  return n;
}

uint64_t CheckedByteCount(DType d, const std::vector<int64_t>& shape, const std::string& ctx) {
  bool zero = false;
  for (int64_t s : shape) {
    IWM_CHECK(s >= 0, ctx, ": shape ", ShapeString(shape),
              " has a negative dimension (expected "
              "sizes >= 0)");
    zero = zero || s == 0;
  }
  if (zero) return 0;  // a zero dimension makes any product of the others empty
  unsigned __int128 bytes = DTypeSize(d);
  for (int64_t s : shape) {
    bytes *= static_cast<uint64_t>(s);
    IWM_CHECK(bytes <= kMaxTensorBytes, ctx, ": shape ", ShapeString(shape),
              " has too many elements (its ", DTypeName(d),
              " data would pass 2^62 bytes; "
              "the element count overflows)");
  }
  return static_cast<uint64_t>(bytes);
}

std::string ShapeString(const std::vector<int64_t>& shape) {
  std::string s = "[";
  for (size_t i = 0; i < shape.size(); ++i) {
    if (i) s.push_back(',');
    s.append(std::to_string(shape[i]));
  }
  s.push_back(']');
  return s;
}

namespace {

// Header JSON + order of tensors in the data section.
std::pair<std::string, std::vector<const std::pair<const std::string, TensorView>*>> BuildHeader(
    const TensorMap& tensors, const Metadata& metadata) {
  std::vector<const std::pair<const std::string, TensorView>*> order;
  for (const auto& kv : tensors) {
    IWM_CHECK(!kv.first.empty(), "save_tensors: empty tensor name");
    IWM_CHECK(kv.first != "__metadata__", "save_tensors: '__metadata__' is reserved");
    CheckedByteCount(kv.second.dtype, kv.second.shape, "save_tensors: tensor '" + kv.first + "'");
    IWM_CHECK(kv.second.data != nullptr || kv.second.nbytes() == 0, "save_tensors: tensor '",
              kv.first, "' has no data");
    order.push_back(&kv);
  }
  std::stable_sort(order.begin(), order.end(), [](auto* a, auto* b) {
    const size_t sa = DTypeSize(a->second.dtype), sb = DTypeSize(b->second.dtype);
    if (sa != sb) return sa > sb;
    return a->first < b->first;
  });
  // nlohmann::ordered_json keeps insertion order: metadata first, then data order.
  nlohmann::ordered_json h = nlohmann::ordered_json::object();
  if (!metadata.empty()) {
    nlohmann::ordered_json m = nlohmann::ordered_json::object();
    for (const auto& kv : metadata) m[kv.first] = kv.second;
    h["__metadata__"] = m;
  }
  uint64_t offset = 0;
  for (auto* kv : order) {
    const uint64_t n = kv->second.nbytes();
    h[kv->first] = {{"dtype", DTypeName(kv->second.dtype)},
                    {"shape", kv->second.shape},
                    {"data_offsets", {offset, offset + n}}};
    offset += n;
  }
  std::string text = h.dump();
  while ((8 + text.size()) % 8 != 0) text.push_back(' ');
  return {text, order};
}

void AppendU64(std::string& out, uint64_t v) {
  for (int i = 0; i < 8; ++i) out.push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
}

}  // namespace

std::string EncodeSafetensors(const TensorMap& tensors, const Metadata& metadata) {
  auto [header, order] = BuildHeader(tensors, metadata);
  std::string out;
  AppendU64(out, header.size());
  out += header;
  for (auto* kv : order) out.append(static_cast<const char*>(kv->second.data), kv->second.nbytes());
  return out;
}

void SaveSafetensors(const std::string& path, const TensorMap& tensors, const Metadata& metadata) {
  auto [header, order] = BuildHeader(tensors, metadata);
  WriteFileAtomicWith(path, [&](const auto& append) {
    std::string len;
    AppendU64(len, header.size());
    append(len.data(), len.size());
    append(header.data(), header.size());
    for (auto* kv : order) append(kv->second.data, kv->second.nbytes());
  });
}

std::shared_ptr<SafetensorsFile> SafetensorsFile::Open(const std::string& path) {
  std::shared_ptr<SafetensorsFile> f(new SafetensorsFile());
  f->path_ = path;
  int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  IWM_CHECK(fd >= 0, "load_tensors: cannot open '", path, "' (", std::strerror(errno), ")");
  struct stat st;
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    Fail("load_tensors: '", path, "' is not a regular file");
  }
  f->map_size_ = static_cast<size_t>(st.st_size);
  if (f->map_size_ > 0) {
    void* p = ::mmap(nullptr, f->map_size_, PROT_READ, MAP_PRIVATE, fd, 0);
    ::close(fd);
    IWM_CHECK(p != MAP_FAILED, "load_tensors: cannot map '", path, "' (", std::strerror(errno),
              ")");
    f->map_ = p;
  } else {
    ::close(fd);
  }
  f->Parse(static_cast<const uint8_t*>(f->map_), f->map_size_);
  return f;
}

std::shared_ptr<SafetensorsFile> SafetensorsFile::FromBytes(std::string bytes,
                                                            const std::string& name) {
  std::shared_ptr<SafetensorsFile> f(new SafetensorsFile());
  f->path_ = name;
  f->owned_ = std::move(bytes);
  f->Parse(reinterpret_cast<const uint8_t*>(f->owned_.data()), f->owned_.size());
  return f;
}

SafetensorsFile::~SafetensorsFile() {
  if (map_) ::munmap(map_, map_size_);
}

void SafetensorsFile::Parse(const uint8_t* base, size_t size) {
  const std::string ctx = "load_tensors: '" + path_ + "'";
  IWM_CHECK(size >= 8, ctx, ": file too short for a safetensors header (got ", size,
            " bytes, expected at least 8)");
  uint64_t n = 0;
  for (int i = 0; i < 8; ++i) n |= static_cast<uint64_t>(base[i]) << (8 * i);
  IWM_CHECK(n <= kMaxHeader, ctx, ": header length too large (got ", n,
            ", expected <= ", kMaxHeader, ")");
  IWM_CHECK(n <= size - 8, ctx, ": truncated header (header length ", n, ", but only ", size - 8,
            " bytes follow)");
  const char* hbeg = reinterpret_cast<const char*>(base + 8);
  const nlohmann::json h = ParseJson(std::string(hbeg, n), ctx, "header");
  IWM_CHECK(h.is_object(), ctx, ": header is not a JSON object");
  const uint8_t* data = base + 8 + n;
  const uint64_t data_size = size - 8 - n;
  std::vector<std::pair<uint64_t, uint64_t>> ranges;
  std::vector<std::string> range_names;
  for (auto it = h.begin(); it != h.end(); ++it) {
    const std::string& name = it.key();
    if (name == "__metadata__") {
      IWM_CHECK(it->is_object(), ctx, ": __metadata__ is not an object");
      for (auto m = it->begin(); m != it->end(); ++m) {
        IWM_CHECK(m->is_string(), ctx, ": metadata '", m.key(), "' is not a string");
        metadata_[m.key()] = m->get<std::string>();
      }
      continue;
    }
    const std::string tctx = ctx + ": tensor '" + name + "'";
    const auto& e = *it;
    IWM_CHECK(e.is_object(), tctx, " is not an object");
    IWM_CHECK(e.contains("dtype") && e["dtype"].is_string(), tctx, ": missing string 'dtype'");
    IWM_CHECK(e.contains("shape") && e["shape"].is_array(), tctx, ": missing array 'shape'");
    IWM_CHECK(
        e.contains("data_offsets") && e["data_offsets"].is_array() && e["data_offsets"].size() == 2,
        tctx, ": 'data_offsets' must be an array of 2 integers");
    TensorView v;
    v.dtype = DTypeFromName(e["dtype"].get<std::string>(), tctx);
    for (const auto& s : e["shape"]) {
      IWM_CHECK((s.is_number_unsigned() && s.get<uint64_t>() <= uint64_t(INT64_MAX)) ||
                    (s.is_number_integer() && s.get<int64_t>() >= 0),
                tctx, ": shape entries must be non-negative 64-bit integers (got ", s.dump(), ")");
      v.shape.push_back(s.get<int64_t>());
    }
    const uint64_t expect = CheckedByteCount(v.dtype, v.shape, tctx);
    const auto& off = e["data_offsets"];
    IWM_CHECK(off[0].is_number_unsigned() && off[1].is_number_unsigned(), tctx,
              ": data_offsets must be non-negative integers (got ", off.dump(), ")");
    const uint64_t b = off[0].get<uint64_t>(), en = off[1].get<uint64_t>();
    IWM_CHECK(b <= en, tctx, ": data_offsets reversed (got ", off.dump(), ")");
    IWM_CHECK(en <= data_size, tctx, ": data_offsets out of range (got ", off.dump(),
              ", data section is ", data_size, " bytes; file truncated?)");
    IWM_CHECK(en - b == expect, tctx, ": size does not match dtype x shape (got ", en - b,
              " bytes, expected ", expect, " for ", DTypeName(v.dtype), " ", ShapeString(v.shape),
              ")");
    v.data = data + b;
    ranges.push_back({b, en});
    range_names.push_back(name);
    tensors_[name] = std::move(v);
  }
  // Tensors must tile the data section exactly: no overlap, no gap.
  std::vector<size_t> idx(ranges.size());
  for (size_t i = 0; i < idx.size(); ++i) idx[i] = i;
  std::sort(idx.begin(), idx.end(), [&](size_t a, size_t b) { return ranges[a] < ranges[b]; });
  uint64_t cursor = 0;
  for (size_t k = 0; k < idx.size(); ++k) {
    const auto& r = ranges[idx[k]];
    IWM_CHECK(r.first >= cursor, ctx, ": tensor '", range_names[idx[k]], "' overlaps tensor '",
              range_names[idx[k - 1]], "'");
    IWM_CHECK(r.first == cursor, ctx, ": gap of ", r.first - cursor,
              " bytes in the data section before tensor '", range_names[idx[k]], "'");
    cursor = r.second;
  }
  IWM_CHECK(cursor == data_size, ctx, ": data section has ", data_size - cursor,
            " trailing bytes not covered by any tensor");
}

const TensorView& SafetensorsFile::Get(const std::string& name) const {
  auto it = tensors_.find(name);
  IWM_CHECK(it != tensors_.end(), "load_tensors: '", path_, "' has no tensor '", name, "'");
  return it->second;
}

const TensorView& SafetensorsFile::Get(const std::string& name, DType dtype,
                                       const std::vector<int64_t>& shape) const {
  const TensorView& v = Get(name);
  IWM_CHECK(v.dtype == dtype, "load_tensors: '", path_, "': tensor '", name, "' has dtype ",
            DTypeName(v.dtype), " (expected ", DTypeName(dtype), ")");
  IWM_CHECK(v.shape == shape, "load_tensors: '", path_, "': tensor '", name, "' has shape ",
            ShapeString(v.shape), " (expected ", ShapeString(shape), ")");
  return v;
}

}  // namespace iwm
