if(NOT TARGET iwm_dist)
  return()
endif()
# The collectives as one rank (discovered, like every GoogleTest) and as a 2-rank job.
add_executable(dist_test dist_test.cpp)
target_link_libraries(dist_test PRIVATE iwm_dist GTest::gtest)
gtest_discover_tests(dist_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 60 LABELS dist)

# iwm_add_mpi_test(<name> <np> [FAILS pattern] COMMAND ...): a ctest that runs COMMAND as
# an np-rank job through mpi_run.sh (skipped when mpirun is absent; killed when it hangs).
function(iwm_add_mpi_test name np)
  cmake_parse_arguments(A "" "FAILS;TIMEOUT" "COMMAND" ${ARGN})
  if(NOT A_TIMEOUT)
    set(A_TIMEOUT 120)
  endif()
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
endif()

# Sharded evaluation of the shipped specialist: the same episodes.csv on 1 and 2 ranks.
if(TARGET iwm)
  add_test(NAME dist_evaluate_shards
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/evaluate_shards.sh $<TARGET_FILE:iwm>
                   ${CMAKE_BINARY_DIR}/test_tmp/evaluate_shards
           WORKING_DIRECTORY ${CMAKE_BINARY_DIR})
  set_tests_properties(dist_evaluate_shards PROPERTIES TIMEOUT 240 SKIP_RETURN_CODE 77
    LABELS "dist;mpi" ENVIRONMENT "IWM_MPI_TIMEOUT_S=200;IWM_THREADS=1")
endif()
