#!/usr/bin/env bash
# Installs dependencies, checks the formatting (deploy/check-format.sh), builds
# with g++ and warnings as errors, runs the whole test suite; then does the
# same in a clang AddressSanitizer + UBSan build, whose warnings include
# -Wthread-safety (the lock annotations are checked there: GCC has no such
# analysis).
# Exit status is non-zero if the format check, a build or a test fails. CI
# runs this (.ci/run).
# RELIGHT_SKIP_SANITIZE=1 skips the sanitizer pass (for a quick local loop).
set -euo pipefail
cd "$(dirname "$0")/.."
./deploy/install-deps.sh
start=$(date +%s)
./deploy/check-format.sh

# Line tables only (-g1): CI needs backtraces, not a debugger's view of
# locals, and full -g made this build 1.4x slower (223 s against 159 s on the
# 2-core VM, 2026-12-24).
./deploy/build.sh build-ci -DRELIGHT_WERROR=ON "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O2 -g1 -DNDEBUG"
(cd build-ci && ctest --output-on-failure -j "$(nproc)" --timeout 600)

if [[ "${RELIGHT_SKIP_SANITIZE:-0}" != "1" ]]; then
  # -O1 with line tables, as the sanitizers' own documentation advises: at
  # -O0 the instrumented suite ran 3.3x longer (204 s against 62 s) for a
  # build 68 s shorter (2-core VM, 2026-12-24). Assertions stay on (Debug).
  ./deploy/build.sh build-clang -DCMAKE_CXX_COMPILER=clang++ -DRELIGHT_WERROR=ON \
    -DRELIGHT_SANITIZE=ON -DCMAKE_BUILD_TYPE=Debug "-DCMAKE_CXX_FLAGS_DEBUG=-O1 -gline-tables-only"
  # detect_leaks: OpenBLAS keeps its thread pool's buffers until exit.
  export ASAN_OPTIONS=detect_leaks=0:abort_on_error=1
  export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
  (cd build-clang && ctest --output-on-failure -j "$(nproc)" --timeout 900)
fi
echo "run-tests: all green in $(( $(date +%s) - start )) s"
