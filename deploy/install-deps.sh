#!/usr/bin/env bash
# Installs every Debian 12 package relight needs to build, test and benchmark.
# Idempotent: when everything is present it only runs dpkg-query (well under a
# second) and touches nothing.
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config git ca-certificates
  clang clang-format libclang-rt-14-dev
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler
  libeigen3-dev libembree-dev libsqlite3-dev sqlite3 libboost-dev
  libopenblas-dev liblapacke-dev libxxhash-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libtinyobjloader-dev libpng-dev openssl
  libscalapack-openmpi-dev openmpi-bin libopenmpi-dev
  python3-grpcio python3-protobuf
  chromium
)

missing=()
for p in "${packages[@]}"; do
  status=$(dpkg-query -W -f='${db:Status-Status}' "$p" 2>/dev/null || true)
  [[ "$status" == "installed" ]] || missing+=("$p")
done

# The web page is built with Node.js and npm (client/web/). A machine may
# already have them from elsewhere (NodeSource's nodejs bundles its own npm,
# and Debian's npm package would conflict with it): only when either command
# is missing are Debian's packages installed.
if ! command -v node >/dev/null || ! command -v npm >/dev/null; then
  missing+=(nodejs npm)
fi

if ((${#missing[@]} == 0)); then
  echo "install-deps: all ${#packages[@]} packages present, and node $(node --version)"
  exit 0
fi

echo "install-deps: installing ${missing[*]}"
SUDO=""
if [[ $(id -u) -ne 0 ]]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
