# Benchmarks (Google Benchmark). Each layer adds tests/bench/<layer>.cmake calling
# iwm_add_bench(<name> <source> LIBS ...). Run them by hand: build/tests/bench/<name>.
file(GLOB bench_parts ${CMAKE_CURRENT_SOURCE_DIR}/*.cmake)
foreach(part ${bench_parts})
  include(${part})
endforeach()
