#!/usr/bin/env bash
# Installs the Debian packages test3r needs (idempotent), then configures and builds a Release tree.
# Usage: scripts/setup.sh [--libtorch debian|pip] [--no-build | --all | --core] [BUILD_DIR]
#   By default only the test3r binary (what the README's main command runs) is built; --all builds
#   every target (test suites, benchmark, Python module), as scripts/test.sh does; --core only the
#   LibTorch core and its suites (TEST3R_CORE_ONLY: util, io, model, align, ttt, the benchmark).
#   --libtorch debian (default): Debian's LibTorch 1.13, into build/.
#   --libtorch pip: the LibTorch inside PyPI's PyTorch 2.x (scripts/requirements-torch.txt), in a
#     virtual environment .venv-torch/, into build-torch2/; the same Debian libraries otherwise.
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGES=(
  build-essential cmake ninja-build pkg-config ccache
  libtorch-dev libopenblas0-pthread
  libopencv-dev libopen3d-dev
  nlohmann-json3-dev libcli11-dev libspdlog-dev libtinygltf-dev libstb-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libzip-dev zlib1g-dev
  libexif-dev  # --focal-prior exif (src/test3r/image/exif.cc)
  strace  # the trainer's kill-at-any-rename test (tools/train_cli_test.cc)
  pybind11-dev python3-dev python3-numpy python3-pytest  # the Python module (python/) and its tests
  python3-venv  # --libtorch pip: the virtual environment of PyPI's PyTorch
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

libtorch=debian
build=1
targets=(--target test3r_cli)
core=(-DTEST3R_CORE_ONLY=OFF)
while (($#)); do
  case "$1" in
    --libtorch) libtorch=${2:?--libtorch needs debian or pip}; shift 2 ;;
    --no-build) build=0; shift ;;
    --all) targets=(); shift ;;
    --core) targets=(); core=(-DTEST3R_CORE_ONLY=ON); shift ;;
    *) break ;;
  esac
done
case "$libtorch" in
  debian) BUILD_DIR=${1:-build}; CMAKE_ARGS=() ;;
  pip)
    BUILD_DIR=${1:-build-torch2}
    source scripts/libtorch_pip.sh  # sets CMAKE_ARGS
    ;;
  *) echo "setup: --libtorch $libtorch: expected debian or pip" >&2; exit 2 ;;
esac
# ccache across builds and clones: paths relative to the checkout, and the precompiled header
# (cmake_pch.hxx, included with -include) accepted, which ccache otherwise refuses to cache.
export CCACHE_BASEDIR=${CCACHE_BASEDIR:-$PWD}
export CCACHE_SLOPPINESS=${CCACHE_SLOPPINESS:-pch_defines,time_macros,include_file_mtime,include_file_ctime}
export CCACHE_MAXSIZE=${CCACHE_MAXSIZE:-20G}
if ((build)); then
  echo "setup: building ${targets[*]:-every target} in $BUILD_DIR ($libtorch LibTorch)"
  cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release "${core[@]}" "${CMAKE_ARGS[@]}" \
    >/dev/null
  cmake --build "$BUILD_DIR" -j "$(nproc)" "${targets[@]}"
fi
