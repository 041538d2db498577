"""One markdown table: every number of the paper's Fig. 4, Fig. 5 and Table I beside dexvil's, and the paired
comparisons the paper makes, from the result files alone; then the few-demo table beside 3D Diffusion Policy's.

A cell is scored on the test episodes where its runs have them (`dexvil.core.protocol`), with the validation episodes
from 100000 beside it; its interval is Wilson for one seed and the joint bootstrap for several
(`dexvil.core.intervals`). Results written before the protocol have only the validation episodes.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from dexvil.core.intervals import cell_interval, episode_matrix, paired_difference, wilson_interval, wording
from dexvil.experiments.plan import (
    EXPERIMENTS,
    FEW_DEMO_ABLATIONS,
    FEW_DEMO_CLASSES,
    LEROBOT_REFERENCE,
    PAPER_FEW_DEMO,
    PAPER_FIGURES,
    PAPER_TABLE1,
    TABLE1_CAMERAS,
    TABLE1_VIEWS,
)

SUMMARY = "summary.md"
HEADER = ("| experiment | task | run | paper | dexvil, test | per seed | expert, same episodes | student ÷ expert "
          "| validation, seeds 100000+ | seeds | frames | trajectories, gradient steps | wall time per seed |")
COMPARISONS = (("fig4", "", "dagger", "bc", "DAgger", "BC"), ("fig5", "", "touch", "no-touch", "touch", "no touch"),
               *(("table1", f" {view}", f"{view}/touch", f"{view}/no-touch", "touch", "no touch")
                 for view in TABLE1_CAMERAS))
"""The paper's claims A > B: (experiment, what else names the cell, run A, run B, A's and B's names in prose)."""


def paper_rows() -> list[tuple[str, str, str, str]]:
    """(experiment, task, run name, the paper's success) for every number the paper gives, in the paper's order."""
    rows = [(experiment, task, name, value) for (experiment, task, name), value in PAPER_FIGURES.items()]
    for touch, key in ((True, "touch"), (False, "no-touch")):
        rows += [("table1", "pen", f"{view}/{key}", f"{percent / 100:.2f}")
                 for view, percent in zip(TABLE1_VIEWS, PAPER_TABLE1[touch], strict=True)]
        rows += [("table1", "pen", f"{view}/{key}", "–") for view in TABLE1_CAMERAS if view not in TABLE1_VIEWS]
    return rows


def final_evaluation(result: dict) -> dict | None:
    """A run's final evaluation: on the test seeds where it has one, else (results written before the protocol)
    on the validation seeds from 100000 that earlier sweeps called final."""
    return result.get("test") or result.get("final")


def cell(runs: Sequence[dict], split: str) -> tuple[float, tuple[float, float], str] | None:
    """The mean success of a cell's runs on `split` ("test" or "validation") with its interval and a note of the
    episodes; None where the runs have no per-episode results there."""
    episodes = [r.get("per_episode", {}).get(split) for r in runs]
    if not all(episodes):
        return None
    matrix = episode_matrix(episodes)
    first, last = min(e["seed"] for e in episodes[0]), max(e["seed"] for e in episodes[0])
    return float(matrix.mean()), cell_interval(matrix), f"{matrix.shape[1]} episodes, seeds {first}-{last}"


def final_cell(runs: Sequence[dict]) -> tuple[float, tuple[float, float], str]:
    """A cell's final score: on the test episodes, else the validation ones, else (results of budgets without a
    final evaluation) the last per-round evaluation, with the seeds' range for several seeds (named as such)."""
    measured = cell(runs, "test") or cell(runs, "validation")
    if measured:
        return measured
    rates = [r["success_rate"] for r in runs]
    count = runs[0]["curve"][-1].get("eval_episodes", runs[0]["settings"]["eval_episodes"])
    if len(runs) == 1:
        return rates[0], wilson_interval(round(rates[0] * count), count), f"last round, {count} episodes"
    return float(np.mean(rates)), (min(rates), max(rates)), f"last round, {count} episodes; range over seeds"


def measured_cells(runs: Sequence[dict]) -> list[str]:
    """The dexvil cells of one row (see HEADER)."""
    runs = sorted(runs, key=lambda r: r["seed"])
    test = cell(runs, "test")
    validation = final_cell(runs) if test is None else cell(runs, "validation")
    per_seed = [final_evaluation(r) or {"success_rate": r["success_rate"]} for r in runs]
    expert = [r["test"]["expert_success_rate"] for r in runs if "test" in r]
    last = runs[0]["curve"][-1]
    return [_value(test), ", ".join(f"{p['success_rate']:.2f}" for p in per_seed),
            f"{expert[0]:.2f}" if expert else "–",
            f"{test[0] / expert[0]:.2f}" if expert and expert[0] else "–",
            _value(validation, bold=False), str(len(runs)),
            _joined(f"{r.get('size', r['settings']['size'])}²" for r in runs),
            f"{last['trajectories']}, {last.get('steps', '–')}", _wall_time(runs)]


def _wall_time(runs: Sequence[dict]) -> str:
    """The runs' wall time per seed in minutes: one number, or the range over seeds."""
    minutes = sorted(r["wall_seconds"] / 60 for r in runs)
    if round(minutes[0]) == round(minutes[-1]):
        return f"{minutes[0]:.0f} min"
    return f"{minutes[0]:.0f}-{minutes[-1]:.0f} min"


def _value(measured: tuple[float, tuple[float, float], str] | None, bold: bool = True) -> str:
    if measured is None:
        return "–"
    mean, (low, high), note = measured
    number = f"**{mean:.3f}**" if bold else f"{mean:.3f}"
    return f"{number} ({low:.3f}-{high:.3f}; {note})"


def _joined(values: Iterable[str]) -> str:
    return ", ".join(sorted(set(values)))


def comparisons(results: Sequence[dict]) -> list[str]:
    """The paper's claims (DAgger > BC, touch > no touch, in Table I from every view), one line per task, each from
    the paired difference on the same episodes: the test episodes where both cells have them, else the validation
    ones (named)."""
    lines = []
    for experiment, label, a_name, b_name, a_prose, b_prose in COMPARISONS:
        for task in sorted({r["task"] for r in results if r["experiment"] == experiment}):
            a, b = ([r for r in results if (r["experiment"], r["task"], r["name"]) == (experiment, task, name)]
                    for name in (a_name, b_name))
            for split in ("test", "validation"):
                if a and b and all(r.get("per_episode", {}).get(split) for r in a + b):
                    matrices = [episode_matrix([r["per_episode"][split] for r in runs]) for runs in (a, b)]
                    if matrices[0].shape[1] == matrices[1].shape[1]:
                        claim = wording(paired_difference(*matrices), a_prose, b_prose)
                        lines.append(f"- {experiment} {task}{label}, {split} episodes ({matrices[0].shape[1]}; "
                                     f"{len(a)} and {len(b)} seeds): {claim}")
                        break
    return lines


FEW_DEMO_HEADER = ("| task | run | Diffusion Policy (RGB), 3D DP's | DP3 (point cloud) | dexvil, protocol: best 5 on "
                   "validation | dexvil, final on test | per seed (protocol; test) | expert, same episodes | seeds "
                   "| epochs, gradient steps | wall time per seed |")


def few_demo_table(results: Sequence[dict]) -> list[str]:
    """The few-demo experiment's rows: the protocol's number (each seed's mean of its 5 best evaluations, here on
    validation seeds; mean ± std over seeds, as 3D Diffusion Policy reports it) and the honest one (the final
    checkpoint on the test episodes, with its interval), beside 3D Diffusion Policy's Table II."""
    runs: dict[tuple[str, str], list[dict]] = {}
    for result in results:
        if result["experiment"] == "few-demo":
            runs.setdefault((result["task"], result["name"]), []).append(result)
    if not runs:
        return []
    order = (*FEW_DEMO_CLASSES, *FEW_DEMO_ABLATIONS)
    sizes = _joined(f"{r['size']}²" for key in runs for r in runs[key])
    reference = (f" {LEROBOT_REFERENCE}: LeRobot's own DiffusionPolicy (scripts/lerobot_diffusion.sh) on the same "
                 "demonstrations, from RGB and proprioception (it has no input for touch), scored the same way."
                 if any(name == LEROBOT_REFERENCE for _, name in runs) else "")
    lines = ["", "10 demonstrations per task (3D Diffusion Policy's protocol, its Table II in %); every dexvil run "
             f"learns from RGB ({sizes}), proprioception and touch, with shift augmentation unless named.{reference}",
             "", FEW_DEMO_HEADER, "|---" * FEW_DEMO_HEADER.count(" | ") + "|---|"]
    for task, name in sorted(runs, key=lambda key: (key[0], order.index(key[1]) if key[1] in order else 99)):
        seeds = sorted(runs[task, name], key=lambda r: r["seed"])
        protocol = np.array([r["best5_validation"] for r in seeds])
        spread = f" ± {protocol.std(ddof=1):.2f}" if len(seeds) > 1 else ""
        paper = PAPER_FEW_DEMO.get(task, {})
        test = cell(seeds, "test")
        expert = [r["test"]["expert_success_rate"] for r in seeds if "test" in r]
        last = seeds[0]["curve"][-1]
        per_seed = ", ".join(f"{p:.2f}; {r['test']['success_rate']:.2f}" if "test" in r else f"{p:.2f}"
                             for p, r in zip(protocol, seeds))
        references = [paper.get("Diffusion Policy (RGB)", "–"), paper.get("DP3 (point cloud)", "–")]
        lines.append("| " + " | ".join([
            task, name.replace("/", ", "), *references,
            f"{protocol.mean():.2f}{spread}", _value(test), per_seed, f"{np.mean(expert):.2f}" if expert else "–",
            str(len(seeds)), f"{last['epoch']}, {last['steps']}", _wall_time(seeds)]) + " |")
    return lines


def write_summary(results: Sequence[dict], out: Path) -> Path:
    """`out` (markdown): one row per paper number, and per run dexvil has measured that the paper gives no number
    for, then the paired comparisons. Rows without results say so; table1's `*_no_table` views are dexvil's."""
    runs: dict[tuple[str, str, str], list[dict]] = {}
    for result in results:
        if result["experiment"] != "few-demo":  # its own table
            runs.setdefault((result["experiment"], result["task"], result["name"]), []).append(result)
    rows = paper_rows()
    known = {row[:3] for row in rows}
    rows += sorted((*key, "–") for key in runs if key not in known)
    budgets = _joined(r["budget"] for r in results)
    experts = _joined(f"{r['task']} {r.get('expert', 'hand_dapg')}" for r in results)
    title = (f"Every number of the paper beside dexvil's (budget {budgets}; experts: {experts}). dexvil: mean success "
             "over seeds of each final student, on the test episodes (dexvil.core.protocol, never read by a choice) and "
             "on the validation episodes from seed 100000; 95% interval: Wilson for one seed, a bootstrap "
             "resampling seeds and the shared episodes jointly for several. The expert column is the teacher on "
             "the same test episodes. The paper trained on 128² frames.")
    lines = [title, "", HEADER, "|---" * HEADER.count(" | ") + "|---|"]
    for experiment, task, name, paper in sorted(rows, key=lambda row: EXPERIMENTS.index(row[0])):
        measured = measured_cells(runs[experiment, task, name]) if (experiment, task, name) in runs else \
            ["not run yet"] + [""] * 8
        lines.append("| " + " | ".join([experiment, task, name.replace("/", ", "), paper, *measured]) + " |")
    claims = comparisons(results)
    if claims:
        lines += ["", "Paired differences on the same episodes (95% bootstrap: seeds apart, episodes jointly):", "",
                  *claims]
    lines += few_demo_table(results)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    return out
