# nn benchmarks: build/tests/bench/nn_bench (nn ops next to raw single-thread Eigen GEMM) and
# build/tests/bench/nn_gemm_omp_bench (raw Eigen GEMM with OpenMP on 1 and 2 threads, the
# multi-thread reference; built apart so no OpenMP Eigen code mixes with iwm_nn's).
iwm_add_bench(nn_bench ${CMAKE_CURRENT_LIST_DIR}/nn_bench.cpp LIBS iwm_nn)
find_package(OpenMP COMPONENTS CXX)
if(OpenMP_CXX_FOUND)
  iwm_add_bench(nn_gemm_omp_bench ${CMAKE_CURRENT_LIST_DIR}/nn_gemm_omp_bench.cpp
                LIBS Eigen3::Eigen OpenMP::OpenMP_CXX iwm_core)
  target_compile_definitions(nn_gemm_omp_bench PRIVATE EIGEN_STACK_ALLOCATION_LIMIT=2097152)
endif()
