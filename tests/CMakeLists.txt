find_package(GTest REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)

# Test support: synthetic systems and the iterative baselines (used by the
# tests and by relight-bench).
add_library(relight_testing
  support/iterative_solvers.cc
  support/synthetic_system.cc
)
target_include_directories(relight_testing PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(relight_testing
  PUBLIC relight_engine
  PRIVATE PkgConfig::OPENBLAS relight_warnings)

function(relight_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE relight_testing relight_engine GTest::gtest_main
                        Eigen3::Eigen PkgConfig::OPENBLAS PkgConfig::LAPACKE relight_warnings)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endfunction()

include(GoogleTest)
relight_test(common_status_test common/status_test.cc)
relight_test(engine_rfp_cholesky_test engine/rfp_cholesky_test.cc)
relight_test(engine_radiosity_system_test engine/radiosity_system_test.cc)
relight_test(engine_iterative_solvers_test engine/iterative_solvers_test.cc)

add_subdirectory(bench)
