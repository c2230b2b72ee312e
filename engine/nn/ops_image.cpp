// The DrQ shift augment of image batches (iwm.nn's ShiftAugment and the world model's
// update share ShiftImages). Convolutions are nn/conv_stack.h's.
#include <algorithm>
#include <vector>

#include "core/error.h"
#include "core/rng.h"
#include "nn/ops.h"
#include "nn/parallel.h"

namespace iwm::nn {

void ShiftAugment(const Tensor& in, Tensor& out, int pad, Rng& rng) {
  IWM_CHECK(in.is_image(), "nn.shift_augment: input ", in.ShapeString(),
            " is not an image batch (expected [B, CxHxW])");
  IWM_CHECK(pad >= 0, "nn.shift_augment: pad must be >= 0 (got ", pad, ")");
  IWM_CHECK(&in != &out, "nn.shift_augment: in and out must differ");
  out.ResizeImage(in.rows(), in.channels(), in.height(), in.width());
  thread_local std::vector<int32_t> shift;  // sized once per batch size: no allocation after
  shift.resize(size_t(2 * in.rows()));
  for (int32_t& s : shift) s = static_cast<int32_t>(rng.Below(2 * pad + 1));
  ShiftImages(in.data(), in.rows(), in.channels(), in.height(), in.width(), shift.data(), pad,
              out.data());
}

void ShiftImages(const float* src, int64_t n, int c, int h, int w, const int32_t* shift, int pad,
                 float* dst) {
  const int64_t hw = int64_t{h} * w;
  // A shifted row is the clamped edge value, a contiguous run of the source row, and the
  // other edge value.
  ParallelParts(n, 16, [&](int, int64_t i0, int64_t i1) {
    for (int64_t i = i0; i < i1; ++i) {
      const float* in = src + i * c * hw;
      float* out = dst + i * c * hw;
      if (!shift) {
        std::copy(in, in + c * hw, out);
        continue;
      }
      const int dx = shift[2 * i] - pad, sy = shift[2 * i + 1];
      const int x0 = std::clamp(-dx, 0, w), x1 = std::clamp(w - dx, x0, w);  // [x0, x1): inside
      for (int64_t y = 0; y < int64_t{c} * h; ++y) {  // row y % h of channel y / h
        const int64_t ch = y / h;
        const float* row = in + ch * hw + std::clamp(int(y % h) + sy - pad, 0, h - 1) * int64_t{w};
        float* o = out + y * w;
        std::fill(o, o + x0, row[0]);
        std::copy(row + x0 + dx, row + x1 + dx, o + x0);
        std::fill(o + x1, o + w, row[w - 1]);
      }
    }
  });
}

}  // namespace iwm::nn
