# Agent benchmarks: update steps/s and plan calls/s (presets 1M/5M, blind/depth, 1/16 envs,
# 1/2 threads) with FLOP counts, next to raw GEMM. Run: build/tests/bench/agent_bench
if(TARGET iwm_agent)
  iwm_add_bench(agent_bench ${CMAKE_CURRENT_LIST_DIR}/agent_bench.cpp LIBS iwm_agent)
endif()
