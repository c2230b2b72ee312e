# dist: ranks and collectives over MPI; the only library that includes mpi.h (DESIGN.md).
if(NOT TARGET MPI::MPI_C)
  message(STATUS "dist: MPI not found (apt-get install libopenmpi-dev), layer skipped")
  return()
endif()
iwm_add_library(dist SOURCES dist.cpp DEPS iwm_core PRIVATE_DEPS MPI::MPI_C)
# The C API only: Open MPI's mpi.h otherwise pulls in the removed C++ bindings from C++.
target_compile_definitions(iwm_dist PRIVATE OMPI_SKIP_MPICXX=1 MPICH_SKIP_MPICXX=1)
