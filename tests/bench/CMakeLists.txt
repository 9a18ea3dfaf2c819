add_executable(relight-bench relight_bench.cc machine.cc)
target_link_libraries(relight-bench PRIVATE relight_testing relight_engine PkgConfig::OPENBLAS
                      PkgConfig::LAPACKE relight_warnings)
