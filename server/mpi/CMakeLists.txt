# The distributed factorization backend (docs/scale.md).
#
# relight_mpi_result: the result files relight-mpi writes and relightd and
# the tests read (no MPI dependency, always built).
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)

add_library(relight_mpi_result result_files.cc)
target_include_directories(relight_mpi_result PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(relight_mpi_result
  PUBLIC relight_engine relight_common
  PRIVATE PkgConfig::XXHASH relight_warnings)

# relight-mpi: built only when MPI and ScaLAPACK are found (Debian:
# libopenmpi-dev, libscalapack-openmpi-dev). RELIGHT_HAVE_MPI tells the
# tests (tests/mpi/).
# The C API from C++ (the project enables CXX only), without OpenMPI's
# deprecated C++ bindings.
set(MPI_CXX_SKIP_MPICXX ON)
find_package(MPI COMPONENTS CXX)
find_library(RELIGHT_SCALAPACK_LIBRARY NAMES scalapack-openmpi scalapack)
if(MPI_CXX_FOUND AND RELIGHT_SCALAPACK_LIBRARY)
  add_executable(relight-mpi main.cc backend.cc)
  target_link_libraries(relight-mpi PRIVATE relight_mpi_result relight_engine
                        ${RELIGHT_SCALAPACK_LIBRARY} MPI::MPI_CXX PkgConfig::OPENBLAS
                        relight_warnings)
  set(RELIGHT_HAVE_MPI ON CACHE INTERNAL "relight-mpi is built")
  message(STATUS "relight-mpi: MPI ${MPI_CXX_VERSION}, ScaLAPACK ${RELIGHT_SCALAPACK_LIBRARY}")
else()
  set(RELIGHT_HAVE_MPI OFF CACHE INTERNAL "relight-mpi is built")
  message(STATUS "relight-mpi: not built (MPI or ScaLAPACK not found)")
endif()
