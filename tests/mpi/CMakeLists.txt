# The distributed backend (server/mpi/, docs/scale.md) through the real
# mpirun on two ranks, against the single-process engine and service.
# Registered only where relight-mpi is built (MPI and ScaLAPACK found).
if(NOT RELIGHT_HAVE_MPI)
  message(STATUS "tests/mpi: not registered (relight-mpi is not built)")
  return()
endif()
relight_test(mpi_backend_test backend_test.cc
  LIBS relight_mpi_result relight_service relight_testing
  PROPERTIES TIMEOUT 120)
target_compile_definitions(mpi_backend_test PRIVATE
  RELIGHT_MPIEXEC="${MPIEXEC_EXECUTABLE}"
  RELIGHT_MPI_BINARY="$<TARGET_FILE:relight-mpi>"
  RELIGHT_MPI_TEST_SCENE="${CMAKE_CURRENT_SOURCE_DIR}/data/closed_room.scene")
add_dependencies(mpi_backend_test relight-mpi)
