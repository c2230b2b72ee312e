# nn: the network math (depends on core): the shared kernels (kernels.cpp, gemm.cpp, the conv
# kernels) and the two ways of composing them, the tape with its ops and layers (iwm.nn) and
# the fused blocks on flat parameter storage the world model is made of (block.cpp,
# conv_stack.cpp); Adam, checkpoints, symlog/two-hot, the thread scope (parallel.cpp).
# EIGEN_STACK_ALLOCATION_LIMIT is public so every target that includes nn headers builds
# Eigen's GEMM the same way: its packing blocks (up to a few hundred KiB at our sizes) go
# on the stack instead of malloc, which keeps steady-state forward+backward allocation-free
# and avoids the glibc trim/page-fault pitfall (native-stack.md sections 9 and 13).
iwm_add_library(nn
  SOURCES tensor.cpp parameter.cpp tape.cpp ops_basic.cpp ops_norm.cpp
          ops_image.cpp layers.cpp optim.cpp checkpoint.cpp gemm.cpp kernels.cpp block.cpp
          conv_stack.cpp conv_layer.cpp conv_direct.cpp conv_winograd.cpp two_hot.cpp parallel.cpp
  DEPS iwm_core Eigen3::Eigen)
target_compile_definitions(iwm_nn PUBLIC EIGEN_STACK_ALLOCATION_LIMIT=2097152)
# SIMD pragmas (#pragma omp simd) for fused row reductions; no OpenMP runtime is used.
target_compile_options(iwm_nn PRIVATE -fopenmp-simd)
# The 16-float vector kernels warn about the ABI of vector returns when built without
# AVX-512 (they are not used then: DirectConvSupported is false).
set_source_files_properties(conv_direct.cpp conv_winograd.cpp PROPERTIES COMPILE_OPTIONS -Wno-psabi)
# errno is never read; without it the Adam pass's square roots vectorize.
set_source_files_properties(kernels.cpp PROPERTIES COMPILE_OPTIONS -fno-math-errno)
