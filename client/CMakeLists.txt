# relight_client: the C++ client library (no engine dependency: thin clients
# link only gRPC and the generated API). scene_import.cc: OBJ + MTL import
# through tinyobjloader (the double-precision build, linked privately: its
# header and TINYOBJLOADER_USE_DOUBLE stay out of our public headers).
# layout_file.cc: luminaire layout CSVs (photometric files read as text).
# points_file.cc: calculation-point CSVs and their content-addressed names
# (XXH3-64, the hash the engine's content hash uses).
find_package(tinyobjloader CONFIG REQUIRED)
pkg_check_modules(CLIENT_XXHASH REQUIRED IMPORTED_TARGET libxxhash)
add_library(relight_client client.cc layout_file.cc points_file.cc scene_import.cc)
target_include_directories(relight_client PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(relight_client PUBLIC relight_proto relight_common gRPC::grpc++
                      PRIVATE relight_grpc_status tinyobjloader::tinyobjloader_double
                              PkgConfig::CLIENT_XXHASH relight_warnings)

# relight_render: client-side pictures of relit patches (Embree primary rays
# through the engine's EmbreeScene, PNG through libpng) and false-colour
# illuminance plots of calculation grids (illuminance_plot.cc: colour map,
# bitmap font, isolux contours, legend, overlays on a render). Tools that
# draw results link it; the thin client library above does not.
find_package(PNG REQUIRED)
add_library(relight_render render.cc illuminance_plot.cc)
target_include_directories(relight_render PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(relight_render PUBLIC relight_client PRIVATE relight_engine PNG::PNG relight_warnings)

add_subdirectory(cli)
if(RELIGHT_WEB)
  add_subdirectory(web)
endif()
