#!/usr/bin/env bash
# One sitting of docs/performance.md's comparison: upstream (naver/dust3r + croco, timed by
# ../shared/tools/upstream_bench/bench.py) on Debian's PyTorch 1.13 and on the PyTorch 2.x of
# .venv-torch/, against test3r on both LibTorch builds, full 512-dpt architecture with random
# weights, fp32, 2 threads, one after the other in the same minutes. A training run whose pid is in
# $PAUSE_PID is stopped (SIGSTOP) while it measures and continued after.
#   UPSTREAM=/tmp/up scripts/bench_sitting.sh OUT_DIR
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:?output folder}
mkdir -p "$OUT"
BENCH=${TEST3R_SHARED:-../shared}/tools/upstream_bench/bench.py
export OMP_WAIT_POLICY=PASSIVE THREADS=2 UPSTREAM=${UPSTREAM:-/tmp/up}
if [ -n "${PAUSE_PID:-}" ]; then
  kill -STOP "$PAUSE_PID"
  trap 'kill -CONT "$PAUSE_PID"' EXIT
fi
CONFIG=configs/dust3r_vitl_512_dpt.json
# test3r on each LibTorch build that has the CLI: build/ (Debian 1.13) and the full 2.x tree
# (scripts/setup.sh --libtorch pip --all build-torch2-full; CI's build-torch2 is the core only).
T3R_TREES=${T3R_TREES:-build build-torch2-full}
t3r() {  # TREE ARGS...
  local tree=$1; shift
  "$tree/test3r" bench --random-init $CONFIG --dtype fp32 --threads 2 --iters 1 --json "$@"
}
label() { "$1/test3r" --version | grep -o 'LibTorch [0-9]*\.[0-9]*' | tr -d 'LibTorch '; }
grep -m1 "model name" /proc/cpuinfo | tee "$OUT/cpu.txt"
for tree in $T3R_TREES; do [ -x "$tree/test3r" ] && "$tree/test3r" --version | tee -a "$OUT/cpu.txt"; done
# 224: pair and Test3R step; 512x384: pair.
/usr/bin/python3 "$BENCH" --sizes 224 > "$OUT/upstream_1.13_224.jsonl"
.venv-torch/bin/python "$BENCH" --sizes 224 > "$OUT/upstream_2.x_224.jsonl"
for tree in $T3R_TREES; do
  [ -x "$tree/test3r" ] && t3r "$tree" --size 224 --ttt > "$OUT/test3r_$(label "$tree")_224.json"
done
/usr/bin/python3 "$BENCH" --sizes 512 --no-ttt > "$OUT/upstream_1.13_512.jsonl"
.venv-torch/bin/python "$BENCH" --sizes 512 --no-ttt > "$OUT/upstream_2.x_512.jsonl"
for tree in $T3R_TREES; do
  [ -x "$tree/test3r" ] && t3r "$tree" --size 512 > "$OUT/test3r_$(label "$tree")_512.json"
done
# Op-by-op: upstream's profiler table and ours (self time per op) of one 512 pair each.
/usr/bin/python3 "$BENCH" --sizes 512 --no-ttt --profile "$OUT/upstream_1.13_512_profile.txt" \
  > /dev/null
t3r build --size 512 --trace "$OUT/test3r_512_trace.json" > /dev/null
python3 scripts/trace_table.py "$OUT/test3r_512_trace.json" > "$OUT/test3r_1.13_512_profile.txt"
# The network's stages and attention alone on both builds (Google Benchmark, the same code).
for tree in build build-torch2; do
  [ -x "$tree/test3r_bench" ] || continue
  TEST3R_BENCH_FULL=1 "$tree/test3r_bench" --benchmark_min_time=0.01 \
    --benchmark_filter='BM_Encoder/H:384/W:512/fused:1|BM_DecoderAndHeads/384|BM_Encoder/H:224/W:224/fused:1|BM_DecoderAndHeads/224|Attention/tokens:(196|768)/|Sgemm' \
    --benchmark_format=json > "$OUT/stages_$tree.json"
done
echo "bench_sitting: wrote $OUT"
