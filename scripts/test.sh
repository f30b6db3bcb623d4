#!/usr/bin/env bash
# Installs, builds and runs every test: the Release build with all suites, the ASan+UBSan build of
# the file-format parsers, then their libFuzzer targets for 20 s each (scripts/fuzz.sh). Tests that
# need ../shared find it through $TEST3R_SHARED (default ../shared beside the checkout) and skip
# with a message where it is absent.
set -euo pipefail
cd "$(dirname "$0")/.."
jobs=$(nproc)
bash scripts/setup.sh build
export TEST3R_SHARED=${TEST3R_SHARED:-$(pwd)/../shared}
(cd build && ctest --output-on-failure -j "$jobs" --timeout 900)

cmake -S . -B build-san -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DTEST3R_SANITIZE_PARSERS=ON >/dev/null
cmake --build build-san -j "$jobs"
(cd build-san && ctest --output-on-failure -j "$jobs" --timeout 300)

bash scripts/fuzz.sh 20  # skips with a message where clang is absent
