# The SQLite cache of scenes and factors (docs/storage.md). No gRPC.
find_package(SQLite3 REQUIRED)
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)

add_library(relight_storage
  chunked_stream.cc
  schema.cc
  sqlite_db.cc
  sqlite_scene_store.cc
  vfs_shim.cc
)
target_include_directories(relight_storage PUBLIC ${PROJECT_SOURCE_DIR})
# Generic: no engine type in the headers or the code (the record codec,
# server/record/, gives the streams their meaning).
target_link_libraries(relight_storage
  PUBLIC relight_common SQLite::SQLite3
  PRIVATE PkgConfig::XXHASH relight_warnings)
