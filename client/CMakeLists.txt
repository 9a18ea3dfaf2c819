# relight_client: the C++ client library (no engine dependency: thin clients
# link only gRPC and the generated API).
add_library(relight_client client.cc)
target_include_directories(relight_client PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(relight_client PUBLIC relight_proto relight_common gRPC::grpc++
                      PRIVATE relight_warnings)
