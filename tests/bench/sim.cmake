# sim benchmarks: control steps per second for one env and for pools (see docs/performance.md).
if(TARGET iwm_sim)
  iwm_add_bench(sim_bench ${CMAKE_CURRENT_LIST_DIR}/sim_bench.cpp LIBS iwm_sim SimTKsimbody)
  set_target_properties(sim_bench PROPERTIES CXX_STANDARD 17)  # includes Simbody (engine/sim)
endif()
