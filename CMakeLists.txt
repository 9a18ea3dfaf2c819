cmake_minimum_required(VERSION 3.25)
project(relight VERSION 0.1.0 LANGUAGES CXX)

# relight: a relighting server. One library per folder; the table of folders
# and libraries, and of the options below, is in docs/architecture.md.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(RELIGHT_WERROR "Treat compiler warnings as errors (CI turns this on)" OFF)
option(RELIGHT_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(RELIGHT_TSAN "Build with ThreadSanitizer (tests/faults/run-tsan.sh; not with RELIGHT_SANITIZE)" OFF)
option(RELIGHT_NATIVE "Tune for the build machine's CPU (-march=native); off by default: binaries stay portable and the heavy kernels are OpenBLAS's, which pick the CPU at run time" OFF)
option(RELIGHT_BUILD_TESTS "Build the tests and the benchmark" ON)
option(RELIGHT_WEB "Build the browser page (client/web/: Node.js and npm; npm ci fetches its pinned packages on the first build) and test it in headless Chromium" ON)
option(RELIGHT_FUZZ "Build the libFuzzer targets in tests/fuzz (clang only; instruments everything for coverage, with ASan + UBSan)" OFF)

# Warnings for our own targets only (generated and third-party code is exempt).
add_library(relight_warnings INTERFACE)
target_compile_options(relight_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow
                       -Wnon-virtual-dtor -Wcast-align -Wunused -Woverloaded-virtual
                       -Wimplicit-fallthrough)
# Not -Wnull-dereference: GCC 12 reports false positives inside Boost.Asio's
# inlined headers.
# -Wthread-safety: clang checks the GUARDED_BY/REQUIRES annotations of
# server/common/thread_annotations.h (GCC has no such analysis; the macros are
# no-ops there). CI's sanitizer build uses clang, so it runs the analysis.
if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  target_compile_options(relight_warnings INTERFACE -Wthread-safety)
endif()
if(RELIGHT_WERROR)
  target_compile_options(relight_warnings INTERFACE -Werror)
endif()

if(RELIGHT_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
if(RELIGHT_TSAN)
  if(RELIGHT_SANITIZE)
    message(FATAL_ERROR "RELIGHT_TSAN and RELIGHT_SANITIZE cannot be combined (TSan excludes ASan)")
  endif()
  # -Wno-tsan: Boost.Asio's fenced blocks use std::atomic_thread_fence, which
  # TSan does not model (GCC warns); Asio's scheduler also hands handlers
  # over under a pthread mutex, which TSan does see.
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer -Wno-tsan)
  add_link_options(-fsanitize=thread)
endif()
if(RELIGHT_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "RELIGHT_FUZZ needs clang (e.g. -DCMAKE_CXX_COMPILER=clang++), not ${CMAKE_CXX_COMPILER_ID}")
  endif()
  if(RELIGHT_SANITIZE OR RELIGHT_TSAN)
    message(FATAL_ERROR "RELIGHT_FUZZ already builds with ASan + UBSan; leave RELIGHT_SANITIZE and RELIGHT_TSAN off")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=all
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
if(RELIGHT_NATIVE)
  add_compile_options(-march=native)
endif()

find_package(PkgConfig REQUIRED)
pkg_check_modules(OPENBLAS REQUIRED IMPORTED_TARGET openblas)
pkg_check_modules(LAPACKE REQUIRED IMPORTED_TARGET lapacke)
find_package(Threads REQUIRED)
find_package(Protobuf REQUIRED)
# Needs protobuf-compiler-grpc installed: gRPC's config checks for its plugins.
find_package(gRPC CONFIG REQUIRED)

add_subdirectory(proto)
add_subdirectory(server)
add_subdirectory(storage)
add_subdirectory(client)

if(RELIGHT_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
