#!/usr/bin/env bash
# The paper's Fig. 4, Fig. 5 and Table I at the cpu-long budget, then the domain-randomised students, the
# robustness table and the 10-demonstration protocol (`few-demo`, at its own `FewDemo` budget; pen's demonstrations
# come from cpu-long's pen teacher, hand_vil_cp), resumable across machines and sessions; every final student
# scored once on the test seeds of docs/protocol.md.
#
#   scripts/cpu_long.sh [OUT]        # default OUT: results-cpu-long (git-ignored)
#   scripts/cpu_long.sh OUT "fig4 --tasks relocate --seeds 1 --runs dagger" …   # only these sweeps, in this order
#
# OUT holds the runs (datasets, checkpoints: large). After each sweep, every finished run's result.json and
# per-episode files, the experts' test episodes, the figures, Table I, summary.md (every paper number beside
# dexvil's) and the robustness cells and table are copied into docs/results/final/ (small, committed; docs/results/cpu-long/ keeps the first sweep,
# scored on validation seeds); at the start they are copied back into OUT, so a fresh checkout
# skips the runs that have finished. A run that was interrupted resumes from its own folder in OUT (by round,
# epoch or PPO iteration) when OUT is kept.
# The sweep goes one training seed at a time (BC, DAgger and visual RL of a seed side by side before the next seed),
# and after each sweep it scores the seed-0 students under every visual shift while their run folders are on this
# machine (a machine that is not kept takes them along; `reproduce robustness` skips a student whose folder is gone).
# Sweeps named after OUT run alone, in their order: on a machine lent for a few hours, the ones that land before it goes.
# Run it from a worktree at a fixed commit: workers import the package from the source tree as it is.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-results-cpu-long}
shift $(( $# > 0 ? 1 : 0 ))  # what is left: the sweeps to run (default: all of them, in the order below)
DOCS=${DOCS:-docs/results/final}
DEXVIL=${DEXVIL:-dexvil}

copy_results() {  # copy_results FROM TO: result files, figures and tables, keeping the folder layout
    (cd "$1" && find . \( -name result.json -o -name '*_episodes.json' -o -path './experts/*.json' -o -name '*.png' \
        -o -name table1.md -o -name summary.md -o -path './robustness/*.json' -o -name robustness.md \) \
        -not -path '*/run/*' -print0) | while IFS= read -r -d '' file; do
        mkdir -p "$2/$(dirname "$file")" && cp "$1/$file" "$2/$file"
    done
}

mkdir -p "$OUT" "$DOCS"
copy_results "$DOCS" "$OUT"
sweep() {  # one sweep; then, if a result has landed since the last pass, the robustness cells and the copies
    "$DEXVIL" reproduce "$@" --budget cpu-long --out "$OUT"
    local landed stamp="$OUT/robustness/scored-after"  # (a pass over nothing new costs a minute of plotting)
    landed=$(find "$OUT" -name result.json -not -path '*/run/*' | wc -l)
    if [[ "$landed" != "$(cat "$stamp" 2>/dev/null)" ]]; then
        "$DEXVIL" reproduce robustness --episodes 50 --workers 2 --out "$OUT"  # the seed-0 students under every shift
        copy_results "$OUT" "$DOCS"
        echo "$landed" > "$stamp"
    fi
}
if (( $# )); then
    for args in "$@"; do
        read -ra words <<< "$args"
        sweep "${words[@]}"
    done
    exit 0
fi
for seeds in 1 2 3; do
    for task in pen door hammer relocate; do
        sweep fig4 --tasks "$task" --seeds "$seeds"
    done
    sweep fig5 --tasks pen relocate --seeds "$seeds"  # its touch runs are fig4's DAgger runs: the same OUT
done
sweep table1 --seeds 1  # its vil_camera cells are fig5's runs
sweep randomized --tasks door pen --seeds 1  # DAgger under every visual shift, and with table_texture held out
# Today's 10-demonstration protocol: the three policy classes a seed at a time over the four tasks, then the ablations
for seeds in 1 2 3; do
    sweep few-demo --tasks door hammer pen relocate --seeds "$seeds" --runs visuomotor diffusion act
done
sweep few-demo --tasks door hammer pen relocate --seeds 1
