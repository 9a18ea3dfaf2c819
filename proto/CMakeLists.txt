# relight_proto: the generated Protobuf and gRPC code of relight.v1, its own
# target so nothing else is compiled with the generated code's warnings.
find_program(GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)

set(api_proto ${CMAKE_CURRENT_SOURCE_DIR}/relight/v1/relight.proto)
set(stored_proto ${CMAKE_CURRENT_SOURCE_DIR}/relight/internal/stored.proto)
set(gen_dir ${CMAKE_CURRENT_BINARY_DIR}/gen)
set(gen_files
  ${gen_dir}/relight/v1/relight.pb.cc ${gen_dir}/relight/v1/relight.pb.h
  ${gen_dir}/relight/v1/relight.grpc.pb.cc ${gen_dir}/relight/v1/relight.grpc.pb.h
  ${gen_dir}/relight/internal/stored.pb.cc ${gen_dir}/relight/internal/stored.pb.h)
add_custom_command(
  OUTPUT ${gen_files}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${gen_dir}
  COMMAND protobuf::protoc
    --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
    --cpp_out=${gen_dir}
    --grpc_out=${gen_dir}
    --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN}
    ${api_proto}
  COMMAND protobuf::protoc
    --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
    --cpp_out=${gen_dir}
    ${stored_proto}
  DEPENDS ${api_proto} ${stored_proto}
  COMMENT "Generating relight.v1 Protobuf and gRPC code")

add_library(relight_proto ${gen_files})
target_include_directories(relight_proto SYSTEM PUBLIC ${gen_dir})
target_link_libraries(relight_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
