#!/usr/bin/env bash
# Validation studies for the few-demo protocol: which diffusion recipe learns from 10 demonstrations, how the other
# classes do, and what each augmentation does. The few-demo sweep's seed-0 demonstrations of TASK (default door;
# the first 10 episodes the expert solves from training seed 0, 84², the sweep's expert: hand_vil_cp for pen,
# hand_dapg otherwise; pen's are seeds 1-10, since its expert fails seed 0, which the studies in
# docs/results/few-demo-study/pen/ before the dp3-solved run trained on) and its trainer (batch 64,
# constant rate, shift augmentation, every demonstration trained on), evaluated on EPISODES (default 20)
# validation episodes from seed 10000 every 20 epochs:
#
#   chi  Chi et al.'s recipe (dexvil's defaults before): noise prediction, chunks of 16 actions, 8 executed, no EMA
#   dp3  3D Diffusion Policy's Adroit recipe (its dp3.yaml): clean-chunk prediction, chunks of 4, 3 executed,
#        an EMA of the weights (0.999)
#   sample, short, ema   chi with one of dp3's three changes each
#   dp3-no-ema           dp3 without its weight average
#   dp3-big              dp3 with Chi et al.'s U-Net channels (256, 512, 1024; dexvil's default is 64, 128, 256)
#   dp3-no-vel           dp3 fed joint positions without their velocities (3D Diffusion Policy's agent state)
#   dp3-init             dp3 whose frame encoder and feature layer start from OUT/visuomotor's trained ones
#                        (--init-encoder; run visuomotor first): does an encoder that reads the goal fix pen's start?
#   act, visuomotor      the other two few-demo classes with their defaults, as the few-demo sweep trains them
#                        (checked on validation seeds before that sweep scores any of them on test episodes)
#   none, color, shift+color   the paper's network (visuomotor) with no augmentation, colour jitter, or both
#
#     bash benchmarks/few_demo_study.sh OUT [RUN…]     # default: the diffusion recipes, act and visuomotor
#     EPOCHS=40 bash benchmarks/few_demo_study.sh OUT sample short ema   # their first 40 epochs (the rate is
#                                                       # constant: the same as the 300-epoch runs' first 40)
#     TASK=pen EPOCHS=100 EPISODES=50 bash benchmarks/few_demo_study.sh OUT visuomotor none color shift+color
#     DEMOS=25 TASK=pen EPOCHS=60 EPISODES=50 bash benchmarks/few_demo_study.sh OUT25 dp3   # more demonstrations
#
# Rerunning resumes the unfinished runs. Results of this machine: docs/results/few-demo-study/.
set -euo pipefail
OUT=$(realpath -m "$1"); shift
TASK=${TASK:-door}
EPOCHS=${EPOCHS:-300}
EPISODES=${EPISODES:-20}
DEMOS=${DEMOS:-10}  # the protocol's 10; more, to see what a class would need
VARIANT=hand_dapg; [ "$TASK" = pen ] && VARIANT=hand_vil_cp
mkdir -p "$OUT"
dexvil collect --task "$TASK" --episodes "$DEMOS" --size 84 --variant "$VARIANT" --seed 0 --workers 2 \
    --only-success --top-up --out "$OUT/${TASK}${DEMOS}.hdf5"
common=(--dataset "$OUT/${TASK}${DEMOS}.hdf5" --epochs "$EPOCHS" --batch-size 64 --augment shift --no-hold-out
        --eval-every 20 --eval-episodes "$EPISODES" --eval-seed 10000 --workers 2 --seed 0)
declare -A recipe=(
  [chi]="--policy diffusion --prediction epsilon"
  [dp3]="--policy diffusion --prediction sample --horizon 4 --action-steps 3 --ema 0.999"
  [dp3-no-ema]="--policy diffusion --prediction sample --horizon 4 --action-steps 3"
  [dp3-no-vel]="--policy diffusion --prediction sample --horizon 4 --action-steps 3 --ema 0.999 --no-proprio-velocity"
  [dp3-init]="--policy diffusion --prediction sample --horizon 4 --action-steps 3 --ema 0.999 --init-encoder $OUT/visuomotor"
  [dp3-big]="--policy diffusion --prediction sample --horizon 4 --action-steps 3 --ema 0.999 --down-dims 256,512,1024"
  [sample]="--policy diffusion --prediction sample"
  [short]="--policy diffusion --prediction epsilon --horizon 4 --action-steps 3"
  [ema]="--policy diffusion --prediction epsilon --ema 0.999"
  [act]="--policy act"
  [visuomotor]="--policy visuomotor"
  [none]="--policy visuomotor --augment none"
  [color]="--policy visuomotor --augment color"
  [shift+color]="--policy visuomotor --augment shift+color"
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
