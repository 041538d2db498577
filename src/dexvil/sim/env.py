"""`VisualHandEnv`: an Adroit task seen through on-board sensing only.

The student observes the last `frames` camera renders, proprioception and touch.
The expert's compact state (the gymnasium-robotics observation) is not part of
the observation; it is in `info["state"]` at every reset and step, so an expert
can act on, or label, every visited state.
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Sequence
from dataclasses import asdict
from typing import Any

import gymnasium
import mujoco
import numpy as np
from gymnasium import spaces

from dexvil.core.choices import Quality, TouchMode
from dexvil.core.choices import check as check_choice
from dexvil.core.config import EnvConfig
from dexvil.core.errors import ConfigError
from dexvil.core.tasks import FRAME_SIZE, PALM_SITE, TOUCH_SENSOR_PREFIX, SeeThroughCamera, TaskSpec, get_task
from dexvil.sim.renderer import create_renderer
from dexvil.sim.shifter import Shifter, add_distractors

with contextlib.redirect_stderr(io.StringIO()):
    # gymnasium-robotics prints a notice about the *dense* v1 rewards on import;
    # dexvil uses the sparse variants and measures success, so it is noise here.
    import gymnasium_robotics

gymnasium.register_envs(gymnasium_robotics)

# What of MuJoCo's state a sim state stores: enough to re-create every observation exactly.
SIM_STATE = (
    mujoco.mjtState.mjSTATE_TIME
    | mujoco.mjtState.mjSTATE_QPOS
    | mujoco.mjtState.mjSTATE_QVEL
    | mujoco.mjtState.mjSTATE_ACT
    | mujoco.mjtState.mjSTATE_WARMSTART
    | mujoco.mjtState.mjSTATE_CTRL
)
MIN_SIZE = 16


def make_env(task: str, **options: Any) -> VisualHandEnv:
    """Make the visual env of `task` (door, hammer, pen or relocate).

    Options (see `VisualHandEnv`): camera="vil_camera" (None renders nothing: a
    state-only env, for experts), size=FRAME_SIZE (128), frames=3, touch="binary" ("raw",
    "off"), proprio=True, quality="fast" ("paper"), horizon=None (the task's),
    render_mode=None ("rgb_array").
    """
    return VisualHandEnv(task, **options)


def env_from_config(config: EnvConfig) -> VisualHandEnv:
    """The env an `EnvConfig` describes."""
    return VisualHandEnv(**asdict(config))


class VisualHandEnv(gymnasium.Env):
    """A gymnasium env with a `Dict` observation: `rgb`, `proprio`, `touch`.

    `rgb` holds the last `frames` renders of `camera` (size × size, oldest
    first; the first frame repeated at reset), `proprio` the robot's joint
    positions and velocities and the palm position, `touch` the 21 touch
    sensors as contact on/off ("binary") or raw values ("raw").
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(
        self,
        task: str,
        camera: str | None = "vil_camera",
        size: int = FRAME_SIZE,
        frames: int = 3,
        touch: str = "binary",
        proprio: bool = True,
        quality: str = "fast",
        horizon: int | None = None,
        render_mode: str | None = None,
        shift: Sequence[str] = (),
        shift_level: str = "easy",
    ) -> None:
        spec = get_task(task)
        _check_arguments(spec, camera, size, frames, touch, quality, horizon, render_mode)
        self.task: TaskSpec = spec
        self.camera = camera
        self.size = size
        self.frames = frames
        self.touch_mode = touch
        self.use_proprio = proprio
        self.horizon = horizon or spec.horizon
        self.render_mode = render_mode

        self._sim = gymnasium.make(spec.env_id, disable_env_checker=True).unwrapped
        self.model: mujoco.MjModel = self._sim.model
        self.data: mujoco.MjData = self._sim.data
        self._palm_site = self.model.site(PALM_SITE).id
        self._touch_index = np.asarray(spec.touch_sensors)
        _check_touch_sensors(self.model, spec)
        self._physics_size = mujoco.mj_stateSize(self.model, SIM_STATE)
        self._field_arrays = [
            _model_field(self.model, field.kind, field.name, field.attribute) for field in spec.randomised
        ]

        self.action_space = self._sim.action_space
        self.observation_space = spaces.Dict(self._observation_spaces())

        self._renderer = create_renderer(self.model, size, quality) if camera else None
        self._shifter = Shifter(self.model, spec.object_bodies, shift, shift_level) if shift else None
        self._camera_view = self._view(camera) if camera else None
        self._ring = np.zeros((frames, size, size, 3), np.uint8) if camera else None
        self._head = 0
        self._steps = 0
        self._goal_steps = 0

    # ----------------------------------------------------------------- spaces
    def _observation_spaces(self) -> dict[str, spaces.Space]:
        result: dict[str, spaces.Space] = {}
        if self.camera:
            result["rgb"] = spaces.Box(0, 255, (self.frames, self.size, self.size, 3), np.uint8)
        if self.use_proprio:
            result["proprio"] = spaces.Box(-np.inf, np.inf, (self.task.proprio_dim,), np.float32)
        if self.touch_mode == "binary":
            result["touch"] = spaces.Box(0.0, 1.0, (len(self.task.touch_sensors),), np.float32)
        elif self.touch_mode == "raw":
            result["touch"] = spaces.Box(0.0, np.inf, (len(self.task.touch_sensors),), np.float32)
        return result

    # ------------------------------------------------------------ gymnasium
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        if self._shifter is not None:  # before the sim's reset, whose mj_forward places the shifted cameras
            self._shifter.apply(seed if seed is not None else int(self.np_random.integers(2**31)))
        state, _ = self._sim.reset(seed=seed)
        self._steps = 0
        self._goal_steps = 0
        if self._ring is not None:
            self._render_into(0)
            self._ring[1:] = self._ring[0]
            self._head = 0
        return self._observation(), self._info(state, goal_achieved=False)

    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        state, reward, _, _, sim_info = self._sim.step(action)
        # mj_step leaves positions, contacts and sensors computed for the state before
        # its last substep. The expert's state keeps that convention (mj_envs had it too,
        # and the experts were trained on it); the student's frames, touch and palm
        # position are recomputed for the current state, so that a stored sim state
        # re-renders them exactly. mj_forward does not change the dynamics.
        mujoco.mj_forward(self.model, self.data)
        goal_achieved = bool(sim_info["success"])
        self._steps += 1
        self._goal_steps += goal_achieved
        if self._ring is not None:
            self._head = (self._head + 1) % self.frames
            self._render_into(self._head)
        truncated = self._steps >= self.horizon
        return self._observation(), float(reward), False, truncated, self._info(state, goal_achieved)

    def render(self) -> np.ndarray | None:
        """The latest camera frame (render_mode "rgb_array")."""
        if self.render_mode != "rgb_array" or self._ring is None:
            return None
        return self._ring[self._head].copy()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self._sim.close()

    # ------------------------------------------------------------ sim state
    @property
    def sim_state_size(self) -> int:
        return self._physics_size + sum(field.size for field in self.task.randomised)

    def get_sim_state(self) -> np.ndarray:
        """The full simulator state, flat (float64).

        MuJoCo's time, qpos, qvel, act, solver warm start and ctrl (mj_getState's
        order), then the model fields the task randomises. Restoring it reproduces
        frames, touch and proprioception exactly, and continues bit for bit.
        """
        physics = np.empty(self._physics_size)
        mujoco.mj_getState(self.model, self.data, physics, SIM_STATE)
        return np.concatenate([physics, *(np.asarray(array, np.float64).ravel() for array in self._field_arrays)])

    def set_sim_state(self, sim_state: np.ndarray) -> None:
        """Restore a state from `get_sim_state` (then `render_frame` shows it)."""
        sim_state = np.asarray(sim_state, np.float64)
        if sim_state.shape != (self.sim_state_size,):
            raise ConfigError(
                f"A {self.task.name} sim state has {self.sim_state_size} values, got shape {sim_state.shape}."
            )
        offset = self._physics_size
        for field, array in zip(self.task.randomised, self._field_arrays):
            array[:] = sim_state[offset : offset + field.size]
            offset += field.size
        mujoco.mj_setState(self.model, self.data, sim_state[: self._physics_size], SIM_STATE)
        mujoco.mj_forward(self.model, self.data)

    def render_frame(self, camera: str | None = None) -> np.ndarray:
        """Render the current sim state from `camera` (default: the env's), as a new array."""
        if self._renderer is None:
            raise ValueError("This env has no camera (camera=None): it renders nothing.")
        camera = camera or self.camera
        check_camera(self.task, camera)
        self._update_scene(self._view(camera))
        return self._renderer.render()

    # -------------------------------------------------------------- helpers
    def _view(self, camera: str) -> tuple[str | mujoco.MjvCamera, np.ndarray]:
        """What `update_scene` takes for `camera` (an XML name or a free camera), and geoms to hide from it."""
        added = self.task.added_camera(camera)
        if isinstance(added, SeeThroughCamera):
            bodies = [self.model.body(name).id for name in added.hidden_bodies]
            return added.base, np.flatnonzero(np.isin(self.model.geom_bodyid, bodies))
        if added is None:
            return camera, np.empty(0, int)
        view = mujoco.MjvCamera()
        view.type = mujoco.mjtCamera.mjCAMERA_FREE
        view.lookat[:] = added.lookat
        view.distance, view.azimuth, view.elevation = added.distance, added.azimuth, added.elevation
        return view, np.empty(0, int)

    def _update_scene(self, view: tuple[str | mujoco.MjvCamera, np.ndarray]) -> None:
        camera, hidden = view
        if len(hidden):
            alpha = self.model.geom_rgba[hidden, 3].copy()
            self.model.geom_rgba[hidden, 3] = 0.0  # MuJoCo draws no geom whose alpha is 0
            try:
                self._renderer.update_scene(self.data, camera=camera)
            finally:
                self.model.geom_rgba[hidden, 3] = alpha
        else:
            self._renderer.update_scene(self.data, camera=camera)
        if self._shifter is not None:
            add_distractors(self._renderer.scene, self._shifter.distractors)

    def _render_into(self, slot: int) -> None:
        self._update_scene(self._camera_view)
        self._renderer.render(out=self._ring[slot])

    def _observation(self) -> dict[str, np.ndarray]:
        obs: dict[str, np.ndarray] = {}
        if self._ring is not None:
            order = (self._head + 1 + np.arange(self.frames)) % self.frames
            obs["rgb"] = self._ring[order]
        if self.use_proprio:
            robot = self.task.robot_dof
            obs["proprio"] = np.concatenate(
                [self.data.qpos[:robot], self.data.qvel[:robot], self.data.site_xpos[self._palm_site]]
            ).astype(np.float32)
        if self.touch_mode != "off":
            values = self.data.sensordata[self._touch_index]
            obs["touch"] = (values > 0).astype(np.float32) if self.touch_mode == "binary" else values.astype(np.float32)
        return obs

    def _info(self, state: np.ndarray, goal_achieved: bool) -> dict[str, Any]:
        return {
            "state": np.asarray(state, np.float64),
            "success": goal_achieved,
            "goal_achieved_steps": self._goal_steps,
            "episode_success": self.task.is_success(self._goal_steps),
        }


def _model_field(model: mujoco.MjModel, kind: str, name: str, attribute: str) -> np.ndarray:
    """A writable view of one body's or site's `pos`/`quat` in `model`."""
    index = model.body(name).id if kind == "body" else model.site(name).id
    return getattr(model, f"{kind}_{attribute}")[index]


def check_camera(spec: TaskSpec, camera: str) -> None:
    """A clear error, listing the valid ones, for a camera the task does not have."""
    if camera not in spec.cameras:
        raise ConfigError(
            f"Unknown camera {camera!r} for task {spec.name!r}: choose one of {', '.join(spec.cameras)}."
        )


def _check_arguments(
    spec: TaskSpec,
    camera: str | None,
    size: int,
    frames: int,
    touch: str,
    quality: str,
    horizon: int | None,
    render_mode: str | None,
) -> None:
    if camera is not None:
        check_camera(spec, camera)
    if size < MIN_SIZE:
        raise ConfigError(f"Image size must be at least {MIN_SIZE} pixels, got {size}.")
    if frames < 1:
        raise ConfigError(f"The frame stack needs at least 1 frame, got frames={frames}.")
    check_choice(TouchMode, touch, "touch mode")
    check_choice(Quality, quality, "render quality")
    if horizon is not None and horizon < 1:
        raise ConfigError(f"The horizon must be at least 1 step, got {horizon}.")
    if render_mode not in (None, "rgb_array"):
        raise ConfigError(f"Unknown render mode {render_mode!r}: only 'rgb_array' is supported.")


def _check_touch_sensors(model: mujoco.MjModel, spec: TaskSpec) -> None:
    names = [model.sensor(int(np.searchsorted(model.sensor_adr, i))).name for i in spec.touch_sensors]
    if not all(name.startswith(TOUCH_SENSOR_PREFIX) for name in names):
        raise RuntimeError(
            f"The {spec.name} model's touch sensors moved (found {names}); dexvil's task table needs updating."
        )
