#!/usr/bin/env bash
# The bundled model's training run (models/test3r_small/README.md), made to run in the background
# for hours across sessions: it starts or resumes runs/test3r_small_dpt at the lowest priority.
#   scripts/train_model.sh            start, or resume after a kill (whole checkpoints, exact)
#   scripts/train_model.sh --status   the run's last step and loss
# Stop it with `kill -STOP PID` while benchmarking and `kill -CONT PID` after; any kill is safe.
# When the run folder is gone (a new machine), it continues from the committed weights (--init).
set -euo pipefail
cd "$(dirname "$0")/.."
T3R=${T3R:-build/test3r}
RUN=${RUN:-runs/test3r_small_dpt}
DATA=${DATA:-data/synth_train}
STEPS=${STEPS:-12000}
# Data: 1,200 scenes x 8 views at 128x96, focal 0.7-1.1 image widths: 900 of style mixed and 300
# of style contrast (data seeds 11 and 12). Never the evaluation seeds (2, 3, 4001, 5001).
# One dataset root: the two renders' scene folders as links with distinct names.
if [ ! -f "$DATA/.complete" ]; then
  rm -rf "$DATA" "$DATA.mixed" "$DATA.contrast"
  nice -n 19 $T3R synth --out "$DATA.mixed" --scenes 900 --views 8 --seed 11 --style mixed
  nice -n 19 $T3R synth --out "$DATA.contrast" --scenes 300 --views 8 --seed 12 --style contrast
  mkdir -p "$DATA"
  for style in mixed contrast; do
    for scene in "$DATA.$style"/scene_*; do
      ln -s "$(realpath "$scene")" "$DATA/${style}_$(basename "$scene")"
    done
  done
  touch "$DATA/.complete"
fi
if [ "${1:-}" = "--status" ]; then
  tail -n 1 "$RUN/loss.csv"
  exit 0
fi
ARGS=(--data "$DATA" --out "$RUN" --steps "$STEPS" --batch 16 --lr 3e-4 --warmup 200 --seed 0
      --save-every 100 --half --threads 2 --dtype "${DTYPE:-auto}")
if ls -d "$RUN"/checkpoint-* >/dev/null 2>&1; then
  START=(--config configs/test3r_small_dpt.json --resume)
elif [ -f models/test3r_small/model.safetensors ] &&
     [ "$(python3 -c 'import json; print(json.load(open("models/test3r_small/config.json"))["head_type"])')" = dpt ]; then
  START=(--init models/test3r_small)  # the committed DPT model: continue from it
else
  # A fresh DPT head on the committed linear-head model's encoder and decoders.
  START=(--config configs/test3r_small_dpt.json --init-seed 0 --pretrained models/test3r_small)
fi
mkdir -p "$RUN"
echo "train_model: ${START[*]} ${ARGS[*]}" | tee -a "$RUN/commands.txt"
exec nice -n 19 $T3R train "${START[@]}" "${ARGS[@]}"
