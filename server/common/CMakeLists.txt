add_library(relight_common check.cc log.cc status.cc vec3.cc)
target_include_directories(relight_common PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(relight_common PRIVATE relight_warnings)
