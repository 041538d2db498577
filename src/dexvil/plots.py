"""Figures drawn from results files alone (never re-running anything)."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read_metrics(run: Path) -> list[dict]:
    path = Path(run) / "metrics.jsonl"
    if not path.is_file():
        raise FileNotFoundError(f"{run} has no metrics.jsonl: train a run first.")
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def plot_learning_curve(run: Path, out: Path | None = None) -> Path:
    """Losses and held-out success against training samples; PNG beside the run by default."""
    run = Path(run)
    metrics = read_metrics(run)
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


def plot_dagger_curve(run: Path, out: Path | None = None) -> Path:
    """DAgger's student success per round against trajectories, wall time and gradient steps."""
    run = Path(run)
    path = run / "dagger.jsonl"
    if not path.is_file():
        raise FileNotFoundError(f"{run} has no dagger.jsonl: it is not a DAgger run.")
    rounds = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    out = Path(out) if out else run / "dagger_curve.png"
    figure, axes = plt.subplots(1, 3, figsize=(12, 3.6), dpi=110, sharey=True)
    success = [r["success_rate"] for r in rounds]
    for axis, key, label in zip(axes, ("trajectories", "wall_seconds", "steps"),
                                ("trajectories (aggregated)", "wall time (s)", "gradient steps")):
        axis.plot([r[key] for r in rounds], success, "o-", color="tab:green")
        for r in rounds:
            axis.annotate(f"β={r['beta']:.2g}", (r[key], r["success_rate"]), fontsize=7,
                          textcoords="offset points", xytext=(2, 4))
        axis.set_xlabel(label)
    axes[0].set_ylabel("student success (held out)")
    axes[0].set_ylim(-0.02, 1.05)
    figure.suptitle(f"{run.name}: DAgger")
    figure.tight_layout()
    figure.savefig(out)
    plt.close(figure)
    return out
