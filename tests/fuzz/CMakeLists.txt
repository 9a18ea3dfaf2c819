# Fuzz targets (docs/robustness.md, "Fuzzing"). Every build compiles each
# target's LLVMFuzzerTestOneInput with a small main() that replays the
# committed corpus under CTest; with RELIGHT_FUZZ (clang only) the same entry
# points are also linked with libFuzzer as relight_fuzz_upload,
# relight_fuzz_request and relight_fuzz_photometry (tests/fuzz/run-fuzz.sh).
add_library(relight_fuzz_support fuzz_support.cc)
target_include_directories(relight_fuzz_support PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(relight_fuzz_support PUBLIC relight_service PRIVATE relight_warnings)

add_executable(relight_fuzz_seeds make_seeds.cc)
target_link_libraries(relight_fuzz_seeds PRIVATE relight_fuzz_support relight_warnings)

# relight_fuzz_photometry needs only the engine (the photometric parsers).
foreach(target upload request photometry)
  if(target STREQUAL "photometry")
    set(lib relight_engine)
  else()
    set(lib relight_fuzz_support)
  endif()
  add_executable(relight_fuzz_${target}_replay fuzz_${target}.cc replay_main.cc)
  target_link_libraries(relight_fuzz_${target}_replay PRIVATE ${lib} relight_warnings)
  add_test(NAME fuzz_${target}_corpus_replay
           COMMAND relight_fuzz_${target}_replay ${CMAKE_CURRENT_SOURCE_DIR}/corpus/relight_fuzz_${target})
  set_tests_properties(fuzz_${target}_corpus_replay PROPERTIES TIMEOUT 120)
  if(RELIGHT_FUZZ)
    add_executable(relight_fuzz_${target} fuzz_${target}.cc)
    target_link_libraries(relight_fuzz_${target} PRIVATE ${lib} relight_warnings)
    target_link_options(relight_fuzz_${target} PRIVATE -fsanitize=fuzzer)
  endif()
endforeach()
