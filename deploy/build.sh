#!/usr/bin/env bash
# Configures and builds relight. Usage: deploy/build.sh BUILD_DIR [cmake options...]
# Example: deploy/build.sh build-asan -DRELIGHT_SANITIZE=ON
set -euo pipefail
cd "$(dirname "$0")/.."
build_dir=${1:-build}
shift || true
# Two cores here: one compile job per core; more only thrashes memory.
jobs=${RELIGHT_BUILD_JOBS:-$(nproc)}
cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo "$@" >/dev/null
cmake --build "$build_dir" -j "$jobs"
