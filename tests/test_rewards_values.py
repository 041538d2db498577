"""The v0 shaped rewards, term by term, on real MuJoCo states: bonuses at their thresholds, penalties, branches.

Complements tests/test_rewards.py (which compares with gymnasium-robotics' dense v1 along expert rollouts)
with states the expert never visits: the door's hinge set exactly on each bonus threshold, a dropped pen,
a resting ball, and zero- and random-action rollouts compared with v1.
"""

import gymnasium
import mujoco
import numpy as np
import pytest

import dexvil
import dexvil.sim.env  # registers gymnasium-robotics' envs
from dexvil.sim.rewards import ShapedReward, door_reward, pen_reward, relocate_reward, shaped_reward

PALM_TO = {"door": ("site", "S_handle"), "hammer": ("body", "Object"), "relocate": ("body", "Object")}


def _state_env(task):
    env = dexvil.make_env(task, camera=None)
    env.reset(seed=0)
    return env


def _site(model, data, name):
    return data.site_xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)].copy()


def _body(model, data, name):
    return data.xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)].copy()


def _set_door_hinge(env, hinge):
    model, data = env.unwrapped.model, env.unwrapped.data
    data.qpos[model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "door_hinge")]] = hinge
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    return model, data


def test_door_reward_at_rest_is_the_handle_distance_and_hinge_penalty():
    env = _state_env("door")
    model, data = _set_door_hinge(env, 0.1)
    distance = np.linalg.norm(_site(model, data, "S_grasp") - _site(model, data, "S_handle"))
    assert distance > 0.05
    assert door_reward(model, data) == pytest.approx(-0.1 * distance - 0.1 * (0.1 - 1.57) ** 2, abs=1e-12)
    data.qvel[:] = 0.0
    data.qvel[0] = 30.0  # the velocity penalty: -1e-5 · Σ qvel²
    assert door_reward(model, data) == pytest.approx(-0.1 * distance - 0.1 * (0.1 - 1.57) ** 2 - 1e-5 * 900, abs=1e-12)
    env.close()


@pytest.mark.parametrize("threshold, bonus", [(0.2, 2.0), (1.0, 8.0), (1.35, 10.0)])
def test_door_bonus_starts_just_above_its_threshold(threshold, bonus):
    env = _state_env("door")
    below = {}
    for name, hinge in (("at", threshold), ("above", np.nextafter(threshold, 2.0))):
        model, data = _set_door_hinge(env, hinge)
        distance = np.linalg.norm(_site(model, data, "S_grasp") - _site(model, data, "S_handle"))
        shaped = -0.1 * distance - 0.1 * (hinge - 1.57) ** 2
        below[name] = door_reward(model, data) - shaped
    env.close()
    earlier = {0.2: 0.0, 1.0: 2.0, 1.35: 10.0}[threshold]
    assert below["at"] == pytest.approx(earlier, abs=1e-9), "no bonus exactly at the threshold"
    assert below["above"] == pytest.approx(earlier + bonus, abs=1e-9)


def test_door_full_bonus_when_open():
    env = _state_env("door")
    model, data = _set_door_hinge(env, 1.57)
    distance = np.linalg.norm(_site(model, data, "S_grasp") - _site(model, data, "S_handle"))
    assert door_reward(model, data) == pytest.approx(20.0 - 0.1 * distance, abs=1e-12)
    env.close()


def test_dropped_pen_is_penalised():
    env = _state_env("pen")
    model, data = env.unwrapped.model, env.unwrapped.data
    start = pen_reward(model, data)
    pen = _body(model, data, "Object")
    assert pen[2] > 0.075
    distance = np.linalg.norm(pen - _site(model, data, "eps_ball"))
    axis = _site(model, data, "object_top") - _site(model, data, "object_bottom")
    target = _site(model, data, "target_top") - _site(model, data, "target_bottom")
    similarity = np.dot(axis, target) / np.linalg.norm(axis) / np.linalg.norm(target)
    bonus = 10.0 * (distance < 0.075 and similarity > 0.9) + 50.0 * (distance < 0.075 and similarity > 0.95)
    assert start == pytest.approx(-distance + similarity + bonus, abs=1e-9)
    # Dropped: lower the pen to 0.07 along whichever of its slide joints points up in the world.
    slide = next(j for j in (model.joint(n).id for n in ("OBJTx", "OBJTy", "OBJTz")) if abs(data.xaxis[j][2]) > 0.9)
    data.qpos[model.jnt_qposadr[slide]] -= (pen[2] - 0.07) / data.xaxis[slide][2]
    mujoco.mj_forward(model, data)
    pen = _body(model, data, "Object")
    assert pen[2] == pytest.approx(0.07)
    distance = np.linalg.norm(pen - _site(model, data, "eps_ball"))
    axis = _site(model, data, "object_top") - _site(model, data, "object_bottom")
    target = _site(model, data, "target_top") - _site(model, data, "target_bottom")
    similarity = np.dot(axis, target) / np.linalg.norm(axis) / np.linalg.norm(target)
    assert pen_reward(model, data) == pytest.approx(-distance + similarity - 5.0, abs=1e-9)
    env.close()


def test_pen_bonuses_need_both_position_and_orientation():
    env = _state_env("pen")
    model, data = env.unwrapped.model, env.unwrapped.data
    model.body_quat[model.body("target").id] = data.xquat[model.body("Object").id]  # the goal: the pen's orientation
    mujoco.mj_forward(model, data)
    pen = _body(model, data, "Object")
    distance = np.linalg.norm(pen - _site(model, data, "eps_ball"))
    assert distance < 0.075 and pen[2] > 0.075
    assert pen_reward(model, data) == pytest.approx(-distance + 1.0 + 10.0 + 50.0, abs=1e-9)  # at the goal, aligned
    slide = next(j for j in (model.joint(n).id for n in ("OBJTx", "OBJTy", "OBJTz")) if abs(data.xaxis[j][2]) > 0.9)
    data.qpos[model.jnt_qposadr[slide]] -= (pen[2] - 0.07) / data.xaxis[slide][2]  # aligned, but dropped
    mujoco.mj_forward(model, data)
    distance = np.linalg.norm(_body(model, data, "Object") - _site(model, data, "eps_ball"))
    assert distance > 0.075
    assert pen_reward(model, data) == pytest.approx(-distance + 1.0 - 5.0, abs=1e-9), "no bonus away from the goal"
    env.close()


def test_relocate_reward_of_a_resting_and_of_a_lifted_ball():
    env = _state_env("relocate")
    model, data = env.unwrapped.model, env.unwrapped.data
    ball, palm, target = _body(model, data, "Object"), _site(model, data, "S_grasp"), _site(model, data, "target")
    assert ball[2] < 0.04 and np.linalg.norm(ball - target) > 0.1
    assert relocate_reward(model, data) == pytest.approx(-0.1 * np.linalg.norm(palm - ball), abs=1e-12)
    # Move the ball onto the target with its slide joints: lifted, every term and both bonuses.
    slides = [model.jnt_qposadr[model.joint(name).id] for name in ("OBJTx", "OBJTy", "OBJTz")]
    data.qpos[slides] += target - ball
    mujoco.mj_forward(model, data)
    ball, palm = _body(model, data, "Object"), _site(model, data, "S_grasp")
    assert ball[2] > 0.04 and np.linalg.norm(ball - target) < 0.05
    expected = (-0.1 * np.linalg.norm(palm - ball) + 1.0 - 0.5 * np.linalg.norm(palm - target)
                - 0.5 * np.linalg.norm(ball - target) + 30.0)
    assert relocate_reward(model, data) == pytest.approx(expected, abs=1e-9)
    data.qpos[slides[1]] -= 0.07  # lifted, 0.07 from the target: the 0.1 bonus only
    mujoco.mj_forward(model, data)
    ball = _body(model, data, "Object")
    to_target = np.linalg.norm(ball - target)
    assert ball[2] > 0.04 and 0.05 < to_target < 0.1
    expected = (-0.1 * np.linalg.norm(palm - ball) + 1.0 - 0.5 * np.linalg.norm(palm - target) - 0.5 * to_target
                + 10.0)
    assert relocate_reward(model, data) == pytest.approx(expected, abs=1e-9)
    env.close()


@pytest.mark.parametrize("task", ["door", "hammer", "pen", "relocate"])
@pytest.mark.parametrize("actions", ["zero", "random"])
def test_v0_against_v1_off_the_expert_path(task, actions):
    """v1 − v0 is the sign bug's 0.2·palm distance (0 for pen) on states of zero or random actions."""
    spec = dexvil.get_task(task)
    dense = gymnasium.make(spec.env_id.replace("Sparse-", "-"), disable_env_checker=True).unwrapped
    dense.reset(seed=1)
    dense.action_space.seed(1)
    model, data = dense.model, dense.data
    for _ in range(60):
        action = np.zeros(dense.action_space.shape) if actions == "zero" else dense.action_space.sample()
        _, v1, *_ = dense.step(action)
        bug = 0.0
        if task in PALM_TO:
            kind, name = PALM_TO[task]
            other = _site(model, data, name) if kind == "site" else _body(model, data, name)
            bug = 0.2 * np.linalg.norm(_site(model, data, "S_grasp") - other)
        assert v1 - shaped_reward(task)(model, data) == pytest.approx(bug, abs=1e-6)
    dense.close()


@pytest.mark.parametrize("task", ["door", "hammer", "pen", "relocate"])
def test_wrapper_passes_everything_but_the_reward_through(task):
    env = ShapedReward(dexvil.make_env(task, camera=None, horizon=3))
    plain = dexvil.make_env(task, camera=None, horizon=3)
    obs, _ = env.reset(seed=4)
    expected, _ = plain.reset(seed=4)
    for step in range(3):
        action = np.full(env.action_space.shape, 0.1, np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        expected, _, *flags, expected_info = plain.step(action)
        sim = env.unwrapped
        assert reward == shaped_reward(task)(sim.model, sim.data)
        assert (terminated, truncated) == tuple(flags) and truncated == (step == 2)
        np.testing.assert_array_equal(obs["proprio"], expected["proprio"])
        assert info["success"] == expected_info["success"]
    env.close()
    plain.close()
