# agent: the TD-MPC2 world model, update, MPPI planner, replay buffer and checkpoints.
# OpenMP drives Eigen's parallel GEMM and the conv chunk loops (thread count set per call).
find_package(OpenMP REQUIRED COMPONENTS CXX)
iwm_add_library(agent
  SOURCES config.cpp two_hot.cpp running_scale.cpp nets.cpp conv_stack.cpp conv_direct.cpp world_model.cpp
          update.cpp replay_buffer.cpp planner.cpp agent.cpp point_mass_env.cpp
  DEPS iwm_core OpenMP::OpenMP_CXX)
# The 16-float vector kernels warn about the ABI of vector returns when built without
# AVX-512 (they are not used then: DirectConvSupported is false).
set_source_files_properties(conv_direct.cpp PROPERTIES COMPILE_OPTIONS -Wno-psabi)
