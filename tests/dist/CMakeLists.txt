if(NOT TARGET iwm_dist)
  return()
endif()
# The collectives as one rank (discovered, like every GoogleTest) and as a 2-rank job.
add_executable(dist_test dist_test.cpp)
target_link_libraries(dist_test PRIVATE iwm_dist GTest::gtest)
math(EXPR dist_timeout "60 * ${IWM_TEST_TIMEOUT_SCALE}")
gtest_discover_tests(dist_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${dist_timeout} LABELS dist)

# iwm_add_mpi_test(<name> <np> [FAILS pattern] COMMAND ...): a ctest that runs COMMAND as
# an np-rank job through mpi_run.sh (skipped when mpirun is absent; killed when it hangs).
function(iwm_add_mpi_test name np)
  cmake_parse_arguments(A "" "FAILS;TIMEOUT" "COMMAND" ${ARGN})
  if(NOT A_TIMEOUT)
    set(A_TIMEOUT 120)
  endif()
  math(EXPR A_TIMEOUT "${A_TIMEOUT} * ${IWM_TEST_TIMEOUT_SCALE}")
  set(fails)
  if(A_FAILS)
    set(fails --fails ${A_FAILS})
  endif()
  add_test(NAME ${name} COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/mpi_run.sh ${np} ${fails} ${A_COMMAND}
           WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
  math(EXPR kill_after "${A_TIMEOUT} - 15")
  set_tests_properties(${name} PROPERTIES TIMEOUT ${A_TIMEOUT} SKIP_RETURN_CODE 77 LABELS "dist;mpi"
    ENVIRONMENT "IWM_MPI_TIMEOUT_S=${kill_after};IWM_THREADS=1;IWM_SHARED_DIR=${IWM_SHARED_DIR};IWM_TEST_TMP=${CMAKE_BINARY_DIR}/test_tmp")
endfunction()

iwm_add_mpi_test(dist_mpi2 2 TIMEOUT 90 COMMAND $<TARGET_FILE:dist_test>)
if(TARGET iwm)
  iwm_add_mpi_test(dist_mpi2_ranks 2 TIMEOUT 60
    COMMAND $<TARGET_FILE:iwm> -e "print('rank', iwm.dist.rank(), 'of', iwm.dist.size())")
  # A rank that fails ends the job with its message; the other, waiting in a barrier,
  # must not hang.
  iwm_add_mpi_test(dist_mpi2_rank_fails 2 TIMEOUT 60
    FAILS "rank 1 fails on purpose"
    COMMAND $<TARGET_FILE:iwm> -e "if iwm.dist.rank() == 1 then error('rank 1 fails on purpose') end iwm.dist.barrier()")
  # A rank killed outright (no error handler runs): Open MPI ends the job.
  iwm_add_mpi_test(dist_mpi2_rank_killed 2 TIMEOUT 60
    FAILS "exited on signal 9"
    COMMAND $<TARGET_FILE:iwm> -e "if iwm.dist.rank() == 1 then local pid = io.open('/proc/self/stat'):read('n') os.execute('kill -9 ' .. pid) end iwm.dist.barrier()")
  iwm_add_mpi_test(lua.dist_test_mpi2 2 TIMEOUT 90
    COMMAND $<TARGET_FILE:iwm> ${IWM_SOURCE_DIR}/tests/lua/dist_test.lua)
  # Three ranks decide alike whether a due checkpoint waits for an episode boundary.
  iwm_add_mpi_test(dist_mpi3_out_of_step 3 TIMEOUT 90
    COMMAND $<TARGET_FILE:iwm> ${IWM_SOURCE_DIR}/tests/dist/out_of_step_ranks.lua)
endif()

# iwm_add_dist_script_test(<name> <script.sh> <timeout s>): a test script of this folder run
# as `script.sh IWM OUT` (it starts its own MPI jobs through mpi_run.sh; 77 skips).
function(iwm_add_dist_script_test name script timeout)
  add_test(NAME ${name}
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/${script} $<TARGET_FILE:iwm>
                   ${CMAKE_BINARY_DIR}/test_tmp/${name}
           WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
  math(EXPR timeout "${timeout} * ${IWM_TEST_TIMEOUT_SCALE}")
  math(EXPR job_timeout "${timeout} / 2")
  set_tests_properties(${name} PROPERTIES TIMEOUT ${timeout} SKIP_RETURN_CODE 77
    LABELS "dist;mpi" ENVIRONMENT "IWM_MPI_TIMEOUT_S=${job_timeout};IWM_THREADS=1")
endfunction()

if(TARGET iwm)
  # Sharded evaluation of the shipped specialist: the same episodes.csv on 1 and 2 ranks.
  iwm_add_dist_script_test(dist_evaluate_shards evaluate_shards.sh 240)
  # Data-parallel training: a 2-rank specialist trains, checkpoints and resumes.
  iwm_add_dist_script_test(dist_specialist_ranks specialist_ranks.sh 400)
  # Every rank's pool must be the same size: a generalist whose assemblies do not divide
  # among the ranks is refused with a named error (and the job ends).
  iwm_add_mpi_test(dist_mpi2_generalist_indivisible 2 TIMEOUT 120
    FAILS "3 assemblies cannot be divided among 2 ranks"
    COMMAND $<TARGET_FILE:iwm> ${IWM_SOURCE_DIR}/scripts/generalist.lua --count 3 --steps 8
            --camera none --demos 0 --expert-episodes 0
            --out ${CMAKE_BINARY_DIR}/test_tmp/generalist_indivisible)
endif()
