pkg_check_modules(XXHASH_TEST REQUIRED IMPORTED_TARGET libxxhash)

add_library(relight_storage_testing storage_test_util.cc)
target_link_libraries(relight_storage_testing
  PUBLIC relight_storage relight_record relight_testing
  PRIVATE PkgConfig::XXHASH_TEST relight_warnings)

# The crash helper: writes a factor and SIGKILLs itself at an injection point.
add_executable(storage_crash_writer crash_writer.cc)
target_link_libraries(storage_crash_writer PRIVATE relight_storage_testing relight_warnings)

relight_test(storage_sqlite_scene_store_test sqlite_scene_store_test.cc
  LIBS relight_storage_testing PkgConfig::XXHASH_TEST)
relight_test(storage_chunked_stream_test chunked_stream_test.cc LIBS relight_storage_testing)
relight_test(storage_crash_test crash_test.cc LIBS relight_storage_testing)
target_compile_definitions(storage_crash_test PRIVATE
  RELIGHT_CRASH_WRITER="$<TARGET_FILE:storage_crash_writer>")
add_dependencies(storage_crash_test storage_crash_writer)
