#!/usr/bin/env bash
# Reproduces docs/results.md: the bundled small model on held-out synthetic scenes (a style and
# focal range never seen in training), without Test3R, with Test3R (deep) and with Test3R-S.
# Usage: scripts/results.sh [OUT_DIR] [EXTRA EVAL FLAGS...]   (after scripts/setup.sh)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-results}; shift || true
T3R=build/test3r
WEIGHTS=models/test3r_small
# Held-out domain: pastel style (training used mixed), focal 1.2-1.6 image widths (training
# 0.7-1.1). Test scenes: data seed 3; the validation scenes used to choose the Test3R settings
# are data seed 2 and are not part of this table.
$T3R synth --out "$OUT/test_scenes" --scenes 10 --views 5 --seed 3 --style pastel --focal-range 1.2,1.6
# Test3R settings chosen on the validation scenes (docs/results.md).
TTT=(--ttt --ttt-lr "${TTT_LR:-1e-3}" --ttt-epochs "${TTT_EPOCHS:-1}" --distinct-sources)
common=(--dataset synthetic --root "$OUT/test_scenes" --weights $WEIGHTS --size 128 "$@")
$T3R eval "${common[@]}" --out "$OUT/dust3r" --method DUSt3R-small
$T3R eval "${common[@]}" --out "$OUT/test3r" --method Test3R "${TTT[@]}"
$T3R eval "${common[@]}" --out "$OUT/test3r_s" --method Test3R-S "${TTT[@]}" --shallow
# The paper's default learning rate, for comparison.
$T3R eval "${common[@]}" --out "$OUT/test3r_paper_lr" --method Test3R-lr1e-5 --ttt --ttt-lr 1e-5 \
  --distinct-sources
for m in dust3r test3r test3r_s test3r_paper_lr; do cat "$OUT/$m/synthetic/table.txt"; done
