# The SQLite cache of scenes and factors (docs/storage.md). No gRPC.
find_package(SQLite3 REQUIRED)
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)

add_library(relight_storage
  chunked_stream.cc
  factor_format.cc
  schema.cc
  sqlite_db.cc
  sqlite_scene_store.cc
  vfs_shim.cc
)
target_include_directories(relight_storage PUBLIC ${PROJECT_SOURCE_DIR})
# The public headers use engine types (RadiositySystem) and Status.
target_link_libraries(relight_storage
  PUBLIC relight_engine relight_common SQLite::SQLite3
  PRIVATE PkgConfig::XXHASH relight_warnings)
