"""Every visual shift factor at both levels for every task, as the student's camera sees it: one PNG.

    python scripts/shift_grid.py [--size 64] [--seed 2000] [--out docs/results/shifts/shift_grid.png]

Rows are tasks; the first column is the clean frame, then each factor at easy and hard, all at the first frame
of the same episode seed (a training seed: no evaluation episode is drawn).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from dexvil.core.shifts import FACTORS, LEVELS
from dexvil.core.tasks import TASKS
from dexvil.sim.env import make_env


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--seed", type=int, default=2000)
    parser.add_argument("--out", default="docs/results/shifts/shift_grid.png")
    args = parser.parse_args()
    columns = [((), "easy", "clean")] + [((factor,), level, f"{factor}\n{level}") for factor in FACTORS
                                          for level in LEVELS]
    tasks = list(TASKS)
    figure, axes = plt.subplots(len(tasks), len(columns), figsize=(1.25 * len(columns), 1.45 * len(tasks)), dpi=110)
    for row, task in enumerate(tasks):
        for column, (shift, level, title) in enumerate(columns):
            env = make_env(task, size=args.size, frames=1, shift=shift, shift_level=level)
            obs, _ = env.reset(seed=args.seed)
            env.close()
            axis = axes[row, column]
            axis.imshow(obs["rgb"][-1], interpolation="nearest")
            axis.set_xticks([]), axis.set_yticks([])
            if row == 0:
                axis.set_title(title, fontsize=6)
            if column == 0:
                axis.set_ylabel(task, fontsize=8)
    figure.tight_layout()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out)
    print(out)


if __name__ == "__main__":
    main()
