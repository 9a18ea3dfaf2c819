relight_test(common_status_test status_test.cc)
relight_test(common_check_test check_test.cc)
relight_test(common_mutex_test mutex_test.cc)

# The thread-safety analysis is live: with clang, a translation unit that
# breaks a GUARDED_BY and a REQUIRES must fail to compile with our warning
# flags (see thread_safety_violation.cc). GCC has no such analysis. Only under
# RELIGHT_WERROR, where the diagnostics are errors (as in CI's clang build).
if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang" AND RELIGHT_WERROR)
  add_library(relight_thread_safety_violation OBJECT EXCLUDE_FROM_ALL
              thread_safety_violation.cc)
  target_include_directories(relight_thread_safety_violation PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(relight_thread_safety_violation PRIVATE relight_warnings)
  add_test(NAME common_thread_safety_analysis_is_live
           COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR}
                   -DTARGET=relight_thread_safety_violation
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_thread_safety_error.cmake)
endif()
