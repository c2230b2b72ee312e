# InsertionWM: one root CMakeLists sets the standard, warnings and dependencies once;
# each engine/<layer>/ adds one static library iwm_<layer> whose link line encodes
# the allowed dependencies of docs/DESIGN.md.
cmake_minimum_required(VERSION 3.22)
project(InsertionWM VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Instruction set. x86-64-v3 (AVX2 + FMA, every x86 server since 2015) is the portable
# default; IWM_NATIVE builds for this machine (AVX-512 on the project's Zen 5 machines).
# We always build from source on the machine that runs the code, so setup turns it on.
option(IWM_NATIVE "Compile with -march=native" OFF)
option(IWM_BUILD_TESTS "Build tests" ON)
option(IWM_BUILD_BENCH "Build benchmarks (Google Benchmark)" ON)
# AddressSanitizer + UndefinedBehaviorSanitizer on every target (use a separate build
# folder, Debug or RelWithDebInfo; docs/architecture.md lists the last sanitizer run).
option(IWM_SANITIZE "Build with -fsanitize=address,undefined" OFF)
if(IWM_NATIVE)
  set(IWM_ARCH_FLAGS -march=native)
else()
  set(IWM_ARCH_FLAGS -march=x86-64-v3)
endif()
# -Wno-maybe-uninitialized: GCC 12 false positives from Eigen's AVX-512 intrinsics
# (native-stack.md section 2). Contraction is left to the compiler except where a
# file asks otherwise (generated geometry must be the same bytes on every machine).
add_compile_options(-Wall -Wextra -Wno-maybe-uninitialized ${IWM_ARCH_FLAGS})
if(IWM_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
  set(iwm_timeout_scale 10)  # code under ASan runs 2-10x slower
else()
  set(iwm_timeout_scale 1)
endif()
# Every ctest time limit (and the MPI tests' job limits) is multiplied by this.
set(IWM_TEST_TIMEOUT_SCALE ${iwm_timeout_scale} CACHE STRING
    "Factor on every test's time limit (default 10 with IWM_SANITIZE, else 1)")
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")
set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O2 -g -DNDEBUG")

# ---- Debian packages, each found the documented way (native-stack.md section 2) ----
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3 REQUIRED)
pkg_check_modules(LUA REQUIRED IMPORTED_TARGET lua5.4-c++)   # Lua built as C++: errors unwind
pkg_check_modules(LIBEDIT REQUIRED IMPORTED_TARGET libedit)
find_package(Simbody 3.7 CONFIG)                               # sim
find_package(urdfdom CONFIG)                                   # no version: it has no version file
find_package(assimp CONFIG)                                    # assets
find_package(OpenCV 4.6 COMPONENTS core imgproc imgcodecs videoio)  # render (PNG, video)
pkg_check_modules(OSMESA IMPORTED_TARGET osmesa)               # render; never link -lGL
find_package(MPI COMPONENTS C)                                 # dist (Open MPI's C API)

set(IWM_SOURCE_DIR ${CMAKE_CURRENT_SOURCE_DIR})
set(IWM_SHARED_DIR ${CMAKE_CURRENT_SOURCE_DIR}/../shared)

# iwm_add_library(<layer> SOURCES ... DEPS ...): static library iwm_<layer>.
function(iwm_add_library layer)
  cmake_parse_arguments(A "" "" "SOURCES;DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(iwm_${layer} STATIC ${A_SOURCES})
  target_include_directories(iwm_${layer} PUBLIC ${IWM_SOURCE_DIR}/engine)
  target_link_libraries(iwm_${layer} PUBLIC ${A_DEPS} PRIVATE ${A_PRIVATE_DEPS})
endfunction()

if(IWM_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  # iwm_add_test(<name> <source> LIBS ... [LABELS ...] [TIMEOUT s]): one GoogleTest binary.
  function(iwm_add_test name source)
    cmake_parse_arguments(A "" "TIMEOUT" "LIBS;LABELS" ${ARGN})
    add_executable(${name} ${source})
    target_link_libraries(${name} PRIVATE ${A_LIBS} GTest::gtest GTest::gtest_main)
    target_compile_definitions(${name} PRIVATE
      IWM_SOURCE_DIR="${IWM_SOURCE_DIR}" IWM_SHARED_DIR="${IWM_SHARED_DIR}"
      IWM_TEST_TMP="${CMAKE_BINARY_DIR}/test_tmp")
    if(NOT A_TIMEOUT)
      set(A_TIMEOUT 300)
    endif()
    math(EXPR A_TIMEOUT "${A_TIMEOUT} * ${IWM_TEST_TIMEOUT_SCALE}")
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60
      PROPERTIES TIMEOUT ${A_TIMEOUT} LABELS "${A_LABELS}")
  endfunction()
  # iwm_add_lua_test(<file.lua> [TIMEOUT s]): a Lua test run by the iwm executable.
  function(iwm_add_lua_test file)
    cmake_parse_arguments(A "" "TIMEOUT" "" ${ARGN})
    get_filename_component(stem ${file} NAME_WE)
    if(NOT A_TIMEOUT)
      set(A_TIMEOUT 300)
    endif()
    math(EXPR A_TIMEOUT "${A_TIMEOUT} * ${IWM_TEST_TIMEOUT_SCALE}")
    add_test(NAME lua.${stem} COMMAND iwm ${file}
             WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
    set_tests_properties(lua.${stem} PROPERTIES TIMEOUT ${A_TIMEOUT} LABELS lua
      ENVIRONMENT "IWM_SHARED_DIR=${IWM_SHARED_DIR};IWM_TEST_TMP=${CMAKE_BINARY_DIR}/test_tmp")
  endfunction()
  file(MAKE_DIRECTORY ${CMAKE_BINARY_DIR}/test_tmp)
endif()

if(IWM_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  # iwm_add_bench(<name> <source> LIBS ...): a Google Benchmark binary in tests/bench/.
  function(iwm_add_bench name source)
    cmake_parse_arguments(A "" "" "LIBS" ${ARGN})
    add_executable(${name} ${source})
    target_link_libraries(${name} PRIVATE ${A_LIBS} benchmark::benchmark)
    target_compile_definitions(${name} PRIVATE
      IWM_SOURCE_DIR="${IWM_SOURCE_DIR}" IWM_SHARED_DIR="${IWM_SHARED_DIR}")
  endfunction()
endif()

# Layers in dependency order. A layer folder that does not exist yet is skipped, so the
# tree builds at every stage; bind registers only the modules that are built.
set(IWM_LAYERS core dist nn agent assets render sim bind app)
foreach(layer ${IWM_LAYERS})
  if(EXISTS ${IWM_SOURCE_DIR}/engine/${layer}/CMakeLists.txt)
    add_subdirectory(engine/${layer})
  endif()
endforeach()
if(IWM_BUILD_TESTS)
  foreach(layer ${IWM_LAYERS} lua style)
    if(EXISTS ${IWM_SOURCE_DIR}/tests/${layer}/CMakeLists.txt)
      add_subdirectory(tests/${layer})
    endif()
  endforeach()
endif()
if(IWM_BUILD_BENCH AND EXISTS ${IWM_SOURCE_DIR}/tests/bench/CMakeLists.txt)
  add_subdirectory(tests/bench)
endif()
