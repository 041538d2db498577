"""The tasks' shaped rewards as mj_envs v0 defined them (DAPG's and the paper's), for visual RL.

gymnasium-robotics 1.4.2's dense v1 rewards add the palm-to-object distance in
door, hammer and relocate instead of subtracting it (fixed upstream only in v2),
so dexvil computes the v0 formulas itself from the simulator, bonuses included.
"""

from __future__ import annotations

from collections.abc import Callable

import gymnasium
import mujoco
import numpy as np

from dexvil.core.errors import ConfigError
from dexvil.core.registry import resolve
from dexvil.core.tasks import PALM_SITE, get_task

RewardFunction = Callable[[mujoco.MjModel, mujoco.MjData], float]


def _site(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> np.ndarray:
    return data.site_xpos[model.site(name).id]


def _body(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> np.ndarray:
    return data.xpos[model.body(name).id]


def door_reward(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    hinge = float(data.qpos[model.jnt_qposadr[model.joint("door_hinge").id]])
    reward = -0.1 * np.linalg.norm(_site(model, data, PALM_SITE) - _site(model, data, "S_handle"))
    reward += -0.1 * (hinge - 1.57) ** 2
    reward += -1e-5 * np.sum(data.qvel**2)
    reward += 2.0 * (hinge > 0.2) + 8.0 * (hinge > 1.0) + 10.0 * (hinge > 1.35)
    return float(reward)


def hammer_reward(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    hammer, head = _body(model, data, "Object"), _site(model, data, "tool")
    nail_to_goal = np.linalg.norm(_site(model, data, "S_target") - _site(model, data, "nail_goal"))
    reward = -0.1 * np.linalg.norm(_site(model, data, PALM_SITE) - hammer)
    reward -= np.linalg.norm(head - _site(model, data, "S_target"))
    reward -= 10.0 * nail_to_goal
    reward -= 1e-2 * np.linalg.norm(data.qvel)
    reward += 2.0 * (hammer[2] > 0.04 and head[2] > 0.04)
    reward += 25.0 * (nail_to_goal < 0.02) + 75.0 * (nail_to_goal < 0.01)
    return float(reward)


def pen_reward(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    pen = _body(model, data, "Object")
    distance = np.linalg.norm(pen - _site(model, data, "eps_ball"))
    pen_axis = _site(model, data, "object_top") - _site(model, data, "object_bottom")
    target_axis = _site(model, data, "target_top") - _site(model, data, "target_bottom")
    similarity = float(np.dot(pen_axis / np.linalg.norm(pen_axis), target_axis / np.linalg.norm(target_axis)))
    reward = -distance + similarity
    reward += 10.0 * (distance < 0.075 and similarity > 0.9) + 50.0 * (distance < 0.075 and similarity > 0.95)
    reward -= 5.0 * (pen[2] < 0.075)  # dropped
    return float(reward)


def relocate_reward(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    ball, palm, target = _body(model, data, "Object"), _site(model, data, PALM_SITE), _site(model, data, "target")
    reward = -0.1 * np.linalg.norm(palm - ball)
    if ball[2] > 0.04:  # lifted off the table
        reward += 1.0 - 0.5 * np.linalg.norm(palm - target) - 0.5 * np.linalg.norm(ball - target)
    to_target = np.linalg.norm(ball - target)
    reward += 10.0 * (to_target < 0.1) + 20.0 * (to_target < 0.05)
    return float(reward)


def shaped_reward(task: str) -> RewardFunction:
    """The shaped reward of `task`, as its `TaskSpec.shaped_reward` names it; a clear error where it has none."""
    spec = get_task(task)
    if spec.shaped_reward is None:
        raise ConfigError(f"The {task} task has no shaped reward (TaskSpec.shaped_reward), which visual RL "
                          "maximises: give it one, or train it by imitation.")
    return resolve(spec.shaped_reward)


class ShapedReward(gymnasium.Wrapper):
    """Replaces a `VisualHandEnv`'s sparse reward with the task's v0 shaped reward.

    Computed on the state the observation shows (after the env's `mj_forward`);
    mj_envs read positions one physics substep older, a negligible difference.
    """

    def __init__(self, env: gymnasium.Env) -> None:
        super().__init__(env)
        self._reward = shaped_reward(env.unwrapped.task.name)

    def step(self, action):
        obs, _, terminated, truncated, info = self.env.step(action)
        sim = self.env.unwrapped
        return obs, self._reward(sim.model, sim.data), terminated, truncated, info
