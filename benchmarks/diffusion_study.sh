#!/usr/bin/env bash
# Which diffusion recipe learns door from 10 demonstrations in the few-demo budget, and do the other classes?
# The few-demo sweep's door seed-0 demonstrations (training seeds 0-9, 84², hand_dapg) and its trainer (300
# epochs of batch 64, shift augmentation, every demonstration trained on), evaluated on validation seeds
# 10000-10019 every 20 epochs:
#
#   chi  Chi et al.'s recipe (dexvil's defaults before): noise prediction, chunks of 16 actions, 8 executed, no EMA
#   dp3  3D Diffusion Policy's Adroit recipe (its dp3.yaml): clean-chunk prediction, chunks of 4, 3 executed,
#        an EMA of the weights (0.999)
#   sample, short, ema   chi with one of dp3's three changes each
#   act, visuomotor      the other two few-demo classes with their defaults, as the few-demo sweep trains them
#                        (checked on validation seeds before that sweep scores any of them on test episodes)
#
#     bash benchmarks/diffusion_study.sh OUT [RUN…]     # default: every run above, in that order
#     EPOCHS=40 bash benchmarks/diffusion_study.sh OUT sample short ema   # their first 40 epochs (constant rate:
#                                                       # the same as the 300-epoch runs' first 40)
#
# Rerunning resumes the unfinished runs. Results of this machine: docs/results/few-demo-study/.
set -euo pipefail
OUT=$(realpath -m "$1"); shift
EPOCHS=${EPOCHS:-300}
mkdir -p "$OUT"
dexvil collect --task door --episodes 10 --size 84 --variant hand_dapg --seed 0 --workers 2 --out "$OUT/door10.hdf5"
common=(--dataset "$OUT/door10.hdf5" --epochs "$EPOCHS" --batch-size 64 --augment shift --no-hold-out
        --eval-every 20 --eval-episodes 20 --eval-seed 10000 --workers 2 --seed 0)
declare -A recipe=(
  [chi]="--policy diffusion --prediction epsilon"
  [dp3]="--policy diffusion --prediction sample --horizon 4 --action-steps 3 --ema 0.999"
  [sample]="--policy diffusion --prediction sample"
  [short]="--policy diffusion --prediction epsilon --horizon 4 --action-steps 3"
  [ema]="--policy diffusion --prediction epsilon --ema 0.999"
  [act]="--policy act"
  [visuomotor]="--policy visuomotor"
)
for name in "${@:-chi dp3 sample short ema act visuomotor}"; do
  for run in $name; do
    [ -f "$OUT/$run/done-$EPOCHS" ] && continue
    resume=(); [ -f "$OUT/$run/config.json" ] && resume=(--resume)
    # shellcheck disable=SC2086  # the recipe is a list of flags
    dexvil train bc "${common[@]}" ${recipe[$run]} --out "$OUT/$run" "${resume[@]}"
    touch "$OUT/$run/done-$EPOCHS"
  done
done
