# sim benchmarks: control steps per second for one env and for pools (see docs/performance.md).
if(TARGET iwm_sim)
  iwm_add_bench(sim_bench ${CMAKE_CURRENT_LIST_DIR}/sim_bench.cpp LIBS iwm_sim SimTKsimbody)
  set_target_properties(sim_bench PROPERTIES CXX_STANDARD 17)  # includes Simbody (engine/sim)
  # Ours against MuJoCo 2.2 (Debian's libmujoco-dev, a benchmark-only dependency): built only
  # when MuJoCo is installed (docs/sim.md "MuJoCo comparison").
  # Debian's mujocoConfig.cmake names a qhull include directory that the package does not
  # install (CMake then refuses the imported target), so the header and library are found
  # directly.
  find_path(IWM_MUJOCO_INCLUDE mujoco/mujoco.h)
  find_library(IWM_MUJOCO_LIB mujoco)
  if(IWM_MUJOCO_INCLUDE AND IWM_MUJOCO_LIB AND TARGET iwm_assets)
    iwm_add_bench(sim_mujoco_bench ${CMAKE_CURRENT_LIST_DIR}/sim_mujoco_bench.cpp
                  LIBS iwm_sim SimTKsimbody ${IWM_MUJOCO_LIB})
    target_include_directories(sim_mujoco_bench SYSTEM PRIVATE ${IWM_MUJOCO_INCLUDE})
    set_target_properties(sim_mujoco_bench PROPERTIES CXX_STANDARD 17)
  else()
    message(STATUS "sim: MuJoCo not found (apt-get install libmujoco-dev): no sim_mujoco_bench")
  endif()
endif()
