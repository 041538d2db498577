"""The options of every command but `train` and `demo` (whose dataclasses live with their code), as plain
dataclasses: light to import (no torch, no MuJoCo), so the CLI builds their flags from them before `--gl`
reaches MuJoCo. Each field's docstring is its `--help` text (see `dexvil.cli.args` for the metadata)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from dexvil.core.choices import Compression, Quality
from dexvil.core.config import TASK_CHOICES, VARIANT_CHOICES, WORKERS
from dexvil.core.shifts import LEVELS, Level
from dexvil.core.tasks import DEFAULT_VARIANT, FRAME_SIZE
from dexvil.experiments.plan import TABLE1_CAMERAS


@dataclass(frozen=True)
class RenderOptions:
    """A dataset's sim states re-rendered from other cameras or at another size."""

    dataset: Path
    """HDF5 dataset to read"""
    out: Path
    """HDF5 file to write (an existing one is resumed)"""
    cameras: tuple[str, ...] = field(metadata={"flag": "camera", "repeat": True})
    """camera to render (repeatable)"""
    size: int = FRAME_SIZE
    """image size in pixels (the paper's 128)"""
    quality: Quality = "fast"
    """fast: no shadows, reflections or multisampling (much faster in software GL); paper: MuJoCo's defaults"""
    workers: int = field(default=1, metadata=WORKERS)
    """parallel worker processes, one env each: a number, or auto for this machine's cores"""
    compression: Compression = "gzip"
    """frame compression in the HDF5 file"""


@dataclass(frozen=True)
class EvalOptions:
    """A trained run's student on held-out seeds."""

    run: Path = field(metadata={"positional": True})
    """run folder from `dexvil train`"""
    episodes: int = 100
    """held-out episodes"""
    workers: int = field(default=1, metadata=WORKERS)
    """parallel worker processes: a number, or auto for this machine's cores"""
    seed: int = 10000
    """first seed (the validation range starts at 10000; dexvil.core.protocol)"""
    shift: str = ""
    """visual shifts drawn at each reset, the physics unchanged, comma-separated (dexvil.core.shifts: lighting,
    camera_pose, fov, table_color, table_texture, object_color, background, distractors, or all)"""
    level: Level = "easy"
    """how far the shifts go"""
    video: Path | None = None
    """write an MP4/GIF: the student's camera beside a third-person view"""
    video_episodes: int = 3
    """episodes in the video"""


@dataclass(frozen=True)
class ExpertEvalOptions:
    """A compact-state expert's success rate (no rendering)."""

    task: str = field(metadata={"choices_from": TASK_CHOICES})
    """task to evaluate on"""
    variant: str = field(default=DEFAULT_VARIANT, metadata={"choices_from": VARIANT_CHOICES})
    """expert variant: hand_dapg (DAPG's policies), hand_vil (the same weights from hand_vil), hand_vil_cp
    (hand_vil's other checkpoints)"""
    source: str | None = None
    """base URL or folder laid out like shared/experts/ to fetch from (default: $DEXVIL_EXPERTS_URL, else the
    public URLs)"""
    episodes: int = 50
    """number of episodes"""
    workers: int = field(default=1, metadata=WORKERS)
    """parallel worker processes: a number, or auto for this machine's cores"""
    seed: int = 0
    """seed of the first episode; episode i uses seed+i"""
    horizon: int | None = None
    """episode length in steps (default: the task's)"""


@dataclass(frozen=True)
class ExpertFetchOptions:
    """Download, verify (sha256) and convert experts to safetensors."""

    tasks: tuple[str, ...] = field(default=(), metadata={"flag": "task", "repeat": True, "choices_from": TASK_CHOICES})
    """task to fetch (repeatable; default: all)"""
    variant: str = field(default=DEFAULT_VARIANT, metadata={"choices_from": VARIANT_CHOICES})
    """expert variant: hand_dapg (DAPG's policies), hand_vil (the same weights from hand_vil), hand_vil_cp
    (hand_vil's other checkpoints)"""
    source: str | None = None
    """base URL or folder laid out like shared/experts/ to fetch from (default: $DEXVIL_EXPERTS_URL, else the
    public URLs)"""
    force: bool = False
    """fetch again even if a valid copy is cached"""


@dataclass(frozen=True)
class ExpertImportOptions:
    """A local mjrl policy pickle, converted (read safely, never unpickled)."""

    file: Path = field(metadata={"positional": True})
    """the .pickle file"""
    task: str = field(metadata={"choices_from": TASK_CHOICES})
    """the task the policy solves"""
    variant: str | None = None
    """name to store it under (default: its manifest variant, or 'custom' with --trust)"""
    trust: bool = False
    """accept a file whose sha256 is not in the manifest"""


@dataclass(frozen=True)
class InfoOptions:
    """A dataset's episodes, frames, success, cameras, bytes per frame and broken episodes."""

    path: Path = field(metadata={"positional": True})
    """HDF5 dataset"""


@dataclass(frozen=True)
class ExportOptions:
    """A dataset in another library's format."""

    dataset: Path = field(metadata={"positional": True})
    """HDF5 dataset"""
    format: str = field(metadata={"choices_from": "dexvil.export:exporter_names"})
    """export format (`dexvil.export`; built in: lerobot, a LeRobotDataset v3.0 folder: parquet rows, one MP4 per
    camera, meta/)"""
    out: Path
    """folder to create (an existing one is refused)"""
    cameras: tuple[str, ...] = field(default=(), metadata={"flag": "camera", "repeat": True})
    """camera to export (repeatable; default: all cameras of the dataset)"""


@dataclass(frozen=True)
class PlotOptions:
    """PNGs from JSON files alone."""

    runs: tuple[Path, ...] = field(metadata={"flag": "run", "positional": True, "nargs": "+"})
    """run folder(s), or a `dexvil reproduce --out` folder"""
    out: Path | None = None
    """PNG path of a run's curve (default: RUN/learning_curve.png), or of the comparison of several runs (required
    then)"""


@dataclass(frozen=True)
class ReproduceOptions:
    """One of the paper's experiments, the few-demo protocol, or the robustness table, as a resumable sweep."""

    experiment: str = field(metadata={"positional": True, "choices_from": "dexvil.experiments.plan:experiment_names"})
    """fig4: visual RL vs BC vs DAgger; fig5: touch vs no touch (DAgger); table1: pen, the six views (+ view_3/view_5
    with the table hidden) × touch, pen's DAgger with its student and rollouts on each view (vil_camera's cells are
    fig5's runs); few-demo: 10 demonstrations per task (3D Diffusion Policy's protocol), BC of the visuomotor,
    diffusion and act policy classes at 84², each scored by its 5 best validation evaluations and by its final
    checkpoint on the test episodes; randomized: fig4's DAgger with every visual shift drawn in its rollouts at
    hard (all) and with all but table_texture (held-out); robustness: the final students of fig4, fig5 and
    randomized in --out under every visual shift (run those first)"""
    out: Path
    """results folder; a rerun skips finished runs"""
    tasks: tuple[str, ...] = field(default=("door", "pen"), metadata={"nargs": "+", "choices_from": TASK_CHOICES,
                                                                       "metavar": "TASK"})
    """tasks of fig4, fig5, few-demo and randomized: door, hammer, pen, relocate (table1 is pen)"""
    seeds: int = 3
    """seeds per run (the paper's 3)"""
    views: tuple[str, ...] = field(default=TABLE1_CAMERAS, metadata={"nargs": "+", "metavar": "VIEW"})
    """table1: the views to run, of view_1 … view_5, vil_camera, view_3_no_table, view_5_no_table (the table
    shows every view run so far in --out)"""
    runs: tuple[str, ...] = field(default=(), metadata={"nargs": "+", "metavar": "RUN"})
    """only these runs of the experiment (fig4: bc, dagger, visual-rl; fig5: touch, no-touch; table1:
    VIEW/touch, VIEW/no-touch; few-demo: e.g. diffusion, act/no-touch; randomized: all, held-out) (default: all)"""
    budget: str = field(default="cpu", metadata={"choices_from": "dexvil.experiments.plan:budget_names"})
    """smoke: seconds (CI); cpu: about an hour per figure and task on 2 cores; cpu-long: the paper's setting at
    64², hours per task on 2 cores; paper: the authors' settings (GPU)"""
    episodes: int = 100
    """robustness: test episodes per student and shift"""
    factors: str = "all"
    """robustness: the shift factors, comma-separated, or all"""
    levels: tuple[Level, ...] = field(default=LEVELS, metadata={"nargs": "+"})
    """robustness: the shift levels"""
    workers: int = field(default=1, metadata=WORKERS)
    """robustness: parallel evaluation workers: a number, or auto for this machine's cores"""
    gpus_per_run: float = 0.0
    """with --executor ray: GPUs each run declares (e.g. 0.25 packs 4 runs per GPU)"""
