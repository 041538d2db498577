"""The four Adroit hand tasks, as data."""

from __future__ import annotations

from dataclasses import dataclass

from dexvil.errors import ConfigError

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

    def added_camera(self, name: str) -> FreeCamera | SeeThroughCamera | None:
        """The added camera called `name`, or None for one of the XML's."""
        return dict(self.added_cameras).get(name)

    @property
    def robot_qpos_indices(self) -> tuple[int, ...]:
        # Every robot joint is a hinge or slide, so joint i sits at qpos[i] and qvel[i].
        return tuple(range(self.robot_dof))

    @property
    def proprio_dim(self) -> int:
        """Robot joint positions and velocities, plus the palm's 3-D position."""
        return 2 * self.robot_dof + 3

    def is_success(self, goal_achieved_steps: int) -> bool:
        """The task's episode-success rule."""
        return goal_achieved_steps > self.success_steps


def _touch(first: int) -> tuple[int, ...]:
    return tuple(range(first, first + 21))


TASKS: dict[str, TaskSpec] = {
    spec.name: spec
    for spec in (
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
        ),
    )
}


def get_task(name: str) -> TaskSpec:
    """The spec of task `name`; a clear error for an unknown one."""
    try:
        return TASKS[name]
    except KeyError:
        raise ConfigError(f"Unknown task {name!r}: choose one of {', '.join(TASKS)}.") from None
