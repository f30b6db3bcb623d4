#!/usr/bin/env bash
# One sitting of docs/scale.md: the cost curve of `reconstruct`'s path with the bundled model at its
# native size (synthetic sequences with exact poses, default graph, then the sparse graph against
# the complete one at N = 16), the alignment at 512x384 from synthetic pair predictions (default
# graph, compact and float32 stores), and upstream's complete graph beside it
# (../shared/tools/upstream_bench/bench.py --ga N, one process per N for its peak RSS). A training
# run whose pid is in $PAUSE_PID is stopped (SIGSTOP) while it measures and continued after.
#   UPSTREAM=/tmp/up PAUSE_PID=... TREE=build scripts/scale_sitting.sh OUT_DIR
# CURVE (default "8 16 32 64 128"), GA, GA_FLOAT32 (N:GRAPH lists) and UP_GA (default "8 16")
# choose the points; SKIP_CURVE=1 leaves the curve out.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:?output folder}
mkdir -p "$OUT"
TREE=${TREE:-build}
BENCH=${TEST3R_SHARED:-../shared}/tools/upstream_bench/bench.py
export OMP_WAIT_POLICY=PASSIVE THREADS=2 UPSTREAM=${UPSTREAM:-/tmp/up}
if [ -n "${PAUSE_PID:-}" ]; then
  kill -STOP "$PAUSE_PID"
  trap 'kill -CONT "$PAUSE_PID"' EXIT
fi
T3R="$TREE/test3r"
MODEL="--weights models/test3r_small --threads 2"
{ grep -m1 "model name" /proc/cpuinfo; "$T3R" --version; uptime; } | tee "$OUT/cpu.txt"
if [ -z "${SKIP_CURVE:-}" ]; then
  # shellcheck disable=SC2086
  "$T3R" bench-scene $MODEL --skip-inference --skip-ga --curve ${CURVE:-8 16 32 64 128} \
    --curve-csv "$OUT/frames.csv" | tee "$OUT/curve.txt"
  "$T3R" bench-scene $MODEL --skip-inference --skip-ga --curve 16 \
    --curve-graph swin-2-noncyclic+retrieval-4 --curve-csv "$OUT/frames_sparse16.csv" |
    tee "$OUT/curve_sparse16.txt"
fi
# One process per alignment, so that no configuration inherits another's freed memory. The
# stand-in similarity of --ga (camera distance) mostly repeats the window's edges; swin-5-noncyclic
# has the edge count the bundled model's auto graph gave (9 pairs per view).
: > "$OUT/ga.txt"
for spec in ${GA:-8:auto 16:auto 32:auto 64:auto 32:swin-5-noncyclic 64:swin-5-noncyclic}; do
  "$T3R" bench-scene --threads 2 --skip-inference --ga "$spec" --ga-iters 2 | tee -a "$OUT/ga.txt"
done
: > "$OUT/ga_float32.txt"
for spec in ${GA_FLOAT32:-16:auto 32:swin-5-noncyclic}; do
  "$T3R" bench-scene --threads 2 --skip-inference --ga "$spec" --ga-iters 2 --pair-storage float32 |
    tee -a "$OUT/ga_float32.txt"
done
: > "$OUT/upstream.jsonl"
for n in ${UP_GA:-8 16}; do
  /usr/bin/time -v /usr/bin/python3 "$BENCH" --sizes --ga "$n" --no-ttt \
    > "$OUT/upstream_$n.jsonl" 2> "$OUT/upstream_$n.time"
  peak_kb=$(grep 'Maximum resident' "$OUT/upstream_$n.time" | grep -o '[0-9]*$')
  /usr/bin/python3 -c "import json,sys; \
d=json.loads([l for l in open(sys.argv[1]) if l.startswith('{')][-1]); \
d['peak_mb']=int(sys.argv[2])/1024; print(json.dumps(d))" "$OUT/upstream_$n.jsonl" "$peak_kb" \
    | tee -a "$OUT/upstream.jsonl"
done
uptime | tee -a "$OUT/cpu.txt"
