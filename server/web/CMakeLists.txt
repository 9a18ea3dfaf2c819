# relightd's optional HTTP/1.1 port: gRPC-Web over the in-process channel,
# static files, CORS (docs/web.md). Boost.Beast is header-only.
find_package(Boost 1.74 REQUIRED)
add_library(relight_web grpc_web.cc http_server.cc)
target_include_directories(relight_web PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(relight_web
  PUBLIC relight_common relight_proto gRPC::grpc++ Boost::headers Threads::Threads
  PRIVATE relight_warnings)
