# nn: float32 tensors, the tape and its ops, layers, Adam, checkpoints (depends on core).
# EIGEN_STACK_ALLOCATION_LIMIT is public so every target that includes nn headers builds
# Eigen's GEMM the same way: its packing blocks (up to a few hundred KiB at our sizes) go
# on the stack instead of malloc, which keeps steady-state forward+backward allocation-free
# and avoids the glibc trim/page-fault pitfall (native-stack.md sections 9 and 13).
iwm_add_library(nn
  SOURCES tensor.cpp parameter.cpp tape.cpp ops_basic.cpp ops_linear.cpp ops_norm.cpp
          ops_conv.cpp layers.cpp optim.cpp checkpoint.cpp gemm.cpp
  DEPS iwm_core Eigen3::Eigen)
target_compile_definitions(iwm_nn PUBLIC EIGEN_STACK_ALLOCATION_LIMIT=2097152)
# SIMD pragmas (#pragma omp simd) for fused row reductions; no OpenMP runtime is used.
target_compile_options(iwm_nn PRIVATE -fopenmp-simd)
