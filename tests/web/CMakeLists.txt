# The gRPC-Web wire format (server/web/grpc_web.h); the HTTP port itself is
# tested against a real relightd by tests/service/grpc_web_test.py.
relight_test(web_grpc_web_test grpc_web_test.cc LIBS relight_web)

# The page's importers (client/web/src/import/: OBJ + MTL, layouts, the
# UploadScene stream), plain JavaScript run by Node against the C++ client's
# behaviour. With the page built (RELIGHT_WEB), Node is required, and the
# test also serializes the requests with the page's protobuf-es and the
# relight_pb.js its build generates (client/web/build.mjs writes it to
# web-gen/ beside the page's folder) and compares them with the C++ client's
# bytes.
if(RELIGHT_WEB)
  find_program(RELIGHT_NODE node)
  if(NOT RELIGHT_NODE)
    message(FATAL_ERROR
      "RELIGHT_WEB is ON but Node.js (node) was not found: the page's build and its test "
      "web_import need Node.js 20 or later (install it, or configure with -DRELIGHT_WEB=OFF)")
  endif()
  add_test(NAME web_import COMMAND ${RELIGHT_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/import_test.mjs)
  set_tests_properties(web_import PROPERTIES
    ENVIRONMENT "RELIGHT_WEB_PB=${CMAKE_BINARY_DIR}/web-gen/relight/v1/relight_pb.js")
endif()
