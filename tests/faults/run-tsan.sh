#!/usr/bin/env bash
# Builds relight with ThreadSanitizer (RELIGHT_TSAN=ON) in build-tsan and runs
# every test CTest registers in the given test folders under it (default:
# tests/storage, the SQLite store with racing readers and writers, and
# tests/service, the in-process and TCP service tests, the relightd config
# tests and the Python client against a TSan relightd). A data race or
# lock-order inversion fails the run (halt_on_error). Not part of
# deploy/run-tests.sh.
#
# Known limitation (docs/robustness.md, "Faults"): Debian's gRPC, Abseil and
# Protobuf are not built with TSan, and gRPC hands a call between its
# threads under absl::Mutex (a futex TSan cannot see). Every such handoff
# (a reactor made on one gRPC thread and called back on another, a message
# parsed on one and read on another, memory gRPC frees and reuses) is then
# reported as a race, so tests/service does not pass here; a clean service
# run needs gRPC, Abseil and Protobuf built with -fsanitize=thread.
#
#   tests/faults/run-tsan.sh
#   RELIGHT_TSAN_DIRS="tests/storage" tests/faults/run-tsan.sh
#   RELIGHT_TSAN_DIRS="tests/service tests/faults" tests/faults/run-tsan.sh
#
# Dependencies as for deploy/run-tests.sh (deploy/install-deps.sh).
set -euo pipefail
cd "$(dirname "$0")/../.."
build_dir=${RELIGHT_TSAN_BUILD_DIR:-build-tsan}
dirs=${RELIGHT_TSAN_DIRS:-tests/storage tests/service}
jobs=${RELIGHT_BUILD_JOBS:-$(nproc)}
start=$(date +%s)

cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DRELIGHT_WERROR=ON \
      -DRELIGHT_TSAN=ON >/dev/null
targets=()
for d in $dirs; do
  case $d in
    tests/storage) targets+=(storage_sqlite_scene_store_test storage_chunked_stream_test storage_crash_test
                              storage_crash_writer) ;;
    tests/service) targets+=(relightd service_test service_config_test) ;;
    tests/faults) targets+=(relightd faults_crash_restart_test faults_disk_full_test faults_client_faults_test) ;;
    *) echo "run-tsan: unknown test folder $d" >&2; exit 2 ;;
  esac
done
cmake --build "$build_dir" -j "$jobs" --target "${targets[@]}"
built=$(date +%s)

# tests/faults/tsan.supp: races entirely inside uninstrumented libraries.
export TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1 history_size=4 suppressions=$PWD/tests/faults/tsan.supp ${TSAN_OPTIONS:-}"
status=0
for d in $dirs; do
  (cd "$build_dir/$d" && ctest --output-on-failure -j "$jobs" --timeout 900) || status=1
done
echo "run-tsan: build $((built - start)) s, tests $(( $(date +%s) - built )) s, status $status"
exit $status
