"""VisualHandEnv's contract, on real MuJoCo rendering at 32×32."""

import os
import subprocess
import sys
import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dexvil
from dexvil.core.tasks import TASKS
from dexvil.experts import load_expert

SIZE = 32


@pytest.fixture(params=list(TASKS))
def task(request):
    return request.param


def test_check_env_and_spaces(task):
    env = dexvil.make_env(task, size=SIZE)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gymnasium's advice about unbounded Box limits
        check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=0)
    spec = TASKS[task]
    assert obs["rgb"].shape == (3, SIZE, SIZE, 3) and obs["rgb"].dtype == np.uint8
    assert obs["proprio"].shape == (2 * spec.robot_dof + 3,) and obs["proprio"].dtype == np.float32
    assert obs["touch"].shape == (21,) and obs["touch"].dtype == np.float32
    assert info["state"].dtype == np.float64 and info["state"].shape == (spec.state_dim,)
    assert info["success"] is False and info["goal_achieved_steps"] == 0
    assert obs["rgb"].std() > 5, "the frame should show the scene, not a blank image"
    env.close()


def test_seeded_reset_is_deterministic(task):
    first, second = dexvil.make_env(task, size=SIZE), dexvil.make_env(task, size=SIZE)
    actions = np.random.default_rng(0).uniform(-1, 1, (5, first.action_space.shape[0])).astype(np.float32)
    for env in (first, second):
        env.reset(seed=123)  # two resets: the second seeding must win over any earlier state
    trajectories = []
    for env in (first, second):
        obs, info = env.reset(seed=7)
        frames, states = [obs["rgb"]], [info["state"]]
        for action in actions:
            obs, _, _, _, info = env.step(action)
            frames.append(obs["rgb"])
            states.append(info["state"])
        trajectories.append((np.stack(frames), np.stack(states), env.get_sim_state()))
    (f1, s1, sim1), (f2, s2, sim2) = trajectories
    assert np.array_equal(f1, f2) and np.array_equal(s1, s2) and np.array_equal(sim1, sim2)
    first.reset(seed=8)
    assert not np.array_equal(first.get_sim_state(), second.reset(seed=7) and second.get_sim_state())
    first.close()
    second.close()


def test_frame_stack_starts_with_repeated_first_frame():
    env = dexvil.make_env("door", size=SIZE, frames=3)
    obs0, _ = env.reset(seed=0)
    assert np.array_equal(obs0["rgb"][0], obs0["rgb"][1]) and np.array_equal(obs0["rgb"][1], obs0["rgb"][2])
    action = np.ones(env.action_space.shape, np.float32)
    obs1, *_ = env.step(action)
    obs2, *_ = env.step(action)
    obs3, *_ = env.step(action)
    # Oldest first: each step shifts the stack by one and appends the newest render.
    assert np.array_equal(obs1["rgb"][:2], obs0["rgb"][1:])
    assert np.array_equal(obs2["rgb"][:2], obs1["rgb"][1:])
    assert np.array_equal(obs3["rgb"][:2], obs2["rgb"][1:])
    assert not np.array_equal(obs3["rgb"][2], obs0["rgb"][2]), "the hand moved, so the frame changed"
    assert np.array_equal(obs3["rgb"][2], env.render_frame())
    # A new episode starts a fresh stack.
    obs_new, _ = env.reset(seed=1)
    assert np.array_equal(obs_new["rgb"][0], obs_new["rgb"][2])
    env.close()


def test_touch_fires_during_expert_relocate():
    env = dexvil.make_env("relocate", camera=None, touch="raw")
    binary_env = dexvil.make_env("relocate", camera=None, touch="binary")
    expert = load_expert("relocate")
    obs, info = env.reset(seed=0)
    binary_env.reset(seed=0)
    contacts, done = [], False
    while not done:
        action = expert.act(info["state"])
        obs, _, _, done, info = env.step(action)
        obs_b, *_ = binary_env.step(action)
        assert np.array_equal(obs_b["touch"], (obs["touch"] > 0).astype(np.float32))
        contacts.append(obs_b["touch"])
    contacts = np.stack(contacts)
    assert info["episode_success"], "the relocate expert succeeds on seed 0"
    assert contacts.any(axis=1).mean() > 0.2, "the hand holds the ball for a good part of the episode"
    assert contacts.any(axis=0).sum() >= 3, "several sensors touch the ball"
    assert set(np.unique(contacts)) <= {0.0, 1.0}


def test_options_change_the_observation():
    no_touch = dexvil.make_env("pen", size=SIZE, touch="off", proprio=False, frames=1)
    obs, _ = no_touch.reset(seed=0)
    assert set(obs) == {"rgb"} and obs["rgb"].shape == (1, SIZE, SIZE, 3)
    state_only = dexvil.make_env("pen", camera=None)
    obs, _ = state_only.reset(seed=0)
    assert set(obs) == {"proprio", "touch"}
    with pytest.raises(ValueError, match="no camera"):
        state_only.render_frame()


def test_horizon_and_truncation():
    env = dexvil.make_env("pen", camera=None)
    env.reset(seed=0)
    zero = np.zeros(env.action_space.shape, np.float32)
    steps = 0
    while True:
        steps += 1
        _, _, terminated, truncated, _ = env.step(zero)
        assert not terminated
        if truncated:
            break
    assert steps == 100
    assert dexvil.make_env("pen", camera=None, horizon=7).horizon == 7


def test_sim_state_round_trip_reproduces_frames(task):
    env = dexvil.make_env(task, size=SIZE)
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(10):
        obs, *_ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
    saved, frame, proprio, touch = env.get_sim_state(), obs["rgb"][-1], obs["proprio"], obs["touch"]
    assert saved.shape == (env.sim_state_size,)
    env.reset(seed=99)  # another episode moves the randomised objects
    env.set_sim_state(saved)
    assert np.array_equal(env.render_frame(), frame)
    restored = env._observation()
    assert np.array_equal(restored["proprio"], proprio) and np.array_equal(restored["touch"], touch)
    # ...and the simulation continues bit for bit from a restored state.
    actions = rng.uniform(-1, 1, (3, env.action_space.shape[0])).astype(np.float32)
    first = [env.step(a)[4]["state"] for a in actions]
    env.set_sim_state(saved)
    again = [env.step(a)[4]["state"] for a in actions]
    assert np.array_equal(np.stack(first), np.stack(again))
    with pytest.raises(ValueError, match="sim state has"):
        env.set_sim_state(saved[:-1])


def test_fast_quality_differs_from_paper_quality():
    frames = {}
    for quality in ("fast", "paper"):
        env = dexvil.make_env("door", size=64, quality=quality)
        obs, _ = env.reset(seed=0)
        frames[quality] = obs["rgb"][-1].astype(int)
        env.close()
    difference = np.abs(frames["fast"] - frames["paper"]).mean()
    assert 0 < difference < 40, "same scene, without shadows and reflections"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"task": "drawer"}, "Unknown task 'drawer'"),
        ({"task": "door", "camera": "view_1"}, "Unknown camera 'view_1' for task 'door': choose one of vil_camera, fixed"),
        ({"task": "door", "size": 8}, "at least 16 pixels"),
        ({"task": "door", "frames": 0}, "at least 1 frame"),
        ({"task": "door", "touch": "analog"}, "Unknown touch mode"),
        ({"task": "door", "quality": "ultra"}, "Unknown render quality"),
    ],
)
def test_bad_arguments_are_clear_value_errors(kwargs, message):
    with pytest.raises(ValueError, match=message):
        dexvil.make_env(**kwargs)


def test_missing_gl_backend_is_one_clear_sentence():
    """With a backend whose library is absent, making an env says what to install."""
    backend = "osmesa"
    probe = subprocess.run(
        [sys.executable, "-c", "import ctypes.util; print(ctypes.util.find_library('OSMesa') or '')"],
        capture_output=True, text=True, check=True,
    )
    if probe.stdout.strip():
        pytest.skip("OSMesa is installed here, so it cannot be used to show a missing backend")
    code = "import dexvil\ntry:\n dexvil.make_env('door', size=32)\nexcept Exception as e:\n print(type(e).__name__, e)"
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, check=False, text=True,
        env={**os.environ, "MUJOCO_GL": backend}, timeout=120,
    )
    assert "GLBackendError Could not create an OpenGL context with MUJOCO_GL='osmesa'" in result.stdout
    assert "apt-get install libosmesa6" in result.stdout


def test_close_camera_shows_the_relocate_ball_larger():
    env = dexvil.make_env("relocate", camera="vil_camera", size=128, frames=1)
    env.reset(seed=0)

    def ball_pixels(image: np.ndarray) -> int:  # the ball is the only strongly blue thing (the floor is grey-blue)
        r, g, b = (image[..., i].astype(int) for i in range(3))
        return int(((b > r + 50) & (b > g + 50)).sum())

    far, close = ball_pixels(env.render_frame("vil_camera")), ball_pixels(env.render_frame("close"))
    assert far > 0 and close >= 2 * far, (far, close)
    with pytest.raises(ValueError, match="Unknown camera 'close' for task 'door'"):
        dexvil.make_env("door", camera="close", size=SIZE)
    env.close()


def test_no_table_views_see_through_the_table_top():
    env = dexvil.make_env("pen", camera="view_3_no_table", size=64, frames=1)
    obs, _ = env.reset(seed=0)
    rgba = env.model.geom_rgba.copy()
    below, through = env.render_frame("view_3"), env.render_frame("view_3_no_table")
    assert np.array_equal(obs["rgb"][-1], through)
    assert np.array_equal(env.model.geom_rgba, rgba), "the table is hidden only while that camera renders"
    assert below.std() < 12, "view_3 sees only the table's underside"
    assert through.std() > 2 * below.std() and np.abs(through.astype(int) - below).mean() > 20
    env.close()


def test_gymnasium_ids_make_vectorise_and_pass_the_checker():
    import gymnasium

    from dexvil.core.tasks import gym_id

    assert [gym_id(task) for task in TASKS] == ["dexvil/Door-v0", "dexvil/Hammer-v0", "dexvil/Pen-v0",
                                                "dexvil/Relocate-v0"]
    env = gymnasium.make("dexvil/Relocate-v0", camera="fixed", size=32, frames=2, touch="raw", proprio=False,
                         quality="fast")
    try:
        assert env.spec.max_episode_steps == 200 and env.unwrapped.camera == "fixed"
        obs, _ = env.reset(seed=0)
        assert obs["rgb"].shape == (2, 32, 32, 3) and "proprio" not in obs and obs["touch"].shape == (21,)
        check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()
    pen = gymnasium.make("dexvil/Pen-v0", size=32)
    try:
        pen.reset(seed=1)
        steps, done = 0, False
        while not done:
            *_, terminated, truncated, _ = pen.step(pen.action_space.sample())
            steps, done = steps + 1, terminated or truncated
        assert steps == 100, "the task's horizon"
    finally:
        pen.close()
    vector = gymnasium.make_vec("dexvil/Door-v0", num_envs=2, vectorization_mode="async",
                                vector_kwargs={"context": "spawn"}, size=32)
    try:
        obs, _ = vector.reset(seed=[3, 4])
        assert obs["rgb"].shape == (2, 3, 32, 32, 3)
        obs, reward, terminated, truncated, _ = vector.step(vector.action_space.sample())
        assert reward.shape == (2,) and not terminated.any() and not truncated.any()
    finally:
        vector.close()
