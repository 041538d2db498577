"""What a run is made of, as plain values (no torch, no MuJoCo): the composed `RunConfig` of config.json.

A run folder's config.json has four parts: `env` (the env the student acts in: task, camera, size, frames,
touch), `model` (the network; its `type` names a registered model), `train` (the trainer's settings) and
`algo` (the algorithm's name and options), plus the env_args of the dataset it learned from. Every
algorithm builds it with `compose_run_config`, from env_args (a dataset's, or a task's) and the
`PolicyOptions` that say what the student sees and how it is built. Files written by earlier versions
(no `algo`, no model `type`, `keypoints` as a model field) still load.
"""

from __future__ import annotations

import typing
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any, ClassVar

from dexvil.core.choices import (
    Augment,
    Compression,
    Device,
    Fusion,
    Loss,
    LrSchedule,
    Precision,
    Quality,
    Sampler,
    TouchMode,
)
from dexvil.core.choices import check as check_choice
from dexvil.core.encoders import ENCODERS, default_options
from dexvil.core.errors import ConfigError, DatasetError, DexvilError
from dexvil.core.jsonio import read_json, write_json
from dexvil.core.registry import Registry, check_options, resolve
from dexvil.core.shifts import Level, parse_factors
from dexvil.core.tasks import DEFAULT_VARIANT, FRAME_SIZE, get_task, proprio_positions

RUN_FORMAT = "dexvil-run-v1"
CONFIG = "config.json"


class CheckpointError(DexvilError):
    """A run folder is missing, incomplete, or does not fit what it is used with."""


@dataclass(frozen=True)
class EnvConfig:
    """The arguments of `make_env`, as a value that can be sent to workers."""

    task: str
    camera: str | None = "vil_camera"
    size: int = FRAME_SIZE
    frames: int = 3
    touch: TouchMode = "binary"
    proprio: bool = True
    quality: Quality = "fast"
    horizon: int | None = None
    shift: tuple[str, ...] = ()
    """visual shift factors drawn at each reset (`dexvil.core.shifts`)"""
    shift_level: Level = "easy"


@dataclass(frozen=True)
class ObservationOptions:
    """What the student sees and how its per-frame encoder is built: the part every policy class shares, and the
    one description of it (`PolicyOptions` gives these as flags, `ObservationConfig` stores them in config.json)."""

    frames: int = 3
    """frames in the stack"""
    fusion: Fusion = "late"
    """late: one shared CNN per frame, features concatenated; early: frames stacked as channels"""
    use_touch: bool = field(default=True, metadata={"flag": "touch"})
    """feed the 21 binary touch sensors"""
    use_proprio: bool = field(default=True, metadata={"flag": "proprio"})
    """feed proprioception"""
    proprio_velocity: bool = True
    """with the proprioception, feed the joint velocities too; --no-proprio-velocity: positions and the palm's
    position only (3D Diffusion Policy's agent state), so that the student cannot read the action just executed
    from the velocities it caused and copy it (BC's copycat shortcut)"""
    encoder: str = "flatten"
    """image encoder per frame, a registered name (dexvil.core.encoders): flatten (the paper's CNN), spatial-softmax"""
    encoder_options: Mapping[str, Any] = field(default_factory=dict)
    """the encoder's own options (its options dataclass's fields; the CLI shows them as flags)"""
    dropout: float = 0.2
    """dropout before the feature layer of an encoder whose output takes it (the paper's 0.2; not keypoints)"""
    batch_norm: bool = True
    """batch-norm after each convolution (the paper's; without it a training step does not depend on how a batch
    is split)"""


@dataclass(frozen=True)
class PolicyOptions(ObservationOptions):
    """How a student is built: the policy class with its own options, the camera it learns from, and what it
    sees (`ObservationOptions`)."""

    policy: str = "visuomotor"
    """policy class, a registered name: visuomotor (the paper's network: one Gaussian action), diffusion (a
    denoised chunk of actions), act (a transformer's chunk of actions, temporally ensembled)"""
    policy_options: Mapping[str, Any] = field(default_factory=dict)
    """the policy class's own options (its options dataclass's fields; the CLI shows them as flags)"""
    camera: str | None = None
    """camera to learn from (default: the dataset's first; vil_camera for new rollouts)"""

    def observation(self) -> dict[str, Any]:
        """The `ObservationOptions` part, as fields."""
        return observation_fields(self)


def observation_fields(source: Any) -> dict[str, Any]:
    """The `ObservationOptions` fields of `source` (policy options, or a stored model config)."""
    return {item.name: getattr(source, item.name) for item in fields(ObservationOptions)}


@dataclass(frozen=True)
class RunSettings:
    """What every trainer has: its device, when the student is evaluated, its seed, time limit and logging."""

    device: Device = "auto"
    """auto: cuda if present"""
    eval_every: int = 0
    """roll the student out every E epochs (PPO: iterations); 0: only after the last"""
    eval_episodes: int = 0
    """held-out episodes per evaluation (0: none)"""
    eval_workers: int = field(default=1, metadata={"flag": "workers", "parse": "workers"})
    """worker processes for rollouts: a number, or auto for this machine's cores"""
    eval_seed: int = 10000
    """first evaluation seed"""
    eval_shift: str = ""
    """also evaluate under these visual shift factors, comma-separated (dexvil.core.shifts, or all), on the same
    episodes at --eval-shift-level: each evaluation's shifted_success_rate (e.g. a domain-randomised run on the
    shifts it trains under)"""
    eval_shift_level: Level = "hard"
    """how far --eval-shift goes"""
    seed: int = 0
    """seed of initialisation and batch order (PPO: and of the envs)"""
    max_minutes: float | None = None
    """stop after the epoch (PPO: iteration) that crosses this training time"""
    tensorboard: bool = field(default=False, metadata={"flag": "log", "choices": {"jsonl": False,
                                                                                   "tensorboard": True}})
    """jsonl: metrics.jsonl only; tensorboard: also its scalars and each evaluation's video in RUN/tensorboard/
    (pip install 'dexvil[tensorboard]')"""

    def __post_init__(self) -> None:
        parse_factors(self.eval_shift)  # an unknown factor is refused before any step
        check_choice(Level, self.eval_shift_level, "shift level")


@dataclass(frozen=True)
class TrainConfig(RunSettings):
    """How gradient steps are taken and the student evaluated (BC, and DAgger's rounds)."""

    epochs: int = 20
    """passes over the training split"""
    batch_size: int = 128
    """samples per gradient step (with DDP: the global batch)"""
    lr: float = 3e-4
    """Adam learning rate"""
    lr_schedule: LrSchedule = "constant"
    """constant, as in the paper; cosine: decayed step by step to 0 at the last epoch (DAgger: each round from
    --lr to 0 over its own epochs)"""
    precision: Precision = "auto"
    """auto: bf16 autocast on CUDA, fp32 on CPU (bf16 is much slower on CPUs without AMX/AVX512-BF16)"""
    augment: Augment = "none"
    """shift: each sample's frames moved by its own random ±4 px (DrQ); color: its brightness, contrast and
    saturation by ±30 %; shift+color: both; none, as in the paper (dexvil.networks.augment)"""
    sampler: Sampler = "windows"
    """windows: batches of runs of --window consecutive steps, each distinct frame encoded once (late fusion);
    iid: independent samples"""
    window: int = 16
    """steps per run of the windows sampler, at most the shortest episode"""
    compile: bool = False
    """torch.compile the network"""
    ema: float = 0.0
    """decay of an exponential moving average of the weights, warmed up as min(ema, (1 + step) / (10 + step)); the
    average is what is validated, evaluated, checkpointed and acted with (diffusion policies are trained with one,
    e.g. 0.999); 0: off"""
    hold_out: bool = True
    """hold out every 10th episode (i % 10 == 9) for a validation loss; --no-hold-out trains on them all (the
    10-demonstration protocol)"""
    init_encoder: str | None = None
    """a trained run whose frame encoder (and feature layer, where both classes have one) a new run starts from,
    e.g. a BC run of the paper's network on the same frames; it needs the same encoder, channels, frames, fusion
    and frame size, and the rest of the network starts fresh (a resumed run keeps its own weights)"""


@dataclass(frozen=True, kw_only=True)
class ObservationConfig(ObservationOptions):
    """What every policy class's network sees, stored in config.json: the task's shapes and the encoder's
    channels and feature width beside the `ObservationOptions`."""

    type: ClassVar[str] = ""
    image_size: int
    proprio_dim: int
    touch_dim: int
    action_dim: int
    channels: tuple[int, ...] = (16, 32, 32, 32)
    """3×3 convolutions, each with batch-norm and ReLU, max-pooled after all but the last."""
    feature_dim: int = 200

    def __post_init__(self) -> None:
        check_choice(Fusion, self.fusion, "fusion")
        if self.frames < 1:
            raise ConfigError(f"The policy needs at least 1 frame, got frames={self.frames}.")
        encoder = ENCODERS.get(self.encoder)
        object.__setattr__(self, "encoder_options", asdict(encoder.parse(self.encoder_options)))

    @property
    def proprio_fed(self) -> list[int]:
        """The proprioception entries the network is fed (all, or without the velocities)."""
        return list(range(self.proprio_dim)) if self.proprio_velocity else proprio_positions(self.proprio_dim)

    @property
    def side_dims(self) -> list[int]:
        """The widths of the inputs fed beside the frames (proprioception, touch), in that order."""
        return [size for size, used in ((len(self.proprio_fed), self.use_proprio),
                                        (self.touch_dim, self.use_touch)) if used]

    def as_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> Any:
        return cls(**{**values, "channels": tuple(values["channels"])})


@dataclass(frozen=True)
class VisuomotorOptions:
    """The paper's network: a fully connected head on the fused features, one Gaussian action per step."""

    loss: Loss = "nll"
    """visuomotor: nll (Gaussian NLL with learned log-std, the authors'); mse"""
    hidden_dim: int = 128
    """visuomotor: width of the fused layer, plus the proprio and touch sizes (the authors' 128 + p)"""


@dataclass(frozen=True)
class ModelConfig(VisuomotorOptions, ObservationConfig):
    """Shapes and options of a `VisuomotorPolicy`, the paper's network (stored in a checkpoint's config.json)."""

    type: ClassVar[str] = "visuomotor"

    def __post_init__(self) -> None:
        super().__post_init__()
        check_choice(Loss, self.loss, "loss")

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> ModelConfig:
        values = dict(values)
        keypoints = values.pop("keypoints", None)  # before encoders had their own options
        if keypoints is not None and "encoder_options" not in values:
            values["encoder_options"] = {"keypoints": keypoints} if values.get("encoder") == "spatial-softmax" else {}
        return super().from_dict(values)


@dataclass(frozen=True)
class ModelType:
    """A registered network: its config dataclass (with `from_dict`, `as_dict`), its torch module class and,
    for a policy class that students are composed from (`PolicyOptions.policy`), its options dataclass.

    Each may be given as "package.module:Name", imported on first use.
    """

    name: str
    config_class: type | str
    module: str | type
    """The nn.Module class, built as module(config)."""
    options_class: type | str | None = None
    """The dataclass of the options a user sets (a subset of the config's fields; None: not composable)."""
    summary: str = ""

    @property
    def config(self) -> type:
        return resolve(self.config_class)

    @property
    def options(self) -> type | None:
        return None if self.options_class is None else resolve(self.options_class)

    def build(self, config: Any) -> Any:
        return resolve(self.module)(config)

    def compose(self, observation: Mapping[str, Any], options: Mapping[str, Any]) -> Any:
        """The config of a student of this class: the observation part and its own options (missing ones take
        their defaults; one it does not have gets a sentence)."""
        if self.options is None:
            raise ConfigError(f"The {self.name} model type has no options dataclass: students are not composed "
                              "from it (its algorithm builds its own).")
        check_options(self.options, options, f"{self.name} policy")
        return self.config(**observation, **options)


MODELS: Registry[ModelType] = Registry("model type")


def register_model(name: str, config: type | str, module: str | type, options: type | str | None = None, *,
                   summary: str = "") -> ModelType:
    """Make checkpoints whose config.json says `"type": name` loadable (the config class's `type` is `name`);
    with `options`, also a policy class students are composed from (`--policy name` and its flags)."""
    return MODELS.register(name, ModelType(name, config, module, options, summary))


register_model("visuomotor", ModelConfig, "dexvil.networks.models:VisuomotorPolicy", VisuomotorOptions,
               summary="the paper's network: one Gaussian action per step")
register_model("diffusion", "dexvil.networks.configs:DiffusionConfig", "dexvil.networks.diffusion:DiffusionPolicy",
               "dexvil.networks.configs:DiffusionOptions", summary="a chunk of actions denoised by a 1-D U-Net")
register_model("act", "dexvil.networks.configs:ChunkingConfig", "dexvil.networks.chunking:ChunkingTransformer",
               "dexvil.networks.configs:ChunkingOptions", summary="a transformer's chunk of actions, ensembled")


@dataclass(frozen=True)
class RunConfig:
    """What a run was trained on and with (config.json)."""

    model: Any
    """A registered model type's config (`ModelConfig` for the paper's network)."""
    env: EnvConfig
    """How to make the env the student acts in (task, camera, size, frames, touch)."""
    dataset_env_args: dict
    train: dict
    """The trainer's settings (a `TrainConfig`, or the algorithm's own trainer config, as a dict)."""
    algo: str = "bc"
    algo_config: dict = field(default_factory=dict)
    """The algorithm's options (its registered config dataclass, as a dict)."""

    def as_dict(self) -> dict:
        return {"format": RUN_FORMAT, "algo": {"name": self.algo, **self.algo_config},
                "model": {"type": self.model.type, **self.model.as_dict()}, "env": asdict(self.env),
                "dataset_env_args": self.dataset_env_args, "train": self.train}

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> RunConfig:
        model = dict(values["model"])
        model_type = MODELS.get(model.pop("type", "visuomotor"))
        train = dict(values["train"])
        legacy = train.pop("algo", "bc")  # before config.json had an algo part, visual RL named itself in train
        algo = dict(values.get("algo") or {"name": legacy})
        if algo["name"] == "dagger" and "seed" in algo:  # before DAgger's evaluation and workers were the trainer's
            algo["episode_seed"] = algo.pop("seed")
            for key in ("workers", "eval_episodes", "eval_seed"):  # the trainer's part holds the same values
                algo.pop(key, None)
        if algo["name"] == "dagger":
            algo.pop("camera", None)  # before the rollouts rendered the student's camera (env.camera, the same)
        return cls(model=model_type.config.from_dict(model), env=from_fields(EnvConfig, values["env"]),
                   dataset_env_args=values["dataset_env_args"], train=train, algo=algo.pop("name"), algo_config=algo)

    def options(self) -> PolicyOptions:
        """The `PolicyOptions` this run's student was composed from."""
        model, registered = self.model, MODELS.get(self.model.type)
        own = {} if registered.options is None else {item.name: getattr(model, item.name)
                                                     for item in fields(registered.options)}
        return PolicyOptions(policy=model.type, policy_options=own, camera=self.env.camera,
                             **{**observation_fields(model), "encoder_options": dict(model.encoder_options)})


def compose_run_config(algo: str, algo_config: Any, options: PolicyOptions, train: Any, env_args: Mapping[str, Any],
                       *, from_dataset: bool = True) -> RunConfig:
    """The run config of an algorithm's student: shapes from the task, frames from `env_args` (a dataset's
    env_args, or `task_env_args` for algorithms that make their own data), the rest from `options`."""
    camera = options.camera or env_args["cameras"][0]
    if camera not in env_args["cameras"]:
        raise DatasetError(f"The dataset has no {camera!r} images: it holds {', '.join(env_args['cameras'])}.")
    spec = get_task(env_args["task"])
    observation = {**options.observation(), "image_size": env_args["size"], "proprio_dim": spec.proprio_dim,
                   "touch_dim": len(spec.touch_sensors), "action_dim": spec.action_dim,
                   "encoder_options": {**default_options(options.encoder), **options.encoder_options}}
    model = MODELS.get(options.policy).compose(observation, options.policy_options)
    env = EnvConfig(task=spec.name, camera=camera, size=env_args["size"], frames=options.frames,
                    touch="binary" if options.use_touch else "off", proprio=options.use_proprio,
                    quality=env_args.get("quality", "fast"))
    return RunConfig(model=model, env=env, dataset_env_args=dict(env_args) if from_dataset else {},
                     train=_as_dict(train), algo=algo, algo_config=_as_dict(algo_config))


def task_env_args(task: str, size: int, camera: str | None = None) -> dict[str, Any]:
    """env_args for an algorithm that renders its own frames (no dataset): `camera`, or every camera of the task
    (`vil_camera`, the paper's, first), at `size`."""
    return {"task": task, "size": size, "cameras": [camera] if camera else list(get_task(task).cameras),
            "quality": "fast"}


def write_run_config(run: Path, config: RunConfig) -> None:
    run = Path(run)
    run.mkdir(parents=True, exist_ok=True)
    write_json(run / CONFIG, config.as_dict())


def read_run_config(run: Path) -> RunConfig:
    path = Path(run) / CONFIG
    if not path.is_file():
        raise CheckpointError(f"{run} is not a dexvil run: it has no config.json (train one with `dexvil train`).")
    values = read_json(path, "restore it, or train a new run")
    if not isinstance(values, dict) or values.get("format") != RUN_FORMAT:
        raise CheckpointError(f"{path} is not a {RUN_FORMAT} run config.")
    try:
        return RunConfig.from_dict(values)
    except (KeyError, TypeError) as error:
        raise CheckpointError(f"{path} lacks or mistypes a field ({type(error).__name__}: {error}): restore it, "
                              "or train a new run.") from None


def from_fields(cls: type, values: Mapping[str, Any]) -> Any:
    """A dataclass from a dict as `asdict` wrote it: nested dataclasses and tuples rebuilt, unknown keys refused."""
    return cls(**stored_fields(cls, values))


def stored_fields(cls: type, values: Mapping[str, Any]) -> dict[str, Any]:
    """The field values of `cls` that a dict as `asdict` wrote it holds (nested dataclasses and tuples rebuilt).

    Unknown keys are refused; fields the dict lacks stay absent (`from_fields` then needs their defaults).
    """
    hints = typing.get_type_hints(cls)
    known = {f.name: f for f in fields(cls) if f.init}
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ConfigError(f"{cls.__name__} has no field {', '.join(unknown)}.")
    built = {}
    for name, value in values.items():
        hint = hints[name]
        if is_dataclass(hint) and isinstance(value, Mapping):
            value = from_fields(hint, value)
        elif typing.get_origin(hint) is tuple and isinstance(value, list):
            value = tuple(value)
        built[name] = value
    return built


def _as_dict(value: Any) -> dict:
    return asdict(value) if is_dataclass(value) else dict(value)


TASK_CHOICES = "dexvil.core.tasks:task_names"
VARIANT_CHOICES = "dexvil.experts.manifest:expert_variants"
WORKERS = {"parse": "workers"}
"""Flag metadata the commands' options share: the registered tasks and expert variants as choices, a worker count."""


@dataclass(frozen=True)
class CollectConfig:
    """Expert demonstrations into an HDF5 dataset (parallel, resumable)."""

    task: str = field(metadata={"choices_from": TASK_CHOICES})
    """task to collect"""
    episodes: int
    """episodes to roll out; episode i uses seed+i"""
    out: Path
    """HDF5 file to write (an existing one is resumed)"""
    cameras: tuple[str, ...] = field(default=("vil_camera",), metadata={"flag": "camera", "repeat": True})
    """camera to record (repeatable; the first is the student's)"""
    size: int = FRAME_SIZE
    """image size in pixels (the paper's 128)"""
    quality: Quality = "fast"
    """fast: no shadows, reflections or multisampling (much faster in software GL); paper: MuJoCo's defaults"""
    workers: int = field(default=1, metadata=WORKERS)
    """parallel worker processes, one env each: a number, or auto for this machine's cores"""
    seed: int = 0
    """seed of episode 0"""
    action_noise: float = 0.0
    """std of Gaussian noise added to executed actions, in [-1, 1] units (labels stay clean)"""
    only_success: bool = False
    """keep only episodes the expert solved"""
    top_up: bool = False
    """with --only-success: roll out the seeds after the last until --episodes are kept (at most 10× as many
    episodes), as 3D Diffusion Policy collects its 10 demonstrations"""
    variant: str = field(default=DEFAULT_VARIANT, metadata={"choices_from": VARIANT_CHOICES})
    """expert variant: hand_dapg (DAPG's policies), hand_vil (the same weights from hand_vil), hand_vil_cp
    (hand_vil's other checkpoints)"""
    compression: Compression = "gzip"
    """frame compression in the HDF5 file"""
    randomize: str = ""
    """visual shifts drawn in every episode (domain randomisation; the expert reads the state, so its actions do
    not change), comma-separated (dexvil.core.shifts: lighting, camera_pose, fov, table_color, table_texture,
    object_color, background, distractors, or all)"""
    randomize_level: Level = "easy"
    """how far the randomised shifts go"""

    def env_config(self) -> EnvConfig:
        # Touch is stored raw (binary = raw > 0 is derived when reading); frames are stacked when reading.
        return EnvConfig(task=self.task, camera=self.cameras[0], size=self.size, frames=1, touch="raw",
                         quality=self.quality, shift=parse_factors(self.randomize),
                         shift_level=self.randomize_level)

    def env_args(self) -> dict:
        return {"task": self.task, "cameras": list(self.cameras), "size": self.size, "quality": self.quality,
                "horizon": get_task(self.task).horizon, "touch": "raw"}

    def collection_args(self) -> dict:
        randomized = {"randomize": self.randomize, "randomize_level": self.randomize_level} if self.randomize else {}
        return {"seed": self.seed, "expert": self.variant, "action_noise": self.action_noise,
                "only_success": self.only_success, **randomized}
