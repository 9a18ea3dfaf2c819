# The radiosity engine: numerics, scenes, meshing and form factors; no gRPC,
# no storage.
find_package(embree 3 REQUIRED)
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)

add_library(relight_engine
  calc_grid.cc
  contact_lines.cc
  content_hash.cc
  direct_lighting.cc
  embree_scene.cc
  form_factors.cc
  job_cost.cc
  mesher.cc
  multi_rhs.cc
  parallel.cc
  photometry.cc
  photometry_eulumdat.cc
  photometry_ies.cc
  point_gather.cc
  radiosity_system.cc
  rfp_cholesky.cc
  scene.cc
  scene_file.cc
  system_assembly.cc
)
target_include_directories(relight_engine PUBLIC ${PROJECT_SOURCE_DIR})
# Built-in scenes (the Cornell box) are read from the source tree, so tests
# and the benchmark find them from any build directory.
target_compile_definitions(relight_engine PRIVATE
  RELIGHT_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")
# OpenBLAS first: LAPACKE's ?potrf symbols must bind to OpenBLAS's LAPACK.
# embree is PUBLIC: embree_scene.h (used by tests) includes <embree3/rtcore.h>.
target_link_libraries(relight_engine
  PUBLIC relight_common Threads::Threads embree
  PRIVATE PkgConfig::OPENBLAS PkgConfig::LAPACKE PkgConfig::XXHASH relight_warnings)
