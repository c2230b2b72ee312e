// IEEE 754 half precision <-> float conversion (round to nearest even), for F16 tensors.
#pragma once

#include <cstddef>
#include <cstdint>

namespace iwm {
uint16_t FloatToHalf(float f);
float HalfToFloat(uint16_t h);
// Arrays, bit for bit the scalar functions: out[i] = FloatToHalf(x[i] * scale) and
// out[i] = HalfToFloat(h[i]) * scale (8 at a time with the CPU's F16C instructions when the
// build targets them, IWM_NATIVE on x86; the scalar loop otherwise).
void FloatsToHalves(const float* x, float scale, uint16_t* out, size_t n);
void HalvesToFloats(const uint16_t* h, float scale, float* out, size_t n);
// out[i] = FloatToHalf(HalfToFloat(a[i]) + HalfToFloat(out[i])): a float16 sum, each result
// rounded to half.
void AddHalves(const uint16_t* a, uint16_t* out, size_t n);
}  // namespace iwm
