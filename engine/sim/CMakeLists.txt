# sim: the Simbody insertion scene (robot from URDF, SDF contact, impedance control), the
# insertion environment, its pool and the disassembly demonstrations. Simbody and urdfdom are
# private: no public header of this layer includes them (world.h, sim_forces.h and
# robot_builder.h are internal).
if(NOT TARGET SimTKsimbody OR NOT TARGET urdfdom::urdfdom_model)
  message(STATUS "sim: Simbody or urdfdom not found, layer skipped")
  return()
endif()
set(sim_deps iwm_core)
set(sim_assets_sources)
if(TARGET iwm_assets)
  list(APPEND sim_deps iwm_assets)
  list(APPEND sim_assets_sources asset_adapter.cpp)
endif()
if(TARGET iwm_render)
  list(APPEND sim_deps iwm_render)
endif()
iwm_add_library(sim
  SOURCES robot_spec.cpp robot_builder.cpp scene_config.cpp sim_forces.cpp world.cpp
          insertion_env.cpp demos.cpp env_pool.cpp demo_generator.cpp analytic_shapes.cpp env_view.cpp
          ${sim_assets_sources}
  DEPS ${sim_deps}
  PRIVATE_DEPS SimTKsimbody SimTKmath SimTKcommon urdfdom::urdfdom_model)
target_compile_definitions(iwm_sim PUBLIC IWM_SOURCE_DIR_SIM="${IWM_SOURCE_DIR}")
# Simbody 3.7's index types have operator== overloads that C++20's reversed-candidate rules
# make ambiguous (g++ 12); the layer compiles as C++17 (its headers are C++17-clean and are
# included from C++20 code elsewhere).
set_target_properties(iwm_sim PROPERTIES CXX_STANDARD 17)
# The camera view includes render/camera.h (std::span) and no Simbody: C++20.
set_source_files_properties(env_view.cpp PROPERTIES COMPILE_OPTIONS -std=c++20)
if(TARGET iwm_render)
  target_compile_definitions(iwm_sim PUBLIC IWM_SIM_HAVE_RENDER)
endif()
