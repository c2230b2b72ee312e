# render benchmarks: build/tests/bench/render_bench
if(TARGET iwm_render)
  iwm_add_bench(render_bench ${CMAKE_CURRENT_LIST_DIR}/render_bench.cpp LIBS iwm_render)
endif()
