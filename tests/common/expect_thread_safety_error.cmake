# Run by ctest (common_thread_safety_analysis_is_live): builds the target
# relight_thread_safety_violation, which must FAIL to compile with both
# thread-safety diagnostics as errors. Passing needs all three: a non-zero
# exit, and each diagnostic in the output with "error:" (not a warning), so
# a missing -Wthread-safety, a missing -Werror, or a file that fails for some
# other reason all fail the test.
# Inputs: -DBUILD_DIR=<cmake build dir> -DTARGET=<target name>
execute_process(
  COMMAND ${CMAKE_COMMAND} --build ${BUILD_DIR} --target ${TARGET}
  RESULT_VARIABLE rc
  OUTPUT_VARIABLE out
  ERROR_VARIABLE out)
set(expected
  "error: writing variable 'count_' requires holding mutex 'mu_'"
  "error: calling function 'BumpLocked' requires holding mutex 'mu_'")
if(rc EQUAL 0)
  message(FATAL_ERROR "${TARGET} compiled, but it must not: the thread-safety "
                      "analysis is off or not an error.\n${out}")
endif()
foreach(e IN LISTS expected)
  string(FIND "${out}" "${e}" at)
  if(at EQUAL -1)
    message(FATAL_ERROR "${TARGET} failed without the diagnostic \"${e}\":\n${out}")
  endif()
endforeach()
message(STATUS "${TARGET} was rejected with both thread-safety errors, as it must be")
