// Safetensors reader and writer (the format of Hugging Face's safetensors library):
//   8 bytes   little-endian u64 N, the header length
//   N bytes   JSON: {"__metadata__": {str: str}, name: {"dtype", "shape", "data_offsets"}}
//             padded with spaces so that 8 + N is a multiple of 8
//   data      little-endian tensors, contiguous, offsets relative to the data start.
// The writer streams from caller-owned memory (no copy of large buffers) and writes
// atomically; tensors are ordered by decreasing dtype size, then name, as the reference
// library orders them. The reader maps the file and validates everything before handing
// out views: header length and JSON, dtype names, shapes, offsets in range, sizes equal
// to dtype size x element count, and no overlap or gap. Any defect throws iwm::Error
// naming the file and the tensor. Views stay valid while the SafetensorsFile lives.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

namespace iwm {

enum class DType { kBool, kU8, kI8, kI16, kU16, kF16, kBF16, kI32, kU32, kF32, kF64, kI64, kU64 };

size_t DTypeSize(DType d);
const char* DTypeName(DType d);  // "F32", ...
DType DTypeFromName(const std::string& name, const std::string& context);

int64_t NumElements(const std::vector<int64_t>& shape);

// The bytes of a dtype x shape tensor, computed without overflow: a negative dimension or a
// size past kMaxTensorBytes is an iwm::Error "<ctx>: ..." naming the shape.
constexpr uint64_t kMaxTensorBytes = uint64_t(1) << 62;
uint64_t CheckedByteCount(DType d, const std::vector<int64_t>& shape, const std::string& ctx);

struct TensorView {
  DType dtype = DType::kF32;
  std::vector<int64_t> shape;
  const void* data = nullptr;  // DTypeSize(dtype) * NumElements(shape) bytes
  size_t nbytes() const { return DTypeSize(dtype) * static_cast<size_t>(NumElements(shape)); }
};

using TensorMap = std::map<std::string, TensorView>;
using Metadata = std::map<std::string, std::string>;

// Writes tensors (and optional string metadata) to path, atomically.
void SaveSafetensors(const std::string& path, const TensorMap& tensors,
                     const Metadata& metadata = {});

// Serialises to bytes in memory (same layout as SaveSafetensors).
std::string EncodeSafetensors(const TensorMap& tensors, const Metadata& metadata = {});

class SafetensorsFile {
 public:
  // Maps and validates the file. Throws iwm::Error on any defect.
  static std::shared_ptr<SafetensorsFile> Open(const std::string& path);
  // Validates bytes held in memory (copied).
  static std::shared_ptr<SafetensorsFile> FromBytes(std::string bytes, const std::string& name);
  ~SafetensorsFile();

  const TensorMap& tensors() const { return tensors_; }
  const Metadata& metadata() const { return metadata_; }
  const std::string& path() const { return path_; }
  bool Has(const std::string& name) const { return tensors_.count(name) != 0; }
  // The tensor, checked for dtype and (if given) shape; errors name file and tensor.
  const TensorView& Get(const std::string& name) const;
  const TensorView& Get(const std::string& name, DType dtype,
                        const std::vector<int64_t>& shape) const;

 private:
  SafetensorsFile() = default;
  void Parse(const uint8_t* base, size_t size);

  std::string path_;
  void* map_ = nullptr;
  size_t map_size_ = 0;
  std::string owned_;
  TensorMap tensors_;
  Metadata metadata_;
};

std::string ShapeString(const std::vector<int64_t>& shape);

}  // namespace iwm
