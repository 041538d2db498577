"""The paper's experiments as data: budgets, and the runs each experiment is made of.

Light to import (no torch, no MuJoCo): the CLI reads it to build its help.
Runs are executed by `dexvil.experiments.reproduce`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from dexvil.core.errors import ConfigError
from dexvil.core.jsonio import read_json
from dexvil.core.shifts import FACTORS
from dexvil.core.tasks import get_task

EXPERIMENTS = ("fig4", "fig5", "table1", "few-demo", "randomized")
TABLE1_VIEWS = ("view_1", "view_2", "view_3", "view_4", "view_5", "vil_camera")
"""Table I's six pen viewpoints; the sixth is `vil_camera`, the camera of every other experiment."""
TABLE1_SEE_THROUGH = ("view_3_no_table", "view_5_no_table")
"""view_3 and view_5 with the table hidden from the camera: both sit below the opaque table top, which is all they
see in the shipped scene; these extra columns (not in the paper) test whether the authors' renderer saw through it."""
TABLE1_CAMERAS = TABLE1_VIEWS + TABLE1_SEE_THROUGH
"""Every camera Table I is run on."""
PAPER_TABLE1 = {False: (88, 91, 88, 83, 76, 91), True: (89, 93, 93, 87, 84, 93)}
"""The paper's Table I, success % per view, without and with touch (contact sensing)."""
PAPER_FIGURES = {
    ("fig4", "door", "bc"): "close to 1.00", ("fig4", "door", "dagger"): "close to 1.00",
    ("fig4", "door", "visual-rl"): "far below",
    ("fig4", "hammer", "bc"): "close to 1.00", ("fig4", "hammer", "dagger"): "close to 1.00",
    ("fig4", "hammer", "visual-rl"): "far below",
    ("fig4", "pen", "bc"): "0.70", ("fig4", "pen", "dagger"): "0.85", ("fig4", "pen", "visual-rl"): "far below",
    ("fig4", "relocate", "bc"): "–", ("fig4", "relocate", "dagger"): "0.83",
    ("fig4", "relocate", "visual-rl"): "far below",
    ("fig5", "pen", "touch"): "0.93 (Table I, vil_camera)", ("fig5", "pen", "no-touch"): "0.91 (Table I, vil_camera)",
    ("fig5", "relocate", "touch"): "0.83", ("fig5", "relocate", "no-touch"): "0.76",
}
"""The paper's Fig. 4 and Fig. 5 at their last point, (experiment, task, run name) -> success as the paper states it
(its text for pen and relocate; door and hammer read off its curves; visual RL is far below imitation everywhere)."""
FEW_DEMO_CLASSES = ("visuomotor", "diffusion", "act")
"""The few-demo experiment's policy classes, each with shift augmentation and touch, at every seed."""
FEW_DEMO_ABLATIONS = ("visuomotor/no-augment", "visuomotor/no-touch", "diffusion/no-touch", "act/no-touch")
"""Its runs at seed 0 only: the paper's network without augmentation, and each class without touch."""
LEROBOT_REFERENCE = "lerobot-diffusion"
"""The few-demo run of LeRobot's own DiffusionPolicy (scripts/lerobot_diffusion.sh, in a side venv), the reference a
user would pick instead: its row sits beside dexvil's classes in the sweep's table."""
PAPER_FEW_DEMO = {"hammer": {"Diffusion Policy (RGB)": "48 ± 17", "DP3 (point cloud)": "100 ± 0"},
                  "door": {"Diffusion Policy (RGB)": "50 ± 5", "DP3 (point cloud)": "62 ± 4"},
                  "pen": {"Diffusion Policy (RGB)": "25 ± 4", "DP3 (point cloud)": "43 ± 6"}}
"""3D Diffusion Policy (Ze et al., RSS 2024), Table II: success % of 10 demonstrations, mean ± std of 3 seeds,
each the mean of its 5 best evaluations (relocate is not reported)."""
RANDOMIZED_HELD_OUT = "table_texture"
"""The factor the randomized experiment's `held-out` student never sees in training: does randomising colours,
lights, cameras and clutter carry over to a texture it has not met?"""
RANDOMIZED_LEVEL = "hard"
"""How far the randomized experiment's rollouts are shifted: `hard`, whose ranges hold `easy`'s (but for the
distractor count)."""
RESULT = "result.json"
TEST_EPISODES_FILE = "test_episodes.json"
"""Beside a result.json: the final student's per-episode results on the test seeds (`dexvil.core.protocol.TEST`),
each with the expert's success on the same episode."""
VALIDATION_EPISODES_FILE = "validation_episodes.json"
"""Beside a result.json: the final student's per-episode results on the validation seeds from
`dexvil.core.protocol.VALIDATION_FINAL_SEED` (the set earlier sweeps called final)."""
FINAL_EPISODES = "final_episodes.json"
"""The per-episode file of results written before the protocol: the final student on seeds 100000+ (validation)."""


@dataclass(frozen=True)
class ClassRecipe:
    """A policy class's settings in the few-demo experiment, where they depart from its defaults."""

    options: tuple[tuple[str, object], ...] = ()
    """(option, value) of the class's own options (`--policy`'s flags)"""
    ema: float = 0.0
    """decay of the weights' moving average (`--ema`; 0: none)"""
    encoder_from: str | None = None
    """the policy class whose run of the same task, seed and touch this class's frame encoder and feature layer
    start from (`--init-encoder`); that run goes first in the plan, and its training time counts in this run's
    wall time. None: a fresh encoder"""


DIFFUSION_RECIPE = ClassRecipe(options=(("prediction", "sample"), ("horizon", 4), ("action_steps", 3)), ema=0.999,
                               encoder_from="visuomotor")
"""3D Diffusion Policy's Adroit recipe (its dp3.yaml: the clean chunk predicted, chunks of 4 actions with 3
executed, an EMA of the weights), its frame encoder starting from the same seed's trained paper network. Chosen on
validation seeds (docs/results/few-demo-study/): with dp3's recipe the door run succeeds in 20, 19 and 20 of 20
validation episodes at epochs 20-60, with Chi et al.'s noise prediction and chunks of 16 in none of 20 at every
evaluation to epoch 200; on pen dp3's recipe falls to 0.02 of 50 by epoch 60, since its own encoder does not read
the goal in the first frame, and with the paper network's encoder it holds 0.26-0.40 to epoch 300 (door: 20 of 20
at epoch 20 either way)."""


@dataclass(frozen=True)
class FewDemo:
    """The few-demo experiment's budget: 10 demonstrations, frames at 84² (3D Diffusion Policy's protocol)."""

    demos: int = 10
    size: int = 84
    epochs: int = 300
    eval_every: int = 20
    """Epochs between evaluations on validation seeds (the protocol's number: the mean of the 5 best)."""
    eval_episodes: int = 20
    test_episodes: int = 200
    """Test episodes of the final checkpoint (the honest number)."""
    batch_size: int = 64
    recipes: tuple[tuple[str, ClassRecipe], ...] = (("diffusion", DIFFUSION_RECIPE),)
    """(policy class, its recipe) where a class departs from its defaults in this experiment"""

    def recipe(self, policy: str) -> ClassRecipe:
        return dict(self.recipes).get(policy, ClassRecipe())


@dataclass(frozen=True)
class Budget:
    """How big each run is."""

    size: int
    rounds: int
    """DAgger/BC rounds, round 0 included."""
    episodes_per_round: int
    epochs_per_round: int
    eval_episodes: int
    rl_timesteps: int
    rl_n_steps: int
    rl_envs: int
    rl_ppo_epochs: int
    lr_schedule: str = "constant"
    """BC and DAgger's learning-rate schedule (per round: each round decays from the full rate)."""
    expert: str = "hand_dapg"
    """The teacher's variant."""
    batch_size: int = 128
    workers: int = 2
    test_episodes: int = 0
    """Test episodes (`dexvil.core.protocol.TEST`) for each run's final student, scored once; 0: none."""
    validation_final_episodes: int = 0
    """Validation episodes (from `dexvil.core.protocol.VALIDATION_FINAL_SEED`) for each run's final student too."""
    rl_seeds: int | None = None
    """Seeds of the visual-RL baseline (default: as many as the other runs)."""
    rl_wall_matched: bool = False
    """Visual RL trains for the wall time of the same task and seed's fig4 DAgger run (not `rl_timesteps`)."""
    few_demo: FewDemo = FewDemo()
    """The few-demo experiment's own budget."""
    per_task: tuple[tuple[str, dict[str, object]], ...] = ()
    """(task, {field: value}) where a task departs from the fields above."""

    def for_task(self, task: str) -> Budget:
        """This budget as `task` runs it."""
        return replace(self, **dict(self.per_task).get(task, {}))


BUDGETS: dict[str, Budget] = {
    # Seconds: every code path once, for CI.
    "smoke": Budget(size=32, rounds=2, episodes_per_round=1, epochs_per_round=1, eval_episodes=1, rl_timesteps=64,
                    rl_n_steps=32, rl_envs=1, rl_ppo_epochs=1, batch_size=64, workers=1, test_episodes=2,
                    validation_final_episodes=1, few_demo=FewDemo(demos=2, size=32, epochs=1, eval_every=1,
                                                                  eval_episodes=1, test_episodes=2, batch_size=32),
                    per_task=(("pen", {"lr_schedule": "cosine"}),)),
    # One figure for one task in well under 2 hours on a 2-core CPU (see docs/results/README.md for wall times).
    "cpu": Budget(size=64, rounds=4, episodes_per_round=20, epochs_per_round=3, eval_episodes=30, rl_timesteps=20_000,
                  rl_n_steps=512, rl_envs=2, rl_ppo_epochs=3),
    # The paper's setting at 64², every choice read on validation seeds (docs/protocol.md): 5 rounds of 40
    # trajectories, 3 epochs per round on the aggregate. Pen learns from hand_vil's pen.pickle_cp (hand_dapg's pen
    # expert succeeds less often in this simulator) on 5 rounds of 100 trajectories with a decayed rate (cosine):
    # at 200 trajectories and the constant rate its students ended wherever the rate's swing left them. Relocate
    # trains 15 epochs per round for 9 rounds (360 trajectories): its validation curves (docs/results/cpu-long/
    # relocate-budget/, seeds 100000-100099) level off from 280 trajectories on. Visual RL gets the wall time of
    # its task's DAgger run. Each final student: 500 test episodes, 100 validation episodes. Table I runs pen's
    # DAgger from each view.
    "cpu-long": Budget(size=64, rounds=5, episodes_per_round=40, epochs_per_round=3, eval_episodes=50,
                       rl_timesteps=20_000, rl_n_steps=512, rl_envs=2, rl_ppo_epochs=3, test_episodes=500,
                       validation_final_episodes=100, rl_seeds=1, rl_wall_matched=True,
                       per_task=(("pen", {"expert": "hand_vil_cp", "episodes_per_round": 100,
                                          "lr_schedule": "cosine"}),
                                 ("relocate", {"epochs_per_round": 15, "rounds": 9}))),
    # The authors' settings: for a GPU machine.
    # The few-demo experiment as 3D Diffusion Policy ran it: 3000 epochs, 20 episodes every 200.
    "paper": Budget(size=128, rounds=10, episodes_per_round=50, epochs_per_round=10, eval_episodes=100,
                    rl_timesteps=1_000_000, rl_n_steps=2048, rl_envs=8, rl_ppo_epochs=10, workers=8,
                    few_demo=FewDemo(epochs=3000, eval_every=200, test_episodes=500, batch_size=128)),
}


def experiment_names() -> tuple[str, ...]:
    """What `dexvil reproduce` runs: the experiments and the robustness table."""
    return (*EXPERIMENTS, "robustness")


def budget_names() -> tuple[str, ...]:
    return tuple(BUDGETS)


@dataclass(frozen=True)
class RunSpec:
    """One run of an experiment."""

    experiment: str
    task: str
    name: str
    """dagger | bc | visual-rl (fig4); touch | no-touch (fig5); <view>/touch | <view>/no-touch (table1);
    <policy class>[/no-augment | /no-touch] (few-demo); all | held-out (randomized)."""
    seed: int

    def title(self) -> str:
        """e.g. fig5 pen touch seed 0."""
        return f"{self.experiment} {self.task} {self.name} seed {self.seed}"

    def folder(self, root: Path) -> Path:
        """Where the run's result.json lives."""
        return Path(root) / self.experiment / self.task / self.name / f"seed{self.seed}"

    def student_view(self) -> tuple[str, bool]:
        """The camera an imitation run's student learns from and whether it feels touch (table1: `<view>/<touch>`)."""
        if self.experiment == "table1":
            view, touch = self.name.split("/")
            return view, touch == "touch"
        return "vil_camera", not self.name.endswith("no-touch")

    def randomization(self) -> tuple[str, str]:
        """(factors, level) the run's DAgger rollouts, round 0's expert data included, are drawn under: none, or
        a randomized run's (every factor, or all but `RANDOMIZED_HELD_OUT`, at `RANDOMIZED_LEVEL`)."""
        if self.experiment != "randomized":
            return "", "easy"
        factors = [factor for factor in FACTORS if self.name == "all" or factor != RANDOMIZED_HELD_OUT]
        return ",".join(factors), RANDOMIZED_LEVEL

    def few_demo_student(self) -> tuple[str, str, bool]:
        """(policy class, augmentation, touch) of a few-demo run."""
        policy, _, ablation = self.name.partition("/")
        return policy, "none" if ablation == "no-augment" else "shift", ablation != "no-touch"

    def few_demo_class_run(self, policy: str) -> RunSpec:
        """This few-demo run's counterpart of class `policy`: the same task, seed and touch."""
        return replace(self, name=policy if self.few_demo_student()[2] else f"{policy}/no-touch")

    def same_as(self) -> RunSpec | None:
        """The run this one is (same algorithm, camera, data and seed), trained once: fig5's touch run is fig4's
        DAgger run, and Table I's `vil_camera` cells are fig5's runs."""
        if self.experiment == "fig5" and self.name == "touch":
            return RunSpec("fig4", self.task, "dagger", self.seed)
        camera, touch = self.student_view()
        if self.experiment == "table1" and camera == "vil_camera":
            return RunSpec("fig5", self.task, "touch" if touch else "no-touch", self.seed)
        return None

    def run_folder(self, root: Path) -> Path:
        """Where the run trains (its twin's folder, for a run that is `same_as` another)."""
        twin = self.same_as()
        return twin.run_folder(root) if twin else self.folder(root) / "run"


def plan(experiment: str, tasks: tuple[str, ...], seeds: int, rl_seeds: int | None = None,
         views: tuple[str, ...] = TABLE1_CAMERAS) -> list[RunSpec]:
    """The runs of `experiment` (table1 is pen only, on `views`); visual RL with `rl_seeds` seeds (default: `seeds`)."""
    if experiment not in EXPERIMENTS:
        raise ConfigError(f"Unknown experiment {experiment!r}: choose one of {', '.join(EXPERIMENTS)}.")
    for task in tasks:
        get_task(task)
    unknown = [view for view in views if view not in TABLE1_CAMERAS]
    if unknown:
        raise ConfigError(f"Unknown Table I view {unknown[0]!r}: choose from {', '.join(TABLE1_CAMERAS)}.")
    if experiment == "fig4":
        names = ("bc", "dagger", "visual-rl")
    elif experiment == "fig5":
        names = ("touch", "no-touch")
    elif experiment == "randomized":
        names = ("all", "held-out")
    elif experiment == "few-demo":
        return [RunSpec(experiment, task, name, seed) for task in tasks
                for name in (*FEW_DEMO_CLASSES, *FEW_DEMO_ABLATIONS)
                for seed in range(seeds if name in FEW_DEMO_CLASSES else 1)]
    else:
        tasks, names = ("pen",), tuple(f"{view}/{touch}" for view in TABLE1_CAMERAS if view in views
                                       for touch in ("touch", "no-touch"))
    return [RunSpec(experiment, task, name, seed) for task in tasks for name in names
            for seed in range(seeds if name != "visual-rl" or rl_seeds is None else min(seeds, rl_seeds))]


def read_results(root: Path) -> list[dict]:
    """Every result.json of the sweep at `root`, in its experiments' folders (another sweep kept inside it, such as
    docs/results/cpu-long in docs/results, is not part of it), each with its per-episode results beside it under
    "per_episode": {"test": [...], "validation": [...]} (where the files exist)."""
    results = []
    for experiment in EXPERIMENTS:
        for path in sorted((Path(root) / experiment).rglob(RESULT)):
            result = read_json(path, "rerun that experiment's run, or restore the file")
            files = {"test": TEST_EPISODES_FILE,
                     "validation": VALIDATION_EPISODES_FILE if "test" in result else FINAL_EPISODES}
            result["per_episode"] = {split: read_json(path.parent / name, "rerun that run's final evaluation")
                                     for split, name in files.items() if (path.parent / name).is_file()}
            results.append(result)
    return results
