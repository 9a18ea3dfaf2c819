#!/usr/bin/env bash
# Installs dependencies, builds relight in release mode and runs its main job.
# Until the relighting server exists this is the engine benchmark's quick mode:
# it factors synthetic room-like systems, relights them, and prints the table
# (solve times, ratios to the machine's SGEMM peak and memory bandwidth, and
# to the iterative solvers).
set -euo pipefail
cd "$(dirname "$0")/.."
./deploy/install-deps.sh
./deploy/build.sh build -DCMAKE_BUILD_TYPE=Release
exec ./build/tests/bench/relight-bench --quick "$@"
