"""`dexvil reproduce robustness`: the final students of a sweep under every visual shift, Colosseum-style.

Each student (Fig. 4's BC and DAgger, Fig. 5's DAgger without touch and the randomized experiment's DAgger students
trained under shifts, training seed 0 of every task) is scored
on the first `episodes` test episodes under each factor alone and under all factors at once, at each level; its
clean score on the same episodes is the first `episodes` of its test evaluation. The table gives success and the
drop from clean with a paired interval (the same episodes, only the picture changed), and, per factor, whether
touch holds success up: DAgger with touch minus DAgger without, paired on the same episodes; then each student's
mean drop over the factors alone (a randomised student's held-out factor apart), whether randomised training holds
success up (a randomised student minus Fig. 4's DAgger under the same shifts, paired on the same episodes) and a
randomised student's clean success beside Fig. 4's DAgger on the same test episodes. Scoring a final
student under shift reads the test episodes, as its clean score does; no choice reads either.

OUT/robustness/<task>/<run>/seed0/<factors>-<level>.json holds each cell's per-episode results (a rerun skips
the cells that have one); OUT/robustness/robustness.md and robustness.png are drawn from them.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from dexvil.core.errors import MissingFileError
from dexvil.core.intervals import episode_matrix, format_difference, paired_difference, wilson_interval
from dexvil.core.jsonio import read_json, write_json
from dexvil.core.protocol import TEST
from dexvil.core.shifts import FACTORS, LEVELS
from dexvil.experiments.plan import RANDOMIZED_HELD_OUT, read_results

STUDENTS = (("fig4", "bc"), ("fig4", "dagger"), ("fig5", "no-touch"), ("randomized", "all"),
            ("randomized", "held-out"))
"""The (experiment, run) of the students scored under shift."""
RANDOMIZED_STUDENTS = tuple(name for experiment, name in STUDENTS if experiment == "randomized")
"""The run names of the students trained under shifts."""
ALL = "all"
"""Every factor at once."""


def robustness(out: Path, *, episodes: int = 100, factors: Sequence[str] = FACTORS, levels: Sequence[str] = LEVELS,
               workers: int = 2, progress: bool = True) -> list[Path]:
    """Score the sweep at `out`'s seed-0 students under each of `factors` and all of them at once, at each of
    `levels`; returns the table and figure written from the per-episode files.

    A student whose run folder is gone (a results-only checkout, a fresh machine) keeps the cells it has; its other
    cells are left out, each such student named on stderr, until its run is trained again."""
    from dexvil.jobs.evaluate import evaluate_run

    out = Path(out)
    conditions = [((factor,), level) for level in levels for factor in factors]
    conditions += [(tuple(FACTORS), level) for level in levels]
    missing = [(result, shift, level) for result in _students(out) for shift, level in conditions
               if not _cell_path(out, result, shift, level).is_file()]
    gone = sorted({result["run_folder"] for result, _, _ in missing if not (out / result["run_folder"]).is_dir()})
    todo = [cell for cell in missing if cell[0]["run_folder"] not in gone]
    if gone and not todo and not scored_cells(out):
        raise MissingFileError(f"{out / gone[0]} is gone: the student's run folder is needed to score it under shift "
                               "(rerun that run).")
    for folder in gone:
        tqdm.write(f"{out / folder} is gone: that student's unscored cells are left out (rerun its run to score "
                   "them).", file=sys.stderr)
    for result, shift, level in tqdm(todo, desc="robustness", unit="cell", disable=not progress):
        report = evaluate_run(out / result["run_folder"], episodes, seed=TEST.first, workers=workers,
                              progress=False, shift=shift, shift_level=level)
        write_json(_cell_path(out, result, shift, level),
                   [{"seed": e["seed"], "success": e["success"]} for e in report["per_episode"]], indent=1)
    return write_robustness(out, episodes, factors, levels)


def _students(out: Path) -> list[dict]:
    """The sweep's seed-0 students with test episodes."""
    students = [r for r in read_results(out) if (r["experiment"], r["name"]) in STUDENTS and r["seed"] == 0
                and r.get("per_episode", {}).get("test")]
    if not students:
        raise MissingFileError(f"{out} has no final students with test episodes (fig4 bc/dagger, fig5 no-touch, seed "
                               "0): run `dexvil reproduce fig4` and `fig5` there first.")
    return students


def _cell_path(out: Path, result: dict, shift: Sequence[str], level: str) -> Path:
    name = ALL if tuple(shift) == FACTORS else "+".join(shift)
    return out / "robustness" / result["task"] / result["name"] / f"seed{result['seed']}" / f"{name}-{level}.json"


def write_robustness(out: Path, episodes: int | None = None, factors: Sequence[str] = FACTORS,
                     levels: Sequence[str] = LEVELS) -> list[Path]:
    """robustness.md and robustness.png from the per-episode files under OUT/robustness (the cells that have
    landed); `episodes` defaults to the cells' own count."""
    out = Path(out)
    if episodes is None:
        episodes = len(read_json(next(iter(scored_cells(out))), "delete it to score that cell again"))
    rows, drops, cleans, cells = [], {}, {}, {}
    names = [*factors, ALL]
    students = {(r["task"], r["name"]): r for r in _students(out)}
    for result in students.values():
        clean_matrix = episode_matrix([result["per_episode"]["test"][:episodes]])
        cleans[result["task"], result["name"]] = clean_matrix
        for level in levels:
            for name in names:
                path = _cell_path(out, result, FACTORS if name == ALL else (name,), level)
                if not path.is_file():
                    continue
                shifted = episode_matrix([read_json(path, "delete it to score that cell again")])
                drop = paired_difference(clean_matrix, shifted)
                key = (result["task"], result["name"], name, level)
                drops[key], cells[key] = drop, shifted
                low, high = wilson_interval(int(shifted.sum()), shifted.shape[1])
                rows.append(f"| {result['task']} | {result['name']} | {name} | {level} | {clean_matrix.mean():.2f} | "
                            f"{shifted.mean():.2f} ({low:.2f}-{high:.2f}) | {_signed(drop)} |")
    lines = [f"Success of each final student (training seed 0) on the first {episodes} test episodes from seed "
             f"{TEST.first}, clean and under each visual shift (`dexvil.core.shifts`), and the drop from clean with its "
             "paired 95% interval (the same episodes; Wilson for the shifted success).", "",
             "| task | student | shift | level | clean | shifted | drop |", "|---|---|---|---|---|---|---|", *rows]
    touch = _touch_rows(cleans, cells, names, levels)
    if touch:
        lines += ["", "Does touch hold success up under shift? DAgger with touch minus DAgger without, paired on the "
                  "same episodes: in success, and in drop from clean (below 0: touch loses less):", "",
                  "| task | shift | level | touch − no touch, success | touch − no touch, drop |", "|---|---|---|---|---|",
                  *touch]
    lines += _mean_drop_rows(drops, factors, levels) + _randomized_rows(cells, factors, levels) + _clean_rows(students)
    table = out / "robustness" / "robustness.md"
    table.parent.mkdir(parents=True, exist_ok=True)
    table.write_text("\n".join(lines) + "\n")
    return [table, _plot(out / "robustness" / "robustness.png", drops, names, levels)]


def _mean_drop_rows(drops: dict, factors: Sequence[str], levels: Sequence[str]) -> list[str]:
    """Each student's mean drop over the factors alone, per level (a held-out student's unseen factor apart)."""
    rows = []
    for task, name in sorted({key[:2] for key in drops}):
        for level in levels:
            apart = _held_out(name)
            seen = [drops[task, name, factor, level][0] for factor in factors
                    if (task, name, factor, level) in drops and factor != apart]
            held = drops.get((task, name, apart, level))
            unseen = "–" if held is None else _signed(held)
            if seen:
                rows.append(f"| {task} | {name} | {level} | {np.mean(seen):+.2f} | {len(seen)} | {unseen} |")
    if not rows:
        return []
    return ["", f"Mean drop over the factors scored alone (the randomized held-out student's {RANDOMIZED_HELD_OUT}, "
            "which its training never drew, apart):", "",
            "| task | student | level | mean drop | factors | held-out factor's drop |", "|---|---|---|---|---|---|",
            *rows]


def _randomized_rows(cells: dict[tuple[str, str, str, str], np.ndarray], factors: Sequence[str],
                     levels: Sequence[str]) -> list[str]:
    """Does randomised training hold success up under shift? Each randomised student's shifted success minus Fig.
    4's DAgger's (`cells` by task, run name, shift and level), paired on the same episodes: per level, each
    episode's success averaged over the factors alone that both students have (a held-out student's unseen factor
    apart; episodes resampled jointly), then the unseen factor, then all factors at once."""
    rows = []
    for task, name in sorted({key[:2] for key in cells if key[1] in RANDOMIZED_STUDENTS}):
        apart = _held_out(name)
        for level in levels:
            pairs = _shared_cells(cells, task, name, "dagger", (*factors, ALL), level)
            seen = [pair for shift, pair in pairs.items() if shift not in (apart, ALL)]
            compared = []
            if seen:  # one 1 × episodes row per student: the mean over the factors of each episode's success
                label = f"mean of {len(seen)} factor{'s' * (len(seen) > 1)}"
                compared.append((label, *(np.mean([pair[i] for pair in seen], axis=0) for i in (0, 1))))
            compared += [(f"{shift} (held out)" if shift == apart else shift, *pairs[shift])
                         for shift in (apart, ALL) if shift in pairs]
            for label, a, b in compared:
                rows.append(f"| {task} | {name} | {label} | {level} | {a.mean():.2f} | {b.mean():.2f} | "
                            f"{_signed(paired_difference(a, b))} |")
    if not rows:
        return []
    return ["", "Does randomised training hold success up under shift? Each randomised student minus Fig. 4's DAgger "
            "(seed 0), paired on the same episodes (a mean over factors: each episode's success averaged over them):",
            "", "| task | student | shifts | level | randomised | DAgger | randomised − DAgger |",
            "|---|---|---|---|---|---|---|", *rows]


def _clean_rows(by_key: dict[tuple[str, str], dict]) -> list[str]:
    """A randomised student's clean test success minus Fig. 4's DAgger's (same task and seed), paired on the same
    test episodes: what the randomisation costs without shifts (`by_key`: the students by task and run name)."""
    rows = []
    for (task, name), result in sorted(by_key.items()):
        plain = by_key.get((task, "dagger"))
        if result["experiment"] != "randomized" or plain is None:
            continue
        a, b = (episode_matrix([r["per_episode"]["test"]]) for r in (result, plain))
        if a.shape == b.shape:
            difference = format_difference(paired_difference(a, b))
            rows.append(f"| {task} | {name} | {a.mean():.3f} | {b.mean():.3f} | {difference} | {a.shape[1]} |")
    if not rows:
        return []
    return ["", "Clean success of the randomised students beside Fig. 4's DAgger (seed 0), paired on the same test "
            "episodes:", "", "| task | student | randomised | DAgger | difference | episodes |",
            "|---|---|---|---|---|---|", *rows]


def scored_cells(out: Path) -> list[Path]:
    """The per-episode files of the cells scored under OUT/robustness."""
    return sorted((Path(out) / "robustness").glob("*/*/seed*/*-*.json"))


def _touch_rows(cleans: dict[tuple[str, str], np.ndarray], cells: dict[tuple[str, str, str, str], np.ndarray],
                names: Sequence[str], levels: Sequence[str]) -> list[str]:
    """Per task with both students' cells (`cleans` by task and run name, `cells` by task, run name, shift and
    level): touch − no touch on the clean episodes, then under each shift in success and in drop from clean (the
    touch student's drop minus the other's: below 0 where touch holds success up), each paired on the same
    episodes."""
    rows = []
    for task in sorted({task for task, _ in cleans}):
        pairs = [(name, level, a, b) for level in levels
                 for name, (a, b) in _shared_cells(cells, task, "dagger", "no-touch", names, level).items()]
        if not pairs:
            continue
        clean = cleans[task, "dagger"], cleans[task, "no-touch"]
        rows.append(f"| {task} | clean | – | {_signed(paired_difference(*clean))} | – |")
        for name, level, a, b in pairs:
            drops = paired_difference(clean[0] - a, clean[1] - b)
            rows.append(f"| {task} | {name} | {level} | {_signed(paired_difference(a, b))} | {_signed(drops)} |")
    return rows


def _held_out(name: str) -> str | None:
    """The factor student `name`'s training never drew (the randomized held-out student's), or None."""
    return RANDOMIZED_HELD_OUT if name == "held-out" else None


def _shared_cells(cells: dict[tuple[str, str, str, str], np.ndarray], task: str, a: str, b: str,
                  shifts: Sequence[str], level: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The shifts of `shifts` under which both of `task`'s students `a` and `b` have a cell at `level`, with their
    two cells (`cells` by task, run name, shift and level)."""
    return {shift: (cells[task, a, shift, level], cells[task, b, shift, level]) for shift in shifts
            if (task, a, shift, level) in cells and (task, b, shift, level) in cells}


def _signed(difference: tuple[float, float, float]) -> str:
    """A paired difference and its interval, as the tables print it: +0.12 (+0.02 to +0.22)."""
    mean, low, high = difference
    return f"{mean:+.2f} ({low:+.2f} to {high:+.2f})"


def _plot(path: Path, drops: dict, names: Sequence[str], levels: Sequence[str]) -> Path:
    """Drop from clean per shift, one panel per level, one bar group per shift, a bar per task and student."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    students = sorted({key[:2] for key in drops})
    figure, axes = plt.subplots(1, len(levels), figsize=(6.5 * len(levels), 3.6), dpi=110, sharey=True, squeeze=False)
    width = 0.8 / max(1, len(students))
    for axis, level in zip(axes[0], levels):
        for index, student in enumerate(students):
            values = [drops.get((*student, name, level)) for name in names]
            x = np.arange(len(names)) + index * width
            means = [v[0] if v else np.nan for v in values]
            errors = np.array([[v[0] - v[1], v[2] - v[0]] if v else [0, 0] for v in values]).T
            axis.bar(x, means, width, yerr=errors, capsize=2, label=" ".join(student))
        axis.set_xticks(np.arange(len(names)) + 0.4 - width / 2, names, rotation=45, ha="right", fontsize=7)
        axis.set_title(f"{level} shifts")
        axis.axhline(0, color="black", linewidth=0.6)
    axes[0, 0].set_ylabel("drop in success from clean")
    axes[0, -1].legend(fontsize=6)
    figure.tight_layout()
    figure.savefig(path)
    plt.close(figure)
    return path

