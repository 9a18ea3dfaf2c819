add_library(relightd_config config.cc)
target_include_directories(relightd_config PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(relightd_config PUBLIC relight_service relight_web PRIVATE relight_warnings)

add_executable(relightd main.cc)
target_link_libraries(relightd PRIVATE relightd_config relight_service relight_warnings)
