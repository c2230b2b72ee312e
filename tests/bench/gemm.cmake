# GEMM benchmark: nn::Gemm against Eigen's OpenMP float GEMM at the agent's shapes.
# Run: build/tests/bench/gemm_bench (Eigen's side uses OpenMP threads via setNbThreads).
find_package(OpenMP COMPONENTS CXX)
if(OpenMP_CXX_FOUND)
  iwm_add_bench(gemm_bench ${CMAKE_CURRENT_LIST_DIR}/gemm_bench.cpp LIBS iwm_nn OpenMP::OpenMP_CXX)
endif()
