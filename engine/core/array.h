// FloatArray: a float32 buffer with a shape (row-major), the currency for batches that
// cross the Lua boundary between modules (observations, depth images, actions) without a
// round trip through Lua tables. Lua sees it as iwm.Array. Owned through shared_ptr; not
// thread-safe for writing.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace iwm {

struct FloatArray {
  std::vector<int64_t> shape;
  std::vector<float> data;

  FloatArray() = default;
  explicit FloatArray(std::vector<int64_t> s);
  int64_t size() const { return static_cast<int64_t>(data.size()); }
  int64_t rows() const { return shape.empty() ? 1 : shape[0]; }
  int64_t cols() const;  // product of the dimensions after the first
  // Reshapes in place; the element count must stay the same.
  void Reshape(std::vector<int64_t> s, const char* fname);
  // Throws "<fname>: <what> must have shape S (got T)" unless the shape matches; -1 in
  // `want` matches any size along that axis.
  void CheckShape(const std::vector<int64_t>& want, const char* fname, const char* what) const;
  // Throws naming the first non-finite element.
  void CheckFinite(const char* fname, const char* what) const;
};

}  // namespace iwm
