# Fault tests against a real relightd process (docs/robustness.md, "Faults"):
# kill -9 during factorization and during the factor write, a corrupted
# stored chunk, a full disk, client disconnects, a client that never reads.

# Runs a program with RLIMIT_FSIZE set and SIGXFSZ ignored (disk-full tests).
add_executable(relight_fault_launcher fault_launcher.cc)
target_link_libraries(relight_fault_launcher PRIVATE relight_warnings)

add_library(relight_fault_testing relightd_process.cc fault_test_util.cc)
target_include_directories(relight_fault_testing PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(relight_fault_testing PUBLIC relight_service_testing relight_client
                      PRIVATE relight_warnings)
target_compile_definitions(relight_fault_testing PRIVATE
  RELIGHTD_PATH="$<TARGET_FILE:relightd>"
  RELIGHT_FAULT_LAUNCHER="$<TARGET_FILE:relight_fault_launcher>")
add_dependencies(relight_fault_testing relightd relight_fault_launcher)

# Each case takes 5-25 s in a release build on 2 shared cores (several
# factorizations and server restarts); the limits leave room for a loaded
# machine and for the sanitizer builds (our code at -O0).
if(RELIGHT_SANITIZE OR RELIGHT_TSAN)
  set(fault_timeout 900)
else()
  set(fault_timeout 300)
endif()
find_package(SQLite3 REQUIRED)
foreach(t crash_restart disk_full client_faults)
  relight_test(faults_${t}_test ${t}_test.cc LIBS relight_fault_testing SQLite::SQLite3
               PROPERTIES TIMEOUT ${fault_timeout})
endforeach()
