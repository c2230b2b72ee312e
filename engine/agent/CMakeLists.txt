# agent: the TD-MPC2 world model, update, planners (MPPI, CEM, ...), replay buffer and checkpoints.
# Threads: core's ThreadPool only (nn/parallel.h); products go through nn::Gemm. No OpenMP,
# so Eigen runs single-threaded inside the agent.
# Every planner_<name>.cpp is built (a new planner is its file and its registry line in
# planner.cpp, docs/agent.md "Adding a planner").
file(GLOB planner_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/planner_*.cpp)
iwm_add_library(agent
  SOURCES config.cpp running_scale.cpp world_model.cpp
          update.cpp replay_buffer.cpp agent.cpp agent_checkpoint.cpp point_mass_env.cpp
          planner.cpp plan_rollout.cpp ${planner_sources}
  DEPS iwm_core iwm_nn)
# SIMD pragmas only (#pragma omp simd); no OpenMP runtime.
target_compile_options(iwm_agent PRIVATE -fopenmp-simd)
