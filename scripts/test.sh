#!/usr/bin/env bash
# Installs, builds and runs every test, on both LibTorch builds:
#   1. Debian's LibTorch 1.13 (build/): the Release build with all suites, the Python package as
#      `pip install .` makes it (build-pip/) with the pytest suite against it, the ASan+UBSan build
#      of the file-format parsers, then their libFuzzer targets for 20 s each (scripts/fuzz.sh);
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

# The Python package as a user installs it: `pip install .` into a fresh virtual environment
# (Debian's numpy and pytest through --system-site-packages, the pinned build backend from the
# index), built in build-pip/ (pyproject.toml), where ccache gives back build/'s objects; then the
# pytest suite against the installed module, run outside the checkout with no PYTHONPATH so that
# nothing else can be imported as test3r.
python_package() {
  local venv=build/pip-venv
  rm -rf "$venv"
  /usr/bin/python3 -m venv --system-site-packages "$venv"
  "$venv/bin/pip" install -q --disable-pip-version-check -r scripts/requirements-python.txt
  local start=$SECONDS
  # scripts/setup.sh's ccache settings and build/'s compiler (scikit-build-core would otherwise
  # pass Python's x86_64-linux-gnu-g++, the same GCC under another name, which ccache tells
  # apart) make build/'s objects hits in build-pip/.
  CCACHE_BASEDIR=$PWD CCACHE_SLOPPINESS=pch_defines,time_macros,include_file_mtime,include_file_ctime \
    CXX=${CXX:-c++} CMAKE_BUILD_PARALLEL_LEVEL=$jobs \
    "$venv/bin/pip" install -q --disable-pip-version-check --no-build-isolation .
  echo "test: pip install . took $((SECONDS - start)) s"
  local src=$PWD
  (cd "$venv" && env -u PYTHONPATH bin/python -c "import test3r")
  (cd "$venv" && env -u PYTHONPATH TEST3R_CLI="$src/build/test3r" TEST3R_SOURCE_DIR="$src" \
     TEST3R_INSTALLED_PREFIX="$src/$venv" OMP_WAIT_POLICY=PASSIVE \
     bin/python -m pytest -q -p no:cacheprovider "$src/python/tests")
}

if [ "$which" != pip ]; then
  stage "Debian LibTorch: build/"
  bash scripts/setup.sh --libtorch debian --all build
  (cd build && ctest --output-on-failure -j "$jobs" --timeout 900)

  stage "the Python package: pip install . into build/pip-venv/, pytest against it"
  python_package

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
