#!/usr/bin/env bash
# Does shift augmentation help pen BC? 200 hand_vil_cp demonstrations at 64² (training seeds 0-199), 10 epochs,
# evaluated on validation seeds 10000-10099 every 5 epochs: no augmentation, and the per-sample shift of
# dexvil.networks.augment. With a checkout of 065cd7e in OLD_SRC, also the per-episode shift that came before it.
#
#     bash benchmarks/augment_study.sh OUT [OLD_SRC]
#
# Rerunning resumes the unfinished runs. Results of this machine: docs/results/augment/pen-200/.
set -euo pipefail
OUT=$(realpath -m "$1"); OLD_SRC=${2:-}
mkdir -p "$OUT"
dexvil collect --task pen --episodes 200 --size 64 --variant hand_vil_cp --seed 0 --workers 2 --out "$OUT/pen200.hdf5"
common=(--dataset "$OUT/pen200.hdf5" --epochs 10 --batch-size 128 --eval-every 5 --eval-episodes 100
        --eval-seed 10000 --workers 2 --seed 0)
runs=(none:none shift:shift)
[ -n "$OLD_SRC" ] && runs+=(shift-per-episode:shift)
for run in "${runs[@]}"; do
  IFS=: read -r name augment <<< "$run"
  [ -f "$OUT/$name/done" ] && continue
  resume=(); [ -f "$OUT/$name/config.json" ] && resume=(--resume)
  if [ "$name" = shift-per-episode ]; then
    PYTHONPATH="$OLD_SRC" dexvil train bc "${common[@]}" --augment "$augment" --out "$OUT/$name" "${resume[@]}"
  else
    dexvil train bc "${common[@]}" --augment "$augment" --out "$OUT/$name" "${resume[@]}"
  fi
  touch "$OUT/$name/done"
done
