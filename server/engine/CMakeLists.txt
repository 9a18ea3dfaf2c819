# The radiosity engine: numerics only, no gRPC, no storage.
add_library(relight_engine
  radiosity_system.cc
  rfp_cholesky.cc
)
target_include_directories(relight_engine PUBLIC ${PROJECT_SOURCE_DIR})
# OpenBLAS first: LAPACKE's ?potrf symbols must bind to OpenBLAS's LAPACK.
target_link_libraries(relight_engine
  PUBLIC relight_common Threads::Threads
  PRIVATE PkgConfig::OPENBLAS PkgConfig::LAPACKE relight_warnings)
