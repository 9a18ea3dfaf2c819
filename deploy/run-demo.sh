#!/usr/bin/env bash
# Installs dependencies, builds relight in release mode and runs its main job
# on the embedded default: relightd on loopback (127.0.0.1:50051) with the
# SQLite cache ./relight.db, then `relight demo`: it uploads the built-in
# Cornell box, shows the factorization progress, relights it (full light,
# dimmed, warm, cool) and writes the pictures to ./relight-demo/*.png;
# finally the server is stopped with SIGTERM (graceful shutdown). A second
# run is a cache hit.
# Extra arguments go to `relight demo` (e.g. --patches 8000 --width 1024).
set -euo pipefail
cd "$(dirname "$0")/.."
./deploy/install-deps.sh
./deploy/build.sh build -DCMAKE_BUILD_TYPE=Release

port=${RELIGHT_DEMO_PORT:-50051}
./build/server/relightd/relightd --listen="127.0.0.1:${port}" --db=./relight.db &
server=$!
trap 'kill -TERM "$server" 2>/dev/null || true; wait "$server" 2>/dev/null || true' EXIT
# Wait until the port answers (the server logs "listening on ...").
for _ in $(seq 1 100); do
  if (exec 3<>"/dev/tcp/127.0.0.1/${port}") 2>/dev/null; then break; fi
  sleep 0.1
done
./build/client/cli/relight --server "127.0.0.1:${port}" demo --out-dir ./relight-demo "$@"
kill -TERM "$server"
wait "$server"
trap - EXIT
echo "run-demo: images in ./relight-demo/; relightd stopped cleanly; cache kept in ./relight.db"
