#!/usr/bin/env bash
# Installs, builds and runs every test, on both LibTorch builds:
#   1. Debian's LibTorch 1.13 (build/): the Release build with all suites, the ASan+UBSan build of
#      the file-format parsers, then their libFuzzer targets for 20 s each (scripts/fuzz.sh);
#   2. PyPI's PyTorch 2.x LibTorch (build-torch2/, scripts/setup.sh --libtorch pip): the LibTorch
#      core (util, io, model, align, ttt) and its suites, every parity test among them; LibTorch
#      2.x's C++20 headers make each file several times slower to compile, and the whole project
#      twice would not fit CI's time. `scripts/setup.sh --libtorch pip --all` builds all of it
#      (then `ctest` in build-torch2/). The parsers' sanitizer and fuzz runs use no LibTorch.
# Usage: scripts/test.sh [--libtorch debian|pip]   (default: both, in that order)
# Tests that need ../shared find it through $TEST3R_SHARED (default ../shared beside the checkout)
# and skip with a message where it is absent.
set -euo pipefail
cd "$(dirname "$0")/.."
which=both
if [ "${1:-}" = "--libtorch" ]; then which=${2:?--libtorch needs debian or pip}; fi
case "$which" in debian | pip | both) ;; *) echo "test: --libtorch $which: expected debian or pip" >&2; exit 2 ;; esac
jobs=$(nproc)
export TEST3R_SHARED=${TEST3R_SHARED:-$(pwd)/../shared}
stage() { echo "test: $* ($(date +%H:%M:%S), ${SECONDS}s)"; }

if [ "$which" != pip ]; then
  stage "Debian LibTorch: build/"
  bash scripts/setup.sh --libtorch debian --all build
  (cd build && ctest --output-on-failure -j "$jobs" --timeout 900)

  stage "parsers under ASan+UBSan: build-san/"
  cmake -S . -B build-san -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DTEST3R_SANITIZE_PARSERS=ON >/dev/null
  cmake --build build-san -j "$jobs"
  (cd build-san && ctest --output-on-failure -j "$jobs" --timeout 300)

  stage "parser fuzzing"
  bash scripts/fuzz.sh 20  # skips with a message where clang is absent
fi
if [ "$which" != debian ]; then
  stage "PyPI LibTorch 2.x: build-torch2/"
  bash scripts/setup.sh --libtorch pip --core build-torch2
  (cd build-torch2 && ctest --output-on-failure -j "$jobs" --timeout 900)
fi
stage "done"
