find_package(GTest REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
include(GoogleTest)

# Test support: synthetic systems and the iterative baselines (used by the
# tests and by relight-bench).
add_library(relight_testing
  support/iterative_solvers.cc
  support/synthetic_system.cc
  support/temp_dir.cc
)
target_include_directories(relight_testing PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(relight_testing
  PUBLIC relight_engine
  PRIVATE PkgConfig::OPENBLAS relight_warnings)

# relight_test(NAME SOURCES... [LIBS libs...] [PROPERTIES name value...]): one
# GoogleTest binary, each test case registered with CTest (with PROPERTIES,
# e.g. TIMEOUT, set on every case).
function(relight_test name)
  cmake_parse_arguments(ARG "" "" "LIBS;PROPERTIES" ${ARGN})
  add_executable(${name} ${ARG_UNPARSED_ARGUMENTS})
  target_link_libraries(${name} PRIVATE relight_testing relight_engine GTest::gtest_main
                        Eigen3::Eigen PkgConfig::OPENBLAS PkgConfig::LAPACKE relight_warnings
                        ${ARG_LIBS})
  if(ARG_PROPERTIES)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES ${ARG_PROPERTIES})
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
  endif()
endfunction()

add_subdirectory(common)
add_subdirectory(engine)
add_subdirectory(storage)
add_subdirectory(record)
add_subdirectory(service)
add_subdirectory(web)
add_subdirectory(client)
add_subdirectory(faults)
add_subdirectory(bench)
add_subdirectory(robustness)
add_subdirectory(fuzz)
add_subdirectory(mpi)
