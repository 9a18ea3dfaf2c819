# Test-only stubs for the standard health service. (Reflection's messages are
# already registered by libgrpc++_reflection, so the test speaks to it with a
# generic stub instead.)
set(gen ${CMAKE_CURRENT_BINARY_DIR}/gen)
set(test_protos health)
set(test_proto_files)
foreach(p ${test_protos})
  list(APPEND test_proto_files ${gen}/${p}.pb.cc ${gen}/${p}.grpc.pb.cc)
endforeach()
add_custom_command(
  OUTPUT ${test_proto_files}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${gen}
  COMMAND protobuf::protoc --proto_path=${CMAKE_CURRENT_SOURCE_DIR}/protos --cpp_out=${gen}
          --grpc_out=${gen} --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN}
          ${CMAKE_CURRENT_SOURCE_DIR}/protos/health.proto
  DEPENDS protos/health.proto)
add_library(relight_test_protos ${test_proto_files})
target_include_directories(relight_test_protos SYSTEM PUBLIC ${gen})
target_link_libraries(relight_test_protos PUBLIC protobuf::libprotobuf gRPC::grpc++)

add_library(relight_service_testing service_fixture.cc lighting_scenes.cc)
target_include_directories(relight_service_testing PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(relight_service_testing PUBLIC relight_service relight_client relight_testing GTest::gtest
                      PRIVATE relight_warnings)

find_package(SQLite3 REQUIRED)
relight_test(service_test service_test.cc
             LIBS relight_service_testing relight_test_protos SQLite::SQLite3)

# A client that is not C++: Debian's python3-grpcio against a relightd process.
add_test(NAME service_python_client
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/python_client_test.py
                 --relightd $<TARGET_FILE:relightd>
                 --proto-dir ${PROJECT_SOURCE_DIR}/proto
                 --grpc-python-plugin /usr/bin/grpc_python_plugin)
set_tests_properties(service_python_client PROPERTIES TIMEOUT 120)

# Issue #16: a second relightd on a taken port exits non-zero, the first serves on.
add_test(NAME service_taken_port
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/taken_port_test.py
                 --relightd $<TARGET_FILE:relightd>)
set_tests_properties(service_taken_port PROPERTIES TIMEOUT 120)

relight_test(service_combine_test combine_test.cc LIBS relight_service)
add_test(NAME service_combine_baseline_cpu COMMAND service_combine_test)
set_tests_properties(service_combine_baseline_cpu PROPERTIES ENVIRONMENT RELIGHT_CPU_BASELINE=1)
relight_test(service_config_test config_test.cc LIBS relightd_config relight_service_testing)
relight_test(service_lighting_test lighting_test.cc LIBS relight_service_testing)
relight_test(service_calculations_test calculations_test.cc LIBS relight_service_testing)
# Calculation objects again on the baseline kernels (SSE combination, GEMM
# gather), as on a CPU without AVX2.
add_test(NAME service_calculations_baseline_cpu COMMAND service_calculations_test)
set_tests_properties(service_calculations_baseline_cpu PROPERTIES ENVIRONMENT RELIGHT_CPU_BASELINE=1)

# Issue #17: the gRPC-Web port (--http-listen), spoken with http.client.
add_test(NAME service_grpc_web
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/grpc_web_test.py
                 --relightd $<TARGET_FILE:relightd>
                 --proto-dir ${PROJECT_SOURCE_DIR}/proto
                 --grpc-python-plugin /usr/bin/grpc_python_plugin)
set_tests_properties(service_grpc_web PROPERTIES TIMEOUT 120)
