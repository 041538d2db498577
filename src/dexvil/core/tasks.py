"""The tasks, as data: one `TaskSpec` each, holding everything dexvil knows of it (its gymnasium id, horizon,
success rule, touch sensors, cameras, experts, shaped reward and description), found by name in `TASKS`.

A new task is a module with its `TaskSpec` and one `dexvil.sim.registration.register_task(spec)` line. Worker processes, which start
fresh, import the modules named in $DEXVIL_PLUGINS (comma-separated) when they meet a name they do not know.
"""

from __future__ import annotations

import importlib
import os
from dataclasses import dataclass

from dexvil.core.errors import ConfigError

FRAME_SIZE = 128
"""The camera frames' default size in pixels, everywhere (the paper's); budgets and the demo choose their own."""
DEFAULT_VARIANT = "hand_dapg"
"""The expert variant every command uses unless told otherwise (DAPG's own policies)."""
PLUGINS_VARIABLE = "DEXVIL_PLUGINS"
"""Modules to import for registrations made outside dexvil (tasks, algorithms, encoders, model types)."""

TOUCH_SENSOR_PREFIX = "ST_Tch_"
PALM_SITE = "S_grasp"


@dataclass(frozen=True)
class ModelField:
    """A model parameter the task randomises at reset (e.g. the door's position).

    It is not part of MuJoCo's qpos/qvel, so it must be stored beside them to
    re-create (and re-render) a simulator state.
    """

    kind: str  # "body" or "site"
    name: str
    attribute: str  # "pos" or "quat"

    @property
    def size(self) -> int:
        return 4 if self.attribute == "quat" else 3


@dataclass(frozen=True)
class FreeCamera:
    """A camera dexvil adds to the shipped scene (not the paper's): MuJoCo's free-camera orbit parameters."""

    lookat: tuple[float, float, float]
    distance: float
    azimuth: float
    elevation: float


@dataclass(frozen=True)
class SeeThroughCamera:
    """An XML camera that renders the scene without some bodies (e.g. a table it sits below): not the paper's."""

    base: str
    hidden_bodies: tuple[str, ...]


@dataclass(frozen=True)
class ExpertSource:
    """One published expert file of a task: its variant, where it lives and its sha256."""

    variant: str
    relpath: str
    """Path under a mirror laid out like the published repositories (used with --source)."""
    url: str
    """Public URL at the pinned commit."""
    sha256: str


CLOSE_CAMERA = "close"
"""An added camera nearer the workspace than `vil_camera` (objects ~1.7× larger); a documented non-paper option."""


@dataclass(frozen=True)
class TaskSpec:
    """Everything dexvil needs to know about one task."""

    name: str
    env_id: str
    """gymnasium-robotics id (the sparse-reward variant; dexvil reports success)."""
    horizon: int
    """Episode length in env steps (DAPG's horizons)."""
    success_steps: int
    """An episode succeeds when the goal is achieved on more than this many steps."""
    cameras: tuple[str, ...]
    """Cameras the task renders from: the shipped XML's (`vil_camera` is the paper's) and `added_cameras`."""
    robot_dof: int
    """The first `robot_dof` joints (qpos and qvel entries) belong to the arm and hand."""
    touch_sensors: tuple[int, ...]
    """Indices into `data.sensordata` of the 21 `ST_Tch_*` touch sensors."""
    state_dim: int
    """Size of the expert's compact observation (the gymnasium-robotics observation)."""
    action_dim: int
    randomised: tuple[ModelField, ...]
    """Model parameters drawn at reset, stored with qpos/qvel in a sim state."""
    added_cameras: tuple[tuple[str, FreeCamera | SeeThroughCamera], ...] = ()
    """Cameras that are not in the XML (names also listed in `cameras`)."""
    experts: tuple[ExpertSource, ...] = ()
    """The published compact-state experts of the task (`dexvil experts fetch`)."""
    shaped_reward: str | None = None
    """"module:function" of the dense reward visual RL maximises: f(model, data) -> float."""
    description: str = ""
    """One sentence of what the task asks (LeRobot's task text)."""
    object_bodies: tuple[str, ...] = ()
    """The bodies of what the hand acts on (the `object_color` shift recolours them)."""

    def added_camera(self, name: str) -> FreeCamera | SeeThroughCamera | None:
        """The added camera called `name`, or None for one of the XML's."""
        return dict(self.added_cameras).get(name)

    @property
    def robot_qpos_indices(self) -> tuple[int, ...]:
        # Every robot joint is a hinge or slide, so joint i sits at qpos[i] and qvel[i].
        return tuple(range(self.robot_dof))

    @property
    def proprio_dim(self) -> int:
        """Robot joint positions and velocities, plus the palm's 3-D position (`proprio_positions`)."""
        return 2 * self.robot_dof + 3

    def is_success(self, goal_achieved_steps: int) -> bool:
        """The task's episode-success rule."""
        return goal_achieved_steps > self.success_steps


def _touch(first: int) -> tuple[int, ...]:
    return tuple(range(first, first + 21))


_DAPG = "https://raw.githubusercontent.com/aravindr93/hand_dapg/9a1de23df6574e1b94e1da742e3326eb1f61c013/dapg/policies"
_VIL = "https://raw.githubusercontent.com/Divye02/hand_vil/d558764ca3fb3fb4432c555fb03af5ce92eeaa67/expert_policies"


def _experts(task: str, dapg: str, vil: str, vil_cp: str) -> tuple[ExpertSource, ...]:
    """A task's three published experts: hand_dapg's `<task>-v0.pickle`, hand_vil's `<task>.pickle` and
    `<task>.pickle_cp`, with their sha256."""
    return (ExpertSource("hand_dapg", f"hand_dapg/{task}-v0.pickle", f"{_DAPG}/{task}-v0.pickle", dapg),
            ExpertSource("hand_vil", f"hand_vil/{task}.pickle", f"{_VIL}/{task}.pickle", vil),
            ExpertSource("hand_vil_cp", f"hand_vil/{task}.pickle_cp", f"{_VIL}/{task}.pickle_cp", vil_cp))


TASKS: dict[str, TaskSpec] = {}
"""Every registered task, by name (`dexvil.sim.registration.register_task` adds one)."""


def gym_id(task: str) -> str:
    """dexvil's gymnasium id of a task: door → dexvil/Door-v0 (a spec's `env_id` is the gymnasium-robotics env it
    wraps)."""
    return f"dexvil/{task.capitalize()}-v0"


def describe_tasks() -> str:
    """A table of the registered tasks: gymnasium id, horizon, success rule, cameras (`dexvil tasks`)."""
    lines = [f"{'task':<9} {'gymnasium-robotics id':<29} {'horizon':>7} {'success':>9}  cameras"]
    lines += [f"{spec.name:<9} {spec.env_id:<29} {spec.horizon:>7} {'>' + str(spec.success_steps) + ' steps':>9}"
              f"  {', '.join(spec.cameras)}" for spec in TASKS.values()]
    return "\n".join(lines)


def task_names() -> list[str]:
    """The registered tasks' names (the CLI's choices)."""
    return list(TASKS)


def get_task(name: str) -> TaskSpec:
    """The spec of task `name` (importing $DEXVIL_PLUGINS first if it is not registered); a clear error for an
    unknown one."""
    if name not in TASKS:
        load_plugins()
    try:
        return TASKS[name]
    except KeyError:
        raise ConfigError(f"Unknown task {name!r}: choose one of {', '.join(TASKS)}.") from None


def load_plugins() -> None:
    """Import the modules named in $DEXVIL_PLUGINS (their registrations run at import; once each)."""
    for module in filter(None, (name.strip() for name in os.environ.get(PLUGINS_VARIABLE, "").split(","))):
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as error:
            if error.name != module:
                raise  # the plug-in itself imports something missing: its traceback says what
            raise ConfigError(f"${PLUGINS_VARIABLE} names {module!r}, which is not importable from here: put its "
                              "folder on PYTHONPATH (or install it), or fix the name.") from None


for _spec in (
    TaskSpec(
        name="door",
        env_id="AdroitHandDoorSparse-v1",
        horizon=200,
        success_steps=25,
        cameras=("vil_camera", "fixed"),
        robot_dof=28,
        touch_sensors=_touch(20),
        state_dim=39,
        action_dim=28,
        randomised=(ModelField("body", "frame", "pos"),),
        experts=_experts("door", "288dd2131b905e40852d9eb032595bb9b3aa90b0502e9341e6b0e128b803478f",
                         "4936ce21b13fab17c0d31d66cc49747e2642a1d9f1ccc0f724458bcd9eaeb1a5",
                         "6d1398b81aadf8adf593a9e07abf3fb9f9a185d8a34fa9881a9ad9468f3b844b"),
        shaped_reward="dexvil.sim.rewards:door_reward",
        object_bodies=("frame", "door", "latch"),
        description="Unlatch the door by turning its handle, then swing it open.",
    ),
    TaskSpec(
        name="hammer",
        env_id="AdroitHandHammerSparse-v1",
        horizon=200,
        success_steps=25,
        cameras=("vil_camera", "fixed"),
        robot_dof=26,
        touch_sensors=_touch(21),
        state_dim=46,
        action_dim=26,
        randomised=(ModelField("body", "nail_board", "pos"),),
        experts=_experts("hammer", "14c6b603af09acf87247f8b45d58f9671790d8e4ca0c48c8db5e1f7c98126ef4",
                         "9591718411a834e88f742e5f9dcda38ee6ef68889880f19dc20fd02b580bc68a",
                         "9591718411a834e88f742e5f9dcda38ee6ef68889880f19dc20fd02b580bc68a"),
        shaped_reward="dexvil.sim.rewards:hammer_reward",
        object_bodies=("Object", "nail_board", "nail"),
        description="Pick up the hammer and drive the nail into the board.",
    ),
    TaskSpec(
        name="pen",
        env_id="AdroitHandPenSparse-v1",
        horizon=100,
        success_steps=20,
        cameras=("vil_camera", "fixed", "view_1", "view_2", "view_3", "view_4", "view_5",
                 "view_3_no_table", "view_5_no_table"),
        robot_dof=24,
        touch_sensors=_touch(20),
        state_dim=45,
        action_dim=24,
        randomised=(ModelField("body", "target", "quat"),),
        # view_3 and view_5 sit below the opaque table top and see only its underside (mujoco 4, shipped XML).
        added_cameras=tuple((f"{view}_no_table", SeeThroughCamera(view, ("table",))) for view in ("view_3", "view_5")),
        experts=_experts("pen", "061dba4907a76b83139ae5a8d0809faa9774dd028d12ce869036b620bd728740",
                         "17a5c7c360745173f1dbaafc9e25e380902b436fbbf5dd75df347ca011fdb4cd",
                         "828861b34b66070197040f75d7a551846fbe68834d7aefa15fd1d6d95a5211fc"),
        shaped_reward="dexvil.sim.rewards:pen_reward",
        object_bodies=("Object", "target"),
        description="Rotate the pen in the hand until it matches the target orientation.",
    ),
    TaskSpec(
        name="relocate",
        env_id="AdroitHandRelocateSparse-v1",
        horizon=200,
        success_steps=25,
        cameras=("vil_camera", "fixed", CLOSE_CAMERA),
        robot_dof=30,
        touch_sensors=_touch(20),
        state_dim=39,
        action_dim=30,
        randomised=(ModelField("body", "Object", "pos"), ModelField("site", "target", "pos")),
        # Looks down at the ball's and target's ranges from half vil_camera's distance, steeper.
        added_cameras=((CLOSE_CAMERA, FreeCamera(lookat=(0.0, 0.08, 0.12), distance=1.0, azimuth=90.0,
                                                 elevation=-60.0)),),
        experts=_experts("relocate", "41432c3125c97a8eb101d5d482f062b1f9bb72239a3abccae7428ef0e66413fc",
                         "a74c0540cefa2fe6a2788ce3ecf8d440236f38c7242c98a80334dafc914d8124",
                         "0a577165c122852af033192a4e693bb2a6f4d237d797a67ef8684bb297b29466"),
        shaped_reward="dexvil.sim.rewards:relocate_reward",
        object_bodies=("Object",),
        description="Pick up the ball and carry it to the target position.",
    ),
):
    TASKS[_spec.name] = _spec  # dexvil.sim.registration gives the built-ins their gymnasium ids when dexvil is imported


def proprio_positions(proprio_dim: int) -> list[int]:
    """The entries of a proprioception vector (`TaskSpec.proprio_dim`: the robot's joint positions, their
    velocities, the palm's position) that are positions: all but the velocities."""
    robot = (proprio_dim - 3) // 2
    return [*range(robot), *range(2 * robot, proprio_dim)]
