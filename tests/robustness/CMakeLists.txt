# Bad-input tests (docs/robustness.md, "Bad input"): every row of the table
# is a test here, over the in-process channel and TCP.
find_package(SQLite3 REQUIRED)
add_library(relight_robustness_testing robustness_fixture.cc)
target_link_libraries(relight_robustness_testing
  PUBLIC relight_service_testing
  PRIVATE SQLite::SQLite3 relight_warnings)
relight_test(robustness_test bad_upload_test.cc bad_request_test.cc garbage_bytes_test.cc
             LIBS relight_robustness_testing)
