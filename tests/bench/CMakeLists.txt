add_executable(relight-bench relight_bench.cc machine.cc solver_figures.cc cornell_section.cc
               storage_section.cc lighting_section.cc baselines_section.cc contact_section.cc)
target_link_libraries(relight-bench PRIVATE relight_testing relight_engine PkgConfig::OPENBLAS
                      PkgConfig::LAPACKE relight_storage relight_record relight_service
                      relight_client relight_warnings)

# The serving benchmark: a C++ client over loopback against relightd.
add_executable(relight-load relight_load.cc grpc_echo.cc)
target_link_libraries(relight-load PRIVATE relight_client relight_cli_core relight_service relight_warnings)
