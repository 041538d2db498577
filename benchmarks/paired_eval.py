"""Which of several trained runs does better, on the same episodes: each run's final student on one range of
seeds, with its Wilson interval, and its paired difference from the first run (the baseline).

    python benchmarks/paired_eval.py RUN_A RUN_B [RUN…] [--episodes 200] [--seed 10100] [--json OUT]

Every run is scored on seeds SEED … SEED+EPISODES−1, which must be validation seeds (a choice between runs
must not read test episodes, `dexvil.core.protocol`). The default 10100 starts past the 10000-10099 that
runs' own evaluations during training read, so no curve that picked a run is scored again. `evaluate_run`
scores each run and keeps its file (RUN/eval_seed<SEED>_n<EPISODES>.json), reused when it was made from the
same checkpoint. The difference from the baseline is `dexvil.core.intervals.paired_difference` on the same
episodes, worded "above"/"below" only where its interval excludes 0. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from dexvil.core.errors import ConfigError
from dexvil.core.intervals import format_difference, paired_difference, wilson_interval, wording
from dexvil.core.protocol import VALIDATION
from dexvil.jobs.evaluate import evaluate_run


def compare(runs: list[Path], episodes: int, seed: int, workers: int) -> list[dict]:
    """One row per run: its success with a Wilson interval, and (after the first) its paired difference."""
    reports = [evaluate_run(run, episodes, seed=seed, workers=workers, reuse=True) for run in runs]
    outcomes = [np.array([[float(e["success"]) for e in report["per_episode"]]]) for report in reports]
    rows = []
    for run, outcome in zip(runs, outcomes):
        successes = int(outcome.sum())
        row = {"run": str(run), "successes": successes, "episodes": episodes,
               "success_rate": successes / episodes, "ci95": wilson_interval(successes, episodes)}
        if rows:
            row["minus_baseline"] = paired_difference(outcome, outcomes[0])
            row["claim"] = wording(row["minus_baseline"], run.name, runs[0].name)
        rows.append(row)
    return rows


def table(rows: list[dict], seed: int) -> str:
    """The rows as a Markdown table."""
    episodes = rows[0]["episodes"]
    lines = [f"Seeds {seed}-{seed + episodes - 1} ({episodes} episodes each); intervals 95 %.", "",
             f"| run | success | minus {Path(rows[0]['run']).name}, paired |", "|---|---|---|"]
    for row in rows:
        low, high = row["ci95"]
        paired = row.get("minus_baseline")
        difference = "" if paired is None else format_difference(paired)
        success = f"{row['success_rate']:.3f} ({low:.3f}-{high:.3f})"
        lines.append(f"| {Path(row['run']).name} | {success} | {difference} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path, help="run folders; the first is the baseline")
    parser.add_argument("--episodes", type=int, default=200, help="episodes per run (default: 200)")
    parser.add_argument("--seed", type=int, default=10100, help="first seed (default: 10100, validation)")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (default: 2)")
    parser.add_argument("--json", type=Path, help="also write the rows here")
    args = parser.parse_args()
    if len(args.runs) < 2:
        parser.error("give at least two runs: a baseline and one to compare with it")
    try:
        VALIDATION.check(args.seed, args.episodes, "A comparison between runs")
    except ConfigError as error:
        parser.error(str(error))
    rows = compare(args.runs, args.episodes, args.seed, args.workers)
    print(table(rows, args.seed))
    for row in rows[1:]:
        print(f"- {row['claim']}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
