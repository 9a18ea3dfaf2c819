# The browser page (docs/web.md): JavaScript built from the pinned npm
# packages of package-lock.json (npm ci, into client/web/node_modules, which
# git ignores), the relight.v1 messages generated from proto/ by
# protoc-gen-es, bundled by esbuild into ${CMAKE_BINARY_DIR}/web, the folder
# to give relightd as --http-root. The build needs the npm registry only
# when package-lock.json changes (or on a fresh clone).
find_program(RELIGHT_NODE node)
find_program(RELIGHT_NPM npm)
if(NOT RELIGHT_NODE OR NOT RELIGHT_NPM)
  message(FATAL_ERROR
    "RELIGHT_WEB is ON but Node.js 20 or later with npm was not found: the page's build and "
    "its tests need them (deploy/install-deps.sh installs them; or configure with -DRELIGHT_WEB=OFF)")
endif()

set(web_src ${CMAKE_CURRENT_SOURCE_DIR})
set(RELIGHT_WEB_ROOT ${CMAKE_BINARY_DIR}/web CACHE INTERNAL "the built page (relightd --http-root)")
set(npm_stamp ${CMAKE_CURRENT_BINARY_DIR}/npm-ci.stamp)

add_custom_command(
  OUTPUT ${npm_stamp}
  COMMAND ${RELIGHT_NPM} ci --no-audit --no-fund --loglevel=error
  COMMAND ${CMAKE_COMMAND} -E touch ${npm_stamp}
  WORKING_DIRECTORY ${web_src}
  DEPENDS ${web_src}/package.json ${web_src}/package-lock.json
  COMMENT "npm ci: the page's pinned packages (client/web/package-lock.json)")

file(GLOB_RECURSE web_sources CONFIGURE_DEPENDS ${web_src}/src/*.js)
add_custom_command(
  OUTPUT ${RELIGHT_WEB_ROOT}/app.js ${RELIGHT_WEB_ROOT}/index.html ${RELIGHT_WEB_ROOT}/style.css
  COMMAND ${RELIGHT_NODE} ${web_src}/build.mjs --protoc $<TARGET_FILE:protobuf::protoc>
          --proto-dir ${PROJECT_SOURCE_DIR}/proto --out ${RELIGHT_WEB_ROOT}
  DEPENDS ${npm_stamp} ${web_sources} ${web_src}/build.mjs ${web_src}/index.html
          ${web_src}/style.css ${PROJECT_SOURCE_DIR}/proto/relight/v1/relight.proto
  COMMENT "Building the web page into ${RELIGHT_WEB_ROOT} (protoc-gen-es, esbuild)")
add_custom_target(relight_web_page ALL DEPENDS ${RELIGHT_WEB_ROOT}/app.js)
