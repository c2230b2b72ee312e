// Gemm: single-precision matrix product C = alpha * op(A) * op(B) + beta * C on row-major
// operands with leading dimensions (lda, ldb, ldc in floats), op(X) = X or X^T.
// With AVX-512 (built with __AVX512F__, e.g. IWM_NATIVE=ON) it runs an own kernel: packed
// panels of A (MR rows, k-major) and B (NR = 32 columns, k-major), a 14 x 32 register-blocked
// FMA microkernel (28 zmm accumulators), K blocked by at most 512, masked edges, packing
// buffers per thread that grow once and are reused. Otherwise it falls back to Eigen's
// product on row blocks (AVX2 builds, or IWM_GEMM_EIGEN=1).
// Threading: `threads` > 1 splits the work over core's GlobalPool() (columns in 32-wide
// tiles, or rows when N is narrow); products under about 4 MFLOP stay on the calling thread.
// With the AVX-512 kernel every C element is the same sequence of FMAs whatever the split,
// so results are bitwise independent of the thread count and of heap addresses.
// beta == 0 never reads C (it may hold NaN). Safe to call from several threads at once.
#pragma once

#include <cstdint>

namespace iwm::nn {

enum class Op { kN, kT };

// op(A) is m x k, op(B) is k x n, C is m x n. A is stored m x k (kN) or k x m (kT).
void Gemm(Op op_a, Op op_b, int m, int n, int k, float alpha, const float* a, int lda,
          const float* b, int ldb, float beta, float* c, int ldc, int threads = 1);

// True when the AVX-512 kernel is compiled in and not disabled by IWM_GEMM_EIGEN=1
// (false: the Eigen path).
bool GemmNative();

// The thread count Gemm would use for this shape when allowed `threads`.
int GemmThreadsFor(int m, int n, int k, int threads);

}  // namespace iwm::nn
