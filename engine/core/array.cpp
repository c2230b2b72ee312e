#include "core/array.h"

#include <cmath>

#include "core/error.h"
#include "core/safetensors.h"

namespace iwm {

FloatArray::FloatArray(std::vector<int64_t> s) : shape(std::move(s)) {
  for (int64_t d : shape)
    IWM_CHECK(d >= 0, "iwm.array: negative dimension in ", ShapeString(shape));
  data.assign(static_cast<size_t>(NumElements(shape)), 0.0f);
}

int64_t FloatArray::cols() const {
  int64_t c = 1;
  for (size_t i = 1; i < shape.size(); ++i) c *= shape[i];
  return c;
}

void FloatArray::Reshape(std::vector<int64_t> s, const char* fname) {
  IWM_CHECK(NumElements(s) == size(), fname, ": cannot reshape ", ShapeString(shape), " to ",
            ShapeString(s), " (element counts differ)");
  shape = std::move(s);
}

void FloatArray::CheckShape(const std::vector<int64_t>& want, const char* fname,
                            const char* what) const {
  bool ok = want.size() == shape.size();
  for (size_t i = 0; ok && i < want.size(); ++i) ok = want[i] < 0 || want[i] == shape[i];
  IWM_CHECK(ok, fname, ": ", what, " must have shape ", ShapeString(want), " (got ",
            ShapeString(shape), ")");
}

void FloatArray::CheckFinite(const char* fname, const char* what) const {
  for (size_t i = 0; i < data.size(); ++i)
    IWM_CHECK(std::isfinite(data[i]), fname, ": ", what, " has a non-finite value at flat index ",
              i + 1, " (got ", data[i], ")");
}

}  // namespace iwm
