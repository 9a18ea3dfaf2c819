relight_test(client_scene_import_test scene_import_test.cc LIBS relight_client GTest::gmock)
target_compile_definitions(client_scene_import_test PRIVATE
  RELIGHT_CLIENT_TEST_DATA="${CMAKE_CURRENT_SOURCE_DIR}/data")
relight_test(client_layout_file_test layout_file_test.cc LIBS relight_client)
relight_test(client_points_file_test points_file_test.cc LIBS relight_client)
relight_test(client_illuminance_plot_test illuminance_plot_test.cc LIBS relight_render)

# The relight CLI end to end against a relightd process on loopback.
add_test(NAME client_cli_e2e
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/cli_e2e_test.py
                 --relight $<TARGET_FILE:relight> --relightd $<TARGET_FILE:relightd>
                 --data ${CMAKE_CURRENT_SOURCE_DIR}/data)
set_tests_properties(client_cli_e2e PROPERTIES TIMEOUT 300)

relight_test(client_cli_test cli_test.cc LIBS relight_cli_core)
# The calculation commands in-process against a fake Relight service.
relight_test(client_cli_calculations_test cli_calculations_test.cc LIBS relight_cli_core)
