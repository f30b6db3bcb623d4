#!/usr/bin/env bash
# Builds the LibTorch core (network, prompts, TTT, alignment optimiser), its tests and the benchmark
# against the CUDA LibTorch of a PyTorch 2.x install, for GPU machines that have PyTorch, CMake and
# a compiler but no Debian packages. Header-only dependencies (nlohmann-json, GoogleTest, Google
# Benchmark sources) can be given with CMAKE_PREFIX_PATH, e.g. from .deb files unpacked with dpkg -x.
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${1:-build-cuda}
TORCH_PREFIX=$(python3 -c 'import torch; print(torch.utils.cmake_prefix_path)')
cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release -DTEST3R_CORE_ONLY=ON \
  -DCMAKE_PREFIX_PATH="$TORCH_PREFIX${CMAKE_PREFIX_PATH:+;$CMAKE_PREFIX_PATH}"
cmake --build "$BUILD_DIR" -j "$(nproc)"
