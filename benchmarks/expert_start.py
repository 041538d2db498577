"""How much of a student's failure is its start: each run's final student scored on the same episodes twice, acting
from the first step, and taking over after the expert has acted for the first STEPS steps.

    python benchmarks/expert_start.py RUN [RUN…] [--steps 3] [--episodes 20] [--seed 10100]

A student whose success rises far with a few expert steps fails at the start of an episode, where nothing has
moved yet. For example, pen's diffusion policy predicts one chunk for every episode's first observation. The
expert acts from the compact state, which the student never sees. Seeds must be validation seeds
(`dexvil.core.protocol`), since this is a diagnosis that may steer a choice. One process, no workers: the
wrapper below is not sent anywhere. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from dexvil.core.config import RunConfig
from dexvil.core.errors import ConfigError
from dexvil.core.protocol import VALIDATION
from dexvil.data.hdf5 import DatasetError, open_hdf5
from dexvil.experts import load_expert
from dexvil.jobs.evaluate import evaluate_policy
from dexvil.networks.policy import StudentPolicy, read_run_config


class ExpertStart:
    """The expert for an episode's first `steps` steps, then the student (shown only its own observation)."""

    def __init__(self, student: StudentPolicy, expert, steps: int) -> None:
        self.student, self.expert, self.steps = student, expert, steps

    def reset(self) -> None:
        self.student.reset()
        self.expert.reset()
        self.t = 0

    def act(self, obs: dict) -> np.ndarray:
        self.t += 1
        if self.t <= self.steps:
            return self.expert.act(obs)
        return self.student.act({key: value for key, value in obs.items() if key != "state"})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", type=Path, nargs="+", help="run folders from `dexvil train`")
    parser.add_argument("--steps", type=int, default=3, help="steps the expert acts first")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=10100, help="first validation seed")
    parser.add_argument("--variant", default=None, help="the expert (default: the run's dataset's, else hand_dapg)")
    args = parser.parse_args()
    try:
        VALIDATION.check(args.seed, args.episodes, "A diagnosis of runs")
    except ConfigError as error:
        parser.error(str(error))
    print(f"| run | success | with the expert's first {args.steps} steps | episodes |")
    print("|---|---|---|---|")
    for run in args.runs:
        config = read_run_config(run)
        variant = args.variant or _dataset_expert(config) or "hand_dapg"
        expert = load_expert(config.env.task, variant)
        rates = []
        for steps in (0, args.steps):
            policy = ExpertStart(StudentPolicy.load(run), expert, steps)
            summary, _ = evaluate_policy(config.env, policy, args.episodes, seed=args.seed, workers=1,
                                         progress=False)
            rates.append(summary.success_rate)
        print(f"| {run} | {rates[0]:.2f} | {rates[1]:.2f} | {args.episodes} from seed {args.seed} |")


def _dataset_expert(config: RunConfig) -> str | None:
    """The expert variant that collected the run's dataset, where the run has one and it is readable."""
    try:
        with open_hdf5(Path(config.algo_config["dataset"])) as file:
            return json.loads(file["data"].attrs["collection"]).get("expert")
    except (OSError, KeyError, TypeError, ValueError, DatasetError):
        return None


if __name__ == "__main__":
    main()
