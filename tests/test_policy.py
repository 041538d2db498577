"""StudentPolicy: acting on one new frame per step equals acting on the whole stack, and never on a stale frame."""

import numpy as np
import pytest
import torch

from dexvil.core.tasks import get_task
from dexvil.networks.models import ModelConfig, VisuomotorPolicy
from dexvil.networks.policy import StudentPolicy
from dexvil.sim.env import make_env
from dexvil.sim.rollout import run_episode


def _student_model(task: str, seed: int = 0, **options) -> VisuomotorPolicy:
    spec = get_task(task)
    torch.manual_seed(seed)
    model = VisuomotorPolicy(ModelConfig(image_size=32, proprio_dim=spec.proprio_dim, touch_dim=len(spec.touch_sensors),
                                         action_dim=spec.action_dim, **options))
    for module in model.modules():  # non-trivial batch-norm statistics, as after training
        if isinstance(module, torch.nn.BatchNorm2d):
            module.running_mean.uniform_(-0.2, 0.2)
            module.running_var.uniform_(0.5, 2.0)
    return model


class _Compare:
    """Acts with the caching student, asserting at each step that the whole-stack student agrees."""

    def __init__(self, model: VisuomotorPolicy) -> None:
        self.cached, self.full = StudentPolicy(model), StudentPolicy(model, cache_frames=False)
        self.steps = 0

    def reset(self) -> None:
        self.cached.reset()
        self.full.reset()

    def act(self, obs):
        action = self.cached.act(obs)
        np.testing.assert_allclose(action, self.full.act(obs), rtol=1e-5, atol=1e-5)
        self.steps += 1
        return action


@pytest.mark.parametrize("task,encoder", [("door", "flatten"), ("pen", "spatial-softmax")])
def test_caching_acts_like_the_whole_stack_over_whole_episodes(task, encoder):
    policy = _Compare(_student_model(task, encoder=encoder))
    env = make_env(task, size=32)
    try:
        result = run_episode(env, policy, seed=3)
    finally:
        env.close()
    assert policy.steps == result.length == get_task(task).horizon


def test_the_cache_never_reuses_a_frame_of_another_episode():
    model = _student_model("door")
    cached, full = StudentPolicy(model), StudentPolicy(model, cache_frames=False)
    env = make_env("door", size=32)
    try:
        obs, _ = env.reset(seed=0)
        for _ in range(5):
            cached.act(obs)
            obs, *_ = env.step(env.action_space.sample())
        for seed in (1, 2):  # a new seed, with and without reset()
            obs, _ = env.reset(seed=seed)
            if seed == 2:
                cached.reset()
            for _ in range(3):
                np.testing.assert_allclose(cached.act(obs), full.act(obs), rtol=1e-5, atol=1e-5)
                obs, *_ = env.step(env.action_space.sample())
    finally:
        env.close()
    stale = {**obs, "rgb": obs["rgb"][[2, 1, 0]]}  # older frames that are not the cached ones
    np.testing.assert_allclose(cached.act(stale), full.act(stale), rtol=1e-5, atol=1e-5)


def test_early_fusion_and_pickling_keep_the_choice():
    early = StudentPolicy(_student_model("door", fusion="early"))
    assert not early.cache_frames
    threads = torch.get_num_threads()
    copy = StudentPolicy.__new__(StudentPolicy)
    try:
        copy.__setstate__(StudentPolicy(_student_model("door"), cache_frames=False).__getstate__())
    finally:
        torch.set_num_threads(threads)  # unpickling sets one thread, as for a worker process
    assert not copy.cache_frames and copy.model.config.fusion == "late"
