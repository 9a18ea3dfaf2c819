#!/usr/bin/env bash
# Installs dependencies, builds relight in release mode and runs its main job
# on the embedded default: relightd on loopback (gRPC 127.0.0.1:50051, the
# page and gRPC-Web on http://127.0.0.1:8080) with the SQLite cache
# ./relight.db, then `relight demo`: it uploads the built-in Cornell box,
# shows the factorization progress, relights it (full light, dimmed, warm,
# cool) and writes the pictures to ./relight-demo/*.png; then it adds a work
# plane ("desk", 0.4 m) and prints the page's URL, which opens the lit box
# in a browser, and keeps relightd running until Ctrl-C (graceful shutdown).
# RELIGHT_DEMO_EXIT=1 stops it at once after the pictures instead (for
# scripts). A second run is a cache hit.
# Ports: RELIGHT_DEMO_PORT (gRPC, 50051), RELIGHT_DEMO_HTTP_PORT (8080).
# Extra arguments go to `relight demo` (e.g. --patches 8000 --width 1024).
set -euo pipefail
cd "$(dirname "$0")/.."
./deploy/install-deps.sh
./deploy/build.sh build -DCMAKE_BUILD_TYPE=Release

port=${RELIGHT_DEMO_PORT:-50051}
http_port=${RELIGHT_DEMO_HTTP_PORT:-8080}
./build/server/relightd/relightd --listen="127.0.0.1:${port}" --db=./relight.db \
  --http-listen="127.0.0.1:${http_port}" --http-root=./build/web &
server=$!
trap 'kill -TERM "$server" 2>/dev/null || true; wait "$server" 2>/dev/null || true' EXIT
# Wait until the port answers (the server logs "listening on ...").
for _ in $(seq 1 100); do
  if (exec 3<>"/dev/tcp/127.0.0.1/${port}") 2>/dev/null; then break; fi
  sleep 0.1
done
relight=(./build/client/cli/relight --server "127.0.0.1:${port}")
id=$("${relight[@]}" demo --out-dir ./relight-demo "$@" | tail -n 1)
"${relight[@]}" grid "$id" add --workplane 0.4 --up y --spacing 0.05 --name desk >/dev/null
echo "run-demo: images in ./relight-demo/; cache in ./relight.db"
if [[ "${RELIGHT_DEMO_EXIT:-0}" == "1" ]]; then
  kill -TERM "$server"
  wait "$server"
  trap - EXIT
  echo "run-demo: relightd stopped cleanly (RELIGHT_DEMO_EXIT=1)"
  exit 0
fi
echo
echo "  Open http://127.0.0.1:${http_port}/?scene=${id} in a browser: the Cornell box,"
echo "  its dimmer and the desk's lux, live (docs/web.md). Ctrl-C stops relightd."
echo
# Ctrl-C (or SIGTERM) ends the wait; the EXIT trap then stops relightd gracefully.
trap 'exit 0' INT TERM
wait "$server"
