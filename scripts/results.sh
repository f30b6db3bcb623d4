#!/usr/bin/env bash
# Reproduces docs/results.md: the bundled model (models/test3r_small) on held-out synthetic scenes.
#   1. the targets: in-domain (style mixed, focal 0.7-1.1 image widths, data seed 5001) and
#      shifted (style pastel, focal 1.2-1.6, data seed 3) test scenes, without Test3R;
#   2. Test3R's learning rate chosen on shifted validation scenes (data seed 2), criterion fixed
#      before the test scenes run: the lowest mean depth AbsRel;
#   3. the shifted test scenes with and without Test3R (deep, shallow; l1 and scale-invariant).
# Usage: scripts/results.sh [OUT_DIR]   (after scripts/setup.sh; about 37 minutes on 2 cores with the DPT-head model)
# Each evaluation runs as two shards of one thread each (faster than one process of two threads
# for this small model), joined by eval-merge.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-results}
T3R=build/test3r
WEIGHTS=models/test3r_small
VIEWS=${VIEWS:-4}
SCENES=${SCENES:-10}
VAL_SCENES=${VAL_SCENES:-3}
SHIFT=(--style pastel --focal-range 1.2,1.6)
[ -d "$OUT/in_domain" ] || $T3R synth --out "$OUT/in_domain" --scenes "$SCENES" --views "$VIEWS" \
  --seed 5001 --style mixed
[ -d "$OUT/shifted" ] || $T3R synth --out "$OUT/shifted" --scenes "$SCENES" --views "$VIEWS" \
  --seed 3 "${SHIFT[@]}"
[ -d "$OUT/validation" ] || $T3R synth --out "$OUT/validation" --scenes "$VAL_SCENES" \
  --views "$VIEWS" --seed 2 "${SHIFT[@]}"

# eval ROOT NAME METHOD [FLAGS...]: two one-thread shards, merged into OUT/eval_NAME.
run() {
  local root=$1 name=$2 method=$3; shift 3
  local common=(--dataset synthetic --root "$OUT/$root" --weights $WEIGHTS --dtype fp32
                --threads 1 --method "$method" --resume "$@")
  local dir="$OUT/eval_$name"
  $T3R eval "${common[@]}" --out "$dir.0" --shard 0/2 > "$dir.0.log" 2>&1 &
  $T3R eval "${common[@]}" --out "$dir.1" --shard 1/2 > "$dir.1.log" 2>&1
  wait
  [ -f "$dir/synthetic/summary.json" ] || $T3R eval-merge "$dir" "$dir.0" "$dir.1" > /dev/null
  cat "$dir/synthetic/table.txt"
}
TTT=(--ttt --ttt-epochs 1 --distinct-sources)
run in_domain in_domain DUSt3R
run shifted shifted DUSt3R
run validation validation DUSt3R > /dev/null  # the reference of the validation runs

# Validation: the learning rate with the lowest mean depth AbsRel, per variant.
best_lr() {  # VARIANT_FLAGS...
  local best="" best_rel=""
  for lr in 1e-5 1e-4 1e-3; do
    local name="val_$(echo "$*" | tr -d ' -')_$lr"
    run validation "$name" "lr $lr" "${TTT[@]}" --ttt-lr $lr "$@" > /dev/null
    local rel
    rel=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['depth_abs_rel'])" \
      "$OUT/eval_$name/synthetic/summary.json")
    echo "validation $* lr $lr: depth AbsRel $rel" >&2
    if [ -z "$best" ] || python3 -c "import sys; sys.exit(0 if $rel < $best_rel else 1)"; then
      best=$lr best_rel=$rel
    fi
  done
  echo "$best"
}
LR_DEEP=$(best_lr)
LR_SHALLOW=$(best_lr --shallow)
echo "validated: deep lr $LR_DEEP, shallow lr $LR_SHALLOW"
run shifted test3r "Test3R lr $LR_DEEP" "${TTT[@]}" --ttt-lr "$LR_DEEP"
run shifted test3r_s "Test3R-S lr $LR_SHALLOW" "${TTT[@]}" --ttt-lr "$LR_SHALLOW" --shallow
run shifted test3r_si "Test3R scale-inv. lr $LR_DEEP" "${TTT[@]}" --ttt-lr "$LR_DEEP" \
  --ttt-loss scale-invariant
# The paper's learning rate, unless validation already chose it.
[ "$LR_DEEP" = 1e-5 ] || run shifted test3r_paper "Test3R lr 1e-5 (paper)" "${TTT[@]}" --ttt-lr 1e-5
