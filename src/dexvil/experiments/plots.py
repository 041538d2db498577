"""Figures drawn from results files alone (never re-running anything)."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np

from dexvil.core.errors import MissingFileError

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib import ticker

from dexvil.data.metrics import DAGGER_ROUNDS, METRICS, RoundRecord, read_metrics


def _records(run: Path, name: str, hint: str) -> list[dict]:
    path = Path(run) / name
    if not path.is_file():
        raise MissingFileError(f"{run} has no {name}: {hint}.")
    return read_metrics(path)


def plot_learning_curve(run: Path, out: Path | None = None) -> Path:
    """Losses and held-out success against training samples; PNG beside the run by default."""
    run = Path(run)
    metrics = _records(run, METRICS, "train a run first")
    out = Path(out) if out else run / "learning_curve.png"
    samples = [m["samples"] for m in metrics]
    figure, loss_axis = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    loss_axis.plot(samples, [m["train_loss"] for m in metrics], "o-", color="tab:blue", label="train loss")
    valid = [(m["samples"], m["valid_loss"]) for m in metrics if m.get("valid_loss") is not None]
    if valid:
        loss_axis.plot(*zip(*valid), "s--", color="tab:cyan", label="validation loss")
    loss_axis.set_xlabel("training samples")
    loss_axis.set_ylabel("loss (Gaussian NLL or MSE)")
    handles, labels = loss_axis.get_legend_handles_labels()
    success = [(m["samples"], m["success_rate"]) for m in metrics if m.get("success_rate") is not None]
    if success:
        success_axis = loss_axis.twinx()
        success_axis.plot(*zip(*success), "D-", color="tab:green", label="held-out success")
        success_axis.set_ylim(-0.02, 1.02)
        success_axis.set_ylabel("success rate")
        more_handles, more_labels = success_axis.get_legend_handles_labels()
        handles, labels = handles + more_handles, labels + more_labels
    loss_axis.legend(handles, labels, loc="center right")
    loss_axis.set_title(f"{run.name}: learning curve")
    figure.tight_layout()
    figure.savefig(out)
    plt.close(figure)
    return out


def plot_comparison(runs: list[Path], out: Path) -> Path:
    """Held-out success of several runs against gradient steps and training time, each evaluation with its Wilson
    95% interval: one line per run, labelled by its folder."""
    runs = [Path(run) for run in runs]
    names_clash = len({run.name for run in runs}) < len(runs)
    figure, axes = _success_pair()
    for run in runs:
        evaluations = [m for m in _records(run, METRICS, "train a run first") if m.get("success_rate") is not None]
        if not evaluations:
            raise MissingFileError(f"{run} has no held-out evaluation to compare: train it with --eval-episodes N.")
        success = [m["success_rate"] for m in evaluations]
        low, high = zip(*(m["success_ci95"] for m in evaluations))
        label = str(run) if names_clash else run.name
        below = [rate - bound for rate, bound in zip(success, low)]
        above = [bound - rate for rate, bound in zip(success, high)]
        for axis, key in zip(axes, ("step", "train_seconds")):
            axis.errorbar([m[key] for m in evaluations], success, yerr=[below, above], fmt="o-", capsize=3,
                          label=label)
    return _save_success_pair(figure, axes, ("gradient steps", "training time (s)"),
                              "held-out success (95% Wilson interval)", Path(out))


def _success_pair() -> tuple[plt.Figure, np.ndarray]:
    """A figure of two side-by-side axes sharing a held-out success scale."""
    return plt.subplots(1, 2, figsize=(10, 3.8), dpi=110, sharey=True)


def _save_success_pair(figure: plt.Figure, axes: np.ndarray, xlabels: tuple[str, str], title: str, out: Path) -> Path:
    """Label and title a `_success_pair` figure, then write it to `out` as PNG."""
    for axis, label in zip(axes, xlabels):
        axis.set_xlabel(label)
    axes[0].set_ylabel("held-out success")
    axes[0].set_ylim(-0.02, 1.05)
    axes[0].legend(loc="best", fontsize=8)
    figure.suptitle(title, fontsize=10)
    figure.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out)
    plt.close(figure)
    return out


def plot_dagger_curve(run: Path, out: Path | None = None) -> Path:
    """DAgger's student success per round against trajectories, wall time and gradient steps."""
    run = Path(run)
    rounds = [RoundRecord.from_dict(values) for values in _records(run, DAGGER_ROUNDS, "it is not a DAgger run")]
    out = Path(out) if out else run / "dagger_curve.png"
    figure, axes = plt.subplots(1, 3, figsize=(12, 3.6), dpi=110, sharey=True)
    success = [r.success_rate for r in rounds]
    shifted = [r.shifted_success_rate for r in rounds]
    has_shifted = all(rate is not None for rate in shifted)
    for axis, key, label in zip(axes, ("trajectories", "wall_seconds", "steps"),
                                ("trajectories (aggregated)", "wall time (s)", "gradient steps")):
        axis.plot([getattr(r, key) for r in rounds], success, "o-", color="tab:green", label="clean")
        if has_shifted:
            axis.plot([getattr(r, key) for r in rounds], shifted, "s--", color="tab:orange", label="under --eval-shift")
        for r in rounds:
            axis.annotate(f"β={r.beta:.2g}", (getattr(r, key), r.success_rate), fontsize=7,
                          textcoords="offset points", xytext=(2, 4))
        axis.set_xlabel(label)
    axes[0].set_ylabel("student success (held out)")
    if has_shifted:
        axes[0].legend(loc="best", fontsize=8)
    axes[0].set_ylim(-0.02, 1.05)
    figure.suptitle(f"{run.name}: DAgger")
    figure.tight_layout()
    figure.savefig(out)
    plt.close(figure)
    return out


def plot_reproduction(root: Path) -> list[Path]:
    """Fig. 4 and Fig. 5 PNGs per task, Table I (markdown, and its views' curves with and without touch) and the
    summary beside the paper as markdown, from the result.json files under `root`; the robustness table and figure
    where `root` has scored cells."""
    from dexvil.experiments.plan import read_results
    from dexvil.experiments.robustness import scored_cells, write_robustness
    from dexvil.experiments.summary import SUMMARY, write_summary

    results = read_results(root)
    if not results:
        raise MissingFileError(f"{root} has no result.json files: run `dexvil reproduce` first.")
    written = []
    for experiment in ("fig4", "fig5", "few-demo", "randomized"):
        for task in sorted({r["task"] for r in results if r["experiment"] == experiment}):
            runs = [r for r in results if r["experiment"] == experiment and r["task"] == task]
            x = "epoch" if experiment == "few-demo" else "trajectories"
            written.append(_plot_curves(runs, Path(root) / experiment / f"{experiment}_{task}.png",
                                        f"{experiment}: {task}", x))
    table = [r for r in results if r["experiment"] == "table1"]
    if table:
        written.append(_write_table1(table, Path(root) / "table1" / "table1.md"))
    for touch in ("touch", "no-touch"):  # each view's validation curve, with touch and without
        views = [r for r in table if r["name"].endswith(f"/{touch}")]
        if views:
            written.append(_plot_curves(views, Path(root) / "table1" / f"table1_pen_{touch}.png",
                                        f"table1: pen, {touch.replace('-', ' ')}"))
    written.append(write_summary(results, Path(root) / SUMMARY))
    if scored_cells(root):
        written += write_robustness(root)
    return written


def _plot_curves(runs: list[dict], out: Path, title: str, x_key: str = "trajectories") -> Path:
    """Success against trajectories (the few-demo experiment: epochs) and against wall time, one line per run
    name: the mean over seeds of each per-round evaluation with the seeds' range (Wilson for one seed); a diamond marks the final student's score
    with the summary's interval (`dexvil.experiments.summary.cell`), on the test episodes where the runs have them."""
    from dexvil.core.intervals import wilson_interval
    from dexvil.experiments.summary import cell

    figure, axes = _success_pair()
    for name in sorted({r["name"] for r in runs}):
        named = [r for r in runs if r["name"] == name]
        curves = [r["curve"] for r in named]
        points = min(len(c) for c in curves)
        success = np.array([[c[i]["success_rate"] for i in range(points)] for c in curves])
        if len(curves) == 1:
            counts = [curves[0][i].get("eval_episodes", named[0]["settings"]["eval_episodes"])
                      for i in range(points)]
            bands = np.array([wilson_interval(round(rate * n), n) for rate, n in zip(success[0], counts)])
        else:
            bands = np.stack([success.min(axis=0), success.max(axis=0)], axis=1)
        final = cell(named, "test") or cell(named, "validation")
        for axis, key in zip(axes, (x_key, "wall_seconds")):
            x = np.array([[c[i][key] for i in range(points)] for c in curves]).mean(axis=0)
            line, = axis.plot(x, success.mean(axis=0), "o-", label=f"{name} ({len(curves)} seed(s))")
            axis.fill_between(x, bands[:, 0], bands[:, 1], color=line.get_color(), alpha=0.2)
            shifted = [[c[i].get("shifted_success_rate") for i in range(points)] for c in curves]
            if all(rate is not None for rates in shifted for rate in rates):  # a randomised run's own shifts
                axis.plot(x, np.array(shifted).mean(axis=0), "s--", color=line.get_color(),
                          label=f"{name}, under its training shifts")
            if final:
                rate, (low, high), _ = final
                axis.errorbar([x[-1]], [rate], yerr=[[rate - low], [high - rate]], fmt="D", color=line.get_color(),
                              capsize=3, markersize=5)
    low, high = axes[0].dataLim.intervalx
    spans_decades = x_key == "trajectories" and low > 0 and high / low > 20
    if spans_decades:  # visual RL's thousands of episodes beside imitation's tens to hundreds
        axes[0].set_xscale("log")
        axes[0].xaxis.set_major_formatter(ticker.ScalarFormatter())
        axes[0].xaxis.set_minor_formatter(ticker.NullFormatter())
    x_label = {"epoch": "epochs", "trajectories": "trajectories (log scale)" if spans_decades else "trajectories"}
    return _save_success_pair(figure, axes, (x_label.get(x_key, x_key), "wall time (s)"),
                              f"{title}: per-round mean, band: range over seeds (one seed: Wilson 95 %); "
                              "◆ final student (test episodes where scored)", out)


def _write_table1(runs: list[dict], out: Path) -> Path:
    """Markdown: success % per pen view, without and with touch, beside the paper's Table I."""
    from dexvil.experiments.plan import PAPER_TABLE1, TABLE1_CAMERAS, TABLE1_SEE_THROUGH
    from dexvil.experiments.summary import final_cell

    def measured(view: str, touch: str) -> str:
        cell_runs = [r for r in runs if r["name"] == f"{view}/{touch}"]
        if not cell_runs:
            return "–"
        rate, (low, high), _ = final_cell(cell_runs)
        return f"{100 * rate:.0f} ({100 * low:.0f}-{100 * high:.0f}, n={len(cell_runs)})"

    budget = sorted({r["budget"] for r in runs})
    split = "test" if all("test" in r for r in runs) else "validation (seeds 100000+)"
    title = (f"Table I, pen: success % of each view's final student by viewpoint (budget {', '.join(budget)}; "
             f"{split} episodes; mean over seeds, its 95% interval (Wilson for one seed), seeds n).")
    lines = [title, "",
             "| | " + " | ".join(TABLE1_CAMERAS) + " |", "|---" * (len(TABLE1_CAMERAS) + 1) + "|"]
    for touch, label in ((False, "without touch"), (True, "with touch")):
        key = "touch" if touch else "no-touch"
        paper = [str(p) for p in PAPER_TABLE1[touch]] + ["–"] * len(TABLE1_SEE_THROUGH)
        lines.append(f"| dexvil, {label} | " + " | ".join(measured(v, key) for v in TABLE1_CAMERAS) + " |")
        lines.append(f"| paper, {label} | " + " | ".join(paper) + " |")
    see_through = (f"{' and '.join(TABLE1_SEE_THROUGH)}: view_3 and view_5 with the table hidden from the camera "
                   "(dexvil's option, not in the paper); in the shipped scene both see only the table's underside.")
    lines += ["", see_through]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    return out


def contact_sheet(dataset: Path, cameras: tuple[str, ...], out: Path, demo: str = "demo_0", step: int = 0) -> Path:
    """One frame of `demo` from each camera of `dataset`, side by side and labelled."""
    import h5py

    with h5py.File(dataset, "r") as file:
        frames = [file[f"data/{demo}/obs/{camera}_image"][step] for camera in cameras]
    figure, axes = plt.subplots(1, len(cameras), figsize=(2.2 * len(cameras), 2.5), dpi=110)
    for axis, camera, frame in zip(axes, cameras, frames):
        axis.imshow(frame, interpolation="nearest")
        axis.set_title(camera, fontsize=9)
        axis.axis("off")
    figure.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out)
    plt.close(figure)
    return out
