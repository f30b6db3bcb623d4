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
t3r() { build/test3r bench --random-init $CONFIG --dtype fp32 --threads 2 --iters 1 --json "$@"; }
grep -m1 "model name" /proc/cpuinfo | tee "$OUT/cpu.txt"
build/test3r --version | tee -a "$OUT/cpu.txt"
# 224: pair and Test3R step; 512x384: pair.
/usr/bin/python3 "$BENCH" --sizes 224 > "$OUT/upstream_1.13_224.jsonl"
.venv-torch/bin/python "$BENCH" --sizes 224 > "$OUT/upstream_2.x_224.jsonl"
t3r --size 224 --ttt > "$OUT/test3r_1.13_224.json"
/usr/bin/python3 "$BENCH" --sizes 512 --no-ttt > "$OUT/upstream_1.13_512.jsonl"
.venv-torch/bin/python "$BENCH" --sizes 512 --no-ttt > "$OUT/upstream_2.x_512.jsonl"
t3r --size 512 > "$OUT/test3r_1.13_512.json"
# The network's stages and attention alone on both builds (Google Benchmark, the same code).
for tree in build build-torch2; do
  [ -x "$tree/test3r_bench" ] || continue
  TEST3R_BENCH_FULL=1 "$tree/test3r_bench" --benchmark_min_time=0.01 \
    --benchmark_filter='BM_Encoder/384|BM_DecoderAndHeads/384|BM_Encoder/224|BM_DecoderAndHeads/224|Attention/tokens:(196|768)/|Sgemm' \
    --benchmark_format=json > "$OUT/stages_$tree.json"
done
echo "bench_sitting: wrote $OUT"
