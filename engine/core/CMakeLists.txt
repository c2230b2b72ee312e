iwm_add_library(core
  SOURCES array.cpp atomic_file.cpp dir_commit.cpp half.cpp json.cpp log.cpp pose.cpp progress.cpp
          rng.cpp safetensors.cpp thread_pool.cpp
  DEPS Eigen3::Eigen nlohmann_json::nlohmann_json Threads::Threads)
