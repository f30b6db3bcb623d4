#!/usr/bin/env bash
# Builds the libFuzzer targets of the file-format parsers (fuzz/, ASan + UBSan, clang) in build-fuzz
# and runs each for SECONDS seconds on a copy of its committed seed corpus (fuzz/corpus/<name>/),
# so that what the fuzzer adds stays in build-fuzz; fuzz/<name>.dict, where present, is its
# libFuzzer dictionary. Exits non-zero on any crash, uncaught exception other than test3r::Error,
# sanitizer report or leak; the crashing input is left in build-fuzz/crashes/.
# Usage: scripts/fuzz.sh [SECONDS=20] [TARGET...]   (targets: safetensors pickle ply ...)
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-20}
shift || true
if ! command -v clang++ >/dev/null; then
  echo "fuzz: clang++ not found (scripts/setup.sh installs it); skipping the fuzz targets"
  exit 0
fi
cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=clang++ \
  -DTEST3R_FUZZ=ON -DTEST3R_BUILD_TESTS=OFF >/dev/null
cmake --build build-fuzz -j "$(nproc)"

targets=("$@")
if ((${#targets[@]} == 0)); then
  for dir in fuzz/corpus/*/; do targets+=("$(basename "$dir")"); done
fi
mkdir -p build-fuzz/crashes
failed=()
for name in "${targets[@]}"; do
  corpus=build-fuzz/corpus/$name
  rm -rf "$corpus" && mkdir -p "$corpus" && cp fuzz/corpus/"$name"/* "$corpus"/
  log=build-fuzz/$name.log
  dict=()
  [ -f fuzz/"$name".dict ] && dict=(-dict=fuzz/"$name".dict)
  status=0
  build-fuzz/"${name}_fuzz" -max_total_time="$seconds" -max_len=65536 -timeout=10 -rss_limit_mb=2048 \
    -print_final_stats=1 -artifact_prefix=build-fuzz/crashes/"$name"- "${dict[@]}" "$corpus" \
    >"$log" 2>&1 || status=$?
  runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo "?")
  if ((status)); then
    failed+=("$name")
    echo "fuzz: $name FAILED after $runs executions (exit $status); log $log:"
    grep -E 'ERROR|runtime error|SUMMARY|uncaught|Test unit written' "$log" | head -n 10
  else
    echo "fuzz: $name: $runs executions in ${seconds}s, corpus $(ls "$corpus" | wc -l) inputs"
  fi
done
if ((${#failed[@]})); then
  echo "fuzz: crashes in ${failed[*]} (inputs in build-fuzz/crashes/)"
  exit 1
fi
