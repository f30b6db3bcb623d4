#!/usr/bin/env bash
# Installs the Debian packages test3r needs (idempotent), then configures and builds a Release tree.
# Usage: scripts/setup.sh [--no-build] [BUILD_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGES=(
  build-essential cmake ninja-build pkg-config ccache
  libtorch-dev libopenblas0-pthread
  libopencv-dev libopen3d-dev
  nlohmann-json3-dev libcli11-dev libspdlog-dev libtinygltf-dev libstb-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libzip-dev zlib1g-dev
  pybind11-dev python3-dev python3-numpy python3-pytest  # the Python module (python/) and its tests
  clang libclang-rt-14-dev  # scripts/fuzz.sh: libFuzzer + ASan/UBSan runtimes
  nodejs chromium  # the viewer: three.js through npm, its tests in headless Chromium
)

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "setup: installing ${missing[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
# Debian's nodejs comes without npm (other builds of nodejs bundle it and conflict with the package).
if ! command -v npm >/dev/null; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO=sudo
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends npm >/dev/null
fi

# The viewer's npm packages (three.js, embedded at build time; playwright-core for its tests), again
# only when viewer/node_modules is missing or does not match the lock file.
lock_hash=$(sha256sum viewer/package-lock.json | cut -d' ' -f1)
if [ "$(cat viewer/node_modules/.test3r-lock 2>/dev/null)" != "$lock_hash" ]; then
  echo "setup: npm ci in viewer/"
  (cd viewer && npm ci --no-audit --no-fund --loglevel=error)
  echo "$lock_hash" > viewer/node_modules/.test3r-lock
fi

build=1
if [ "${1:-}" = "--no-build" ]; then build=0; shift; fi
BUILD_DIR=${1:-build}
if ((build)); then
  cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
  cmake --build "$BUILD_DIR" -j "$(nproc)"
fi
