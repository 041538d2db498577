"""The v0 shaped rewards, checked against gymnasium-robotics' own dense v1 rewards on expert rollouts.

v1 equals v0 for pen; for door, hammer and relocate v1 adds the 0.1·palm
distance that v0 subtracts (the sign bug), so v1 − v0 = 0.2·that distance.
"""

import gymnasium
import numpy as np
import pytest

import dexvil
import dexvil.sim.env  # registers gymnasium-robotics' envs
from dexvil.experts import load_expert
from dexvil.sim.rewards import ShapedReward, shaped_reward

PALM_TO = {"door": ("site", "S_handle"), "hammer": ("body", "Object"), "pen": None, "relocate": ("body", "Object")}


@pytest.mark.parametrize("task", ["door", "hammer", "pen", "relocate"])
def test_v0_reward_against_gymnasium_robotics_dense_v1(task):
    spec = dexvil.get_task(task)
    dense = gymnasium.make(spec.env_id.replace("Sparse-", "-"), disable_env_checker=True).unwrapped
    expert = load_expert(task)
    state, _ = dense.reset(seed=0)
    model, data = dense.model, dense.data
    rewards = []
    for _ in range(spec.horizon):
        state, v1, *_ = dense.step(expert.act({"state": state}))
        v0 = shaped_reward(task)(model, data)
        if PALM_TO[task] is None:
            bug = 0.0
        else:
            kind, name = PALM_TO[task]
            other = data.site_xpos[model.site(name).id] if kind == "site" else data.xpos[model.body(name).id]
            bug = 0.2 * np.linalg.norm(data.site_xpos[model.site("S_grasp").id] - other)
        assert v1 - v0 == pytest.approx(bug, abs=1e-6)
        rewards.append(v0)
    assert max(rewards) > 9.0, "the expert earns the task's success bonus"


def test_wrapper_returns_the_shaped_reward():
    env = ShapedReward(dexvil.make_env("relocate", camera=None))
    env.reset(seed=0)
    _, reward, *_ = env.step(env.action_space.sample() * 0)
    sim = env.unwrapped
    assert reward == shaped_reward("relocate")(sim.model, sim.data) and reward < 0
