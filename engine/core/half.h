// IEEE 754 half precision <-> float conversion (round to nearest even), for F16 tensors.
#pragma once

#include <cstdint>

namespace iwm {
uint16_t FloatToHalf(float f);
float HalfToFloat(uint16_t h);
}  // namespace iwm
