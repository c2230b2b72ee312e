# assets benchmarks: SDF build per AutoMate socket (one core), memory, batched query cost.
if(TARGET iwm_assets)
  iwm_add_bench(assets_bench ${CMAKE_CURRENT_LIST_DIR}/assets_bench.cpp LIBS iwm_assets)
endif()
