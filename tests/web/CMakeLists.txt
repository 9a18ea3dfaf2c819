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
#
# The page in headless Chromium (tests/web/page_test.mjs): Playwright from
# client/web's pinned packages, the system browser, a real relightd and CLI.
# RELIGHT_NODE and RELIGHT_WEB_ROOT come from client/web/CMakeLists.txt.
if(RELIGHT_WEB)
  add_test(NAME web_import COMMAND ${RELIGHT_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/import_test.mjs)
  set_tests_properties(web_import PROPERTIES
    ENVIRONMENT "RELIGHT_WEB_PB=${CMAKE_BINARY_DIR}/web-gen/relight/v1/relight_pb.js")

  find_program(RELIGHT_CHROMIUM chromium PATHS /usr/bin REQUIRED)
  add_test(NAME web_page
           COMMAND ${RELIGHT_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/page_test.mjs
                   --relightd $<TARGET_FILE:relightd> --relight $<TARGET_FILE:relight>
                   --root ${RELIGHT_WEB_ROOT} --modules ${PROJECT_SOURCE_DIR}/client/web
                   --artifacts ${CMAKE_BINARY_DIR}/test-artifacts --chromium ${RELIGHT_CHROMIUM})
  set_tests_properties(web_page PROPERTIES TIMEOUT 300 LABELS browser)
endif()
