// 16-float vectors (GCC vector extension) for the agent's hand-written conv kernels
// (conv_direct.cpp, conv_winograd.cpp). One zmm register with AVX-512; two ymm registers
// otherwise. Unaligned loads and stores through memcpy (compiled to single moves).
// Internal to engine/agent; no state, thread-safe.
#pragma once

#include <cstring>

namespace iwm::nn::simd {

typedef float v16 __attribute__((vector_size(64)));

inline v16 Load(const float* p) {
  v16 v;
  std::memcpy(&v, p, sizeof(v));
  return v;
}
inline void Store(float* p, v16 v) { std::memcpy(p, &v, sizeof(v)); }

}  // namespace iwm::nn::simd
