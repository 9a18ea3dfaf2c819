# The record codec: a stored scene record (scene, mesh, factors, responses)
# to and from storage's generic streams, and the v1 <-> engine conversions.
# No gRPC service code.
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)

add_library(relight_record
  conversions.cc
  legacy_factor_format.cc
  record_codec.cc
)
target_include_directories(relight_record PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(relight_record
  PUBLIC relight_engine relight_storage relight_proto relight_common
  PRIVATE PkgConfig::XXHASH relight_warnings)
