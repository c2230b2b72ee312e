# agent: the TD-MPC2 world model, update, planners (MPPI, CEM, ...), replay buffer and checkpoints.
# Threads: core's ThreadPool only (agent/parallel.h); products go through nn::Gemm. No OpenMP,
# so Eigen runs single-threaded inside the agent.
# Every planner_<name>.cpp is built (a new planner is its file and its registry line in
# planner.cpp, docs/agent.md "Adding a planner").
file(GLOB planner_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/planner_*.cpp)
iwm_add_library(agent
  SOURCES config.cpp two_hot.cpp running_scale.cpp nets.cpp conv_stack.cpp conv_direct.cpp conv_winograd.cpp
          world_model.cpp
          update.cpp replay_buffer.cpp agent.cpp agent_checkpoint.cpp point_mass_env.cpp
          planner.cpp plan_rollout.cpp ${planner_sources}
          parallel.cpp
  DEPS iwm_core iwm_nn)
# The 16-float vector kernels warn about the ABI of vector returns when built without
# AVX-512 (they are not used then: DirectConvSupported is false).
# SIMD pragmas only (#pragma omp simd); no OpenMP runtime.
target_compile_options(iwm_agent PRIVATE -fopenmp-simd)
set_source_files_properties(conv_direct.cpp conv_winograd.cpp PROPERTIES COMPILE_OPTIONS -Wno-psabi)
# errno is never read; without it the Adam pass's square roots vectorize.
set_source_files_properties(update.cpp PROPERTIES COMPILE_OPTIONS -fno-math-errno)
