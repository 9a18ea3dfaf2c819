# The gRPC service: handlers, scene registry and pipeline, batching.
find_package(Boost 1.74 REQUIRED)
add_library(relight_service
  relight_plan.cc
  relight_service.cc
  scene_manager.cc
  combine.cc
  served_calculations.cc
  served_layout.cc
  served_scene.cc
  server.cc
  solve_batcher.cc
  upload_assembler.cc
)
target_include_directories(relight_service PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(relight_service
  PUBLIC relight_engine relight_record relight_storage relight_proto relight_grpc_status
         gRPC::grpc++ gRPC::grpc++_reflection
         Boost::headers Threads::Threads
  PRIVATE relight_warnings)
