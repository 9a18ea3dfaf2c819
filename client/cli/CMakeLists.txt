# The `relight` command-line tool. relight_cli_core holds everything but
# main() so tests can drive the commands in-process too.
set(CORNELL_BOX_SOURCE ${PROJECT_SOURCE_DIR}/server/engine/data/cornell_box.scene)
file(READ ${CORNELL_BOX_SOURCE} CORNELL_BOX_TEXT)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CORNELL_BOX_SOURCE})
configure_file(builtin_scenes.cc.in ${CMAKE_CURRENT_BINARY_DIR}/builtin_scenes.cc @ONLY)

add_library(relight_cli_core
  args.cc
  calculations.cc
  commands.cc
  emission.cc
  luminaires.cc
  progress.cc
  results.cc
  scene_source.cc
  ${CMAKE_CURRENT_BINARY_DIR}/builtin_scenes.cc
)
target_include_directories(relight_cli_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(relight_cli_core
  PUBLIC relight_client relight_render relight_engine
  PRIVATE relight_warnings)

add_executable(relight main.cc)
target_link_libraries(relight PRIVATE relight_cli_core relight_warnings)
