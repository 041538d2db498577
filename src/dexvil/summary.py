"""One markdown table: every number of the paper's Fig. 4, Fig. 5 and Table I beside dexvil's, from result.json alone."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from dexvil.evaluate import seed_bootstrap_interval
from dexvil.experiments import EXPERIMENTS, PAPER_FIGURES, PAPER_TABLE1, TABLE1_CAMERAS, TABLE1_VIEWS

SUMMARY = "summary.md"
HEADER = ("| experiment | task | run | paper | dexvil | per seed | seeds | expert | frames | trajectories, "
          "gradient steps | wall time per seed |")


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


def final_point(result: dict) -> tuple[float, int]:
    """A run's success and episode count: its final evaluation where the budget has one, else its last
    per-round evaluation."""
    final = final_evaluation(result)
    if final:
        return final["success_rate"], final["episodes"]
    return result["success_rate"], result["curve"][-1].get("eval_episodes", result["settings"]["eval_episodes"])


def measured_cells(runs: Sequence[dict]) -> list[str]:
    """The dexvil cells of one row: mean over seeds with its 95% two-level bootstrap interval, each seed's value, the
    seed count, expert, frame size, the last point's trajectories and gradient steps, and wall time per seed."""
    runs = sorted(runs, key=lambda r: r["seed"])
    rates, episodes = zip(*(final_point(r) for r in runs))
    low, high = seed_bootstrap_interval(rates, episodes)
    per_seed = ", ".join(f"{rate:.2f}" for rate in rates)
    n_episodes = sorted(set(episodes))
    minutes = sorted(r["wall_seconds"] / 60 for r in runs)
    wall = f"{minutes[0]:.0f} min" if round(minutes[0]) == round(minutes[-1]) else \
        f"{minutes[0]:.0f}-{minutes[-1]:.0f} min"
    last = runs[0]["curve"][-1]
    each = " each" if len(runs) > 1 else ""
    return [f"**{np.mean(rates):.2f}** ({low:.2f}-{high:.2f})",
            f"{per_seed} ({'/'.join(map(str, n_episodes))} episodes{each})", str(len(runs)),
            _joined(r.get("expert", "hand_dapg") for r in runs),  # results written before the expert was recorded
            _joined(f"{r.get('size', r['settings']['size'])}²" for r in runs),
            f"{last['trajectories']}, {last.get('steps', '–')}", wall]


def _joined(values: Iterable[str]) -> str:
    return ", ".join(sorted(set(values)))


def write_summary(results: Sequence[dict], out: Path) -> Path:
    """`out` (markdown): one row per paper number, and per run dexvil has measured that the paper gives no number for.

    Rows without results say so; table1's `*_no_table` views are dexvil's (the paper has no such column).
    """
    runs: dict[tuple[str, str, str], list[dict]] = {}
    for result in results:
        runs.setdefault((result["experiment"], result["task"], result["name"]), []).append(result)
    rows = paper_rows()
    known = {row[:3] for row in rows}
    rows += sorted((*key, "–") for key in runs if key not in known)
    budgets = _joined(r["budget"] for r in results)
    title = (f"Every number of the paper beside dexvil's (budget {budgets}). dexvil: mean success over seeds at the "
             "last point, the final held-out evaluation where the budget has one, with a 95% interval resampling "
             "seeds, then each seed's episodes. The paper trained on 128² frames.")
    lines = [title, "", HEADER, "|---" * HEADER.count(" | ") + "|---|"]
    for experiment, task, name, paper in sorted(rows, key=lambda row: EXPERIMENTS.index(row[0])):
        measured = measured_cells(runs[experiment, task, name]) if (experiment, task, name) in runs else \
            ["not run yet"] + [""] * 6
        lines.append("| " + " | ".join([experiment, task, name.replace("/", ", "), paper, *measured]) + " |")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    return out
