#!/usr/bin/env bash
# Mutation score of five modules (issue 16): jobs/evaluate.py, experts/pickle_reader.py, data/dataset.py,
# sim/rewards.py and the DAgger β schedule (algos/beta.py), each against its own fast subset of the tests.
# Not part of `make test`. Prints a table per module (mutants, killed, survived, timeout, suspicious,
# % killed) and a summary table; the survivors' names and diffs are in $MUT_WORK/<module>/survivors.txt.
# "survived" includes mutants that no selected test reaches ("no tests"); "suspicious" includes mutants
# whose test process crashed (segfault); % killed counts only "killed" (a timeout is not counted as killed).
# The survivors measured, and why each is left, are listed in docs/mutation.md.
#
# Tool: mutmut 3.8.1. It copies the sources and tests into mutants/, puts every mutant of a function behind
# a trampoline chosen by an environment variable, and runs only the tests that reach the mutated function,
# in processes forked from a fork server (process_isolation = forkserver, made for torch: mutmut's own
# process never imports it). That keeps a mutant's cost to its tests' run time (no interpreter, torch and
# MuJoCo start per mutant, as cosmic-ray 8.7's one test command per mutant would need: minutes instead of
# hours on 2 cores). mutmut's own forced-fail check (every mutant set to fail) proves that the tests import
# the mutated copy; to make sure, dexvil is NOT installed in the side venv (only its requirements are), so
# nothing but mutants/src can be imported as dexvil. mutmut mutates the bodies of functions and methods,
# not module-level constants or dataclass defaults.
#
# usage: bash scripts/mutation.sh [MODULE...]   (MODULE: evaluate pickle_reader dataset rewards beta; default
#        all five)
# environment: MUT_VENV (side venv, default ${TMPDIR:-/tmp}/dexvil-mutation-venv), MUT_WORK (scratch
#        copies and logs, default ${TMPDIR:-/tmp}/dexvil-mutation), MUT_JOBS (parallel mutants, default:
#        the number of CPUs), PYTHON (default python3), DEXVIL_EXPERTS_URL (a local mirror of the expert
#        files; without it they are downloaded once from their public URLs into $MUT_WORK/experts),
#        MUJOCO_GL (default egl).
set -euo pipefail

START="$(date +%s)"
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PYTHON="${PYTHON:-python3}"
MUT_VENV="${MUT_VENV:-${TMPDIR:-/tmp}/dexvil-mutation-venv}"
MUT_WORK="${MUT_WORK:-${TMPDIR:-/tmp}/dexvil-mutation}"
MUT_JOBS="${MUT_JOBS:-$(nproc 2>/dev/null || echo 2)}"
MUTMUT_VERSION=3.8.1
export MUJOCO_GL="${MUJOCO_GL:-egl}"
mkdir -p "$MUT_WORK"
MUT_WORK="$(cd "$MUT_WORK" && pwd)"

# Each module and the tests that must kill its mutants (pytest arguments, one per line in setup.cfg): the new
# value-level test file of each module plus the existing tests that are fast (seconds); left out are those
# that collect a dataset or run many expert episodes (test_collect.py's door_dataset fixture, the success-rate
# tests of test_experts.py, test_rollout.py's parallel video), which every mutant of a function they reach
# would rerun.
declare -A SOURCE=(
    [evaluate]=src/dexvil/jobs/evaluate.py
    [pickle_reader]=src/dexvil/experts/pickle_reader.py
    [dataset]=src/dexvil/data/dataset.py
    [rewards]=src/dexvil/sim/rewards.py
    [beta]=src/dexvil/algos/beta.py
)
declare -A TESTS=(
    [evaluate]="tests/test_evaluate_stats.py
tests/test_rollout.py::test_wilson_interval_against_hand_computed_values"
    [pickle_reader]="tests/test_pickle_reader.py
tests/test_experts.py
-k
reader or formats or formula or malicious or allowed_global or inert_prefixes or exploit or truncated"
    [dataset]="tests/test_dataset_sampling.py
tests/test_collect.py::test_frame_stack_indices_clamp_at_episode_starts
tests/test_collect.py::test_window_order_is_a_permutation_of_runs_within_episodes"
    [rewards]="tests/test_rewards_values.py
tests/test_rewards.py"
    [beta]="tests/test_beta_schedule.py"
)
ALL=(evaluate pickle_reader dataset rewards beta)
MODULES=("${@:-${ALL[@]}}")
for module in "${MODULES[@]}"; do
    [ -n "${SOURCE[$module]:-}" ] || { echo "mutation: unknown module $module (choose: ${ALL[*]})" >&2; exit 2; }
done

# The side venv: mutmut and dexvil's requirements (read from pyproject.toml), not dexvil itself.
WANTED="mutmut==$MUTMUT_VERSION $(sha256sum "$ROOT/pyproject.toml" | cut -c1-16)"
STAMP="$MUT_VENV/.dexvil-mutation"
if [ ! -f "$STAMP" ] || [ "$(cat "$STAMP")" != "$WANTED" ]; then
    echo "== building the side venv in $MUT_VENV"
    rm -rf "$MUT_VENV"
    "$PYTHON" -m venv "$MUT_VENV"
    "$MUT_VENV/bin/pip" install --quiet "mutmut==$MUTMUT_VERSION" "$ROOT[dev]"
    "$MUT_VENV/bin/pip" uninstall --quiet --yes dexvil
    echo "$WANTED" > "$STAMP"
fi
if (cd "$MUT_WORK" && "$MUT_VENV/bin/python" -c "import dexvil" 2> /dev/null); then
    echo "mutation: $MUT_VENV can import dexvil by itself: the tests would not run the mutants" >&2
    exit 1
fi

# The experts: a local mirror named by DEXVIL_EXPERTS_URL, else the published files, downloaded once.
if [ -z "${DEXVIL_EXPERTS_URL:-}" ]; then
    if [ ! -d "$MUT_WORK/experts/hand_dapg" ]; then
        echo "== downloading the expert files into $MUT_WORK/experts"
        (cd "$MUT_WORK" && PYTHONPATH="$ROOT/src" "$MUT_VENV/bin/python" -c \
            "import sys; from dexvil.experts import mirror_experts; mirror_experts(sys.argv[1])" "$MUT_WORK/experts")
    fi
    export DEXVIL_EXPERTS_URL="$MUT_WORK/experts"
fi

for module in "${MODULES[@]}"; do
    dir="$MUT_WORK/$module"
    rm -rf "$dir"
    mkdir -p "$dir"
    (cd "$ROOT" && tar --exclude=__pycache__ -cf - src tests) | tar -xf - -C "$dir"
    {
        echo "[mutmut]"
        echo "source_paths = src"
        echo "only_mutate = ${SOURCE[$module]}"
        echo "process_isolation = forkserver"
        printf "pytest_add_cli_args =\n    -p\n    no:cacheprovider\n"
        echo "pytest_add_cli_args_test_selection ="
        while IFS= read -r arg; do echo "    $arg"; done <<< "${TESTS[$module]}"
    } > "$dir/setup.cfg"
    echo "== $module: mutating ${SOURCE[$module]}; tests: $(tr '\n' ' ' <<< "${TESTS[$module]}")"
    began="$(date +%s)"
    if ! (cd "$dir" && nice -n 10 "$MUT_VENV/bin/mutmut" run --max-children "$MUT_JOBS" > run.log 2>&1); then
        tail -n 30 "$dir/run.log" >&2
        echo "mutation: mutmut failed on $module (log: $dir/run.log)" >&2
        exit 1
    fi
    (cd "$dir" && "$MUT_VENV/bin/mutmut" results --all true > results.txt)
    echo "$(( $(date +%s) - began ))" > "$dir/seconds"
    : > "$dir/survivors.txt"
    while read -r name status; do
        (cd "$dir" && "$MUT_VENV/bin/mutmut" show "$name" >> survivors.txt 2>&1; echo >> survivors.txt)
    done < <(sed -n 's/^ *\([^ ]*\): \(survived\|no tests\)$/\1 \2/p' "$dir/results.txt")
done

table() {
    printf "%-15s %8s %7s %9s %8s %11s %9s %6s\n" module mutants killed survived timeout suspicious "% killed" seconds
    for module in "$@"; do
        local dir="$MUT_WORK/$module"
        awk -v module="$module" -v seconds="$(cat "$dir/seconds")" -F': ' '
            NF == 2 { total++; status[$2]++ }
            END {
                killed = status["killed"] + 0
                survived = status["survived"] + status["no tests"]
                timeout = status["timeout"] + 0
                suspicious = status["suspicious"] + status["segfault"]
                printf "%-15s %8d %7d %9d %8d %11d %8.1f%% %6d\n", module, total, killed, survived, timeout, \
                    suspicious, total ? 100 * killed / total : 0, seconds
            }' "$dir/results.txt"
    done
}
for module in "${MODULES[@]}"; do
    echo
    echo "== $module (${SOURCE[$module]})"
    table "$module"
    { grep -c ": no tests$" "$MUT_WORK/$module/results.txt" || true; } | sed 's/^/   of the survivors, reached by no selected test: /'
done
echo
echo "== summary (survivors: $MUT_WORK/<module>/survivors.txt; % killed counts timeouts as not killed)"
table "${MODULES[@]}"
echo "wall time: $(( $(date +%s) - START )) s"
