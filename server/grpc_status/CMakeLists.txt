# relight::Status <-> grpc::Status, linked by both the service and the client
# library (neither includes the other's headers).
add_library(relight_grpc_status grpc_status.cc)
target_include_directories(relight_grpc_status PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(relight_grpc_status PUBLIC relight_common gRPC::grpc++
                      PRIVATE relight_warnings)
