"""The options of the built-in algorithms, as plain dataclasses (light: the CLI builds its flags from them).

Each field's docstring is its `--help` text; a field's metadata may rename its flag ("flag") or name a
parser ("parse": "workers" takes a number or auto).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from dexvil.algos.beta import BetaSchedule
from dexvil.core.config import RunSettings
from dexvil.core.shifts import Level
from dexvil.core.tasks import DEFAULT_VARIANT, FRAME_SIZE


@dataclass(frozen=True)
class BCConfig:
    """Behaviour cloning on a dataset of demonstrations."""

    dataset: str
    """HDF5 dataset of demonstrations (`dexvil collect`)"""


@dataclass(frozen=True)
class DaggerConfig:
    """DAgger: rounds of β-mixture rollouts, every state labelled by the expert, aggregated, the student retrained."""

    task: str
    """the task (the expert labels the student's states)"""
    rounds: int = 10
    """rounds, round 0 included"""
    episodes_per_round: int = 50
    """new trajectories per round"""
    epochs_per_round: int = 10
    """training epochs added per round"""
    first_epochs: int | None = None
    """epochs of round 0 (BC on the expert data; default: --epochs-per-round)"""
    schedule: BetaSchedule = field(default_factory=BetaSchedule)
    size: int = FRAME_SIZE
    """camera frame size of new rollouts (they render the student's --camera)"""
    episode_seed: int = 0
    """seed of round 0's first episode (round k continues after the previous rounds); the trainer's --seed is the
    network's"""
    variant: str = DEFAULT_VARIANT
    """expert variant that labels (hand_dapg, hand_vil, hand_vil_cp)"""
    init_dataset: str | None = None
    """use this dataset as round 0 instead of collecting expert data"""
    init_checkpoint: str | None = None
    """a BC run trained on --init-dataset: round 0's student"""
    randomize: str = ""
    """visual shift factors drawn in every rollout (domain randomisation: the expert's labels do not change),
    comma-separated (dexvil.core.shifts: lighting, camera_pose, fov, table_color, table_texture, object_color,
    background, distractors, or all)"""
    randomize_level: Level = "easy"
    """how far the randomised shifts go"""


@dataclass(frozen=True)
class VisualRLConfig:
    """The visual RL baseline's task and frames (its trainer settings are an `RLConfig`)."""

    task: str
    """the task whose shaped reward PPO maximises"""
    size: int = FRAME_SIZE
    """camera frame size"""


@dataclass(frozen=True)
class RLConfig(RunSettings):
    """PPO settings and the run's budget."""

    timesteps: int = 200_000
    """env steps in all"""
    envs: int = 2
    """parallel environments (subprocesses when > 1)"""
    n_steps: int = 512
    """env steps per environment and PPO iteration"""
    batch_size: int = 256
    """samples per PPO gradient step"""
    n_epochs: int = field(default=5, metadata={"flag": "ppo-epochs"})
    """passes over each rollout"""
    lr: float = 3e-4
    """Adam learning rate"""
    gamma: float = 0.995
    """discount"""
    gae_lambda: float = 0.97
    """GAE λ"""
    clip_range: float = 0.2
    """PPO's clip range"""
    ent_coef: float = 0.0
    """entropy bonus"""

