"""dexvil's renderer: the frames of `mujoco.Renderer`, drawn in one OpenGL context per thread."""

import threading

import mujoco
import numpy as np
import pytest

import dexvil
from dexvil.core.tasks import TASKS
from dexvil.sim import renderer as render
from dexvil.sim.renderer import create_renderer, without_shadows


def mujoco_frames(env: dexvil.VisualHandEnv, cameras: list[str], quality: str) -> list[np.ndarray]:
    """The frames `mujoco.Renderer` draws of `env`'s current state with dexvil's quality settings."""
    with mujoco.Renderer(env.model, env.size, env.size) as renderer:
        if quality == "fast":
            without_shadows(renderer.scene)
        original, env._renderer = env._renderer, renderer
        try:
            return [env.render_frame(camera) for camera in cameras]
        finally:
            env._renderer = original


@pytest.mark.parametrize(("task", "quality"), [(task, "fast") for task in sorted(TASKS)] + [("pen", "paper")])
def test_frames_equal_mujoco_renderers_on_every_camera(task, quality):
    """Fixed, see-through and free cameras: pixel for pixel what mujoco.Renderer draws (pen has Table I's views)."""
    env = dexvil.make_env(task, size=32, quality=quality)
    env.reset(seed=3)
    for _ in range(3):
        env.step(env.action_space.sample())
    cameras = TASKS[task].cameras
    for camera, expected in zip(cameras, mujoco_frames(env, cameras, quality)):
        assert np.array_equal(env.render_frame(camera), expected), camera
    env.close()


def test_renderers_of_a_thread_share_its_context_and_draw_their_own_model():
    """Interleaved renderers of two models in one context each keep drawing their own scene."""
    door, pen = dexvil.make_env("door", size=32), dexvil.make_env("pen", size=32)
    assert door._renderer._gl is pen._renderer._gl
    door.reset(seed=0)
    pen.reset(seed=0)
    expected = {env.task.name: mujoco_frames(env, ["vil_camera"], "fast")[0] for env in (door, pen)}
    for _ in range(2):
        for env in (door, pen):
            assert np.array_equal(env.render_frame(), expected[env.task.name])
    door.close()  # freeing one model's textures leaves the other's
    assert np.array_equal(pen.render_frame(), expected["pen"])
    pen.close()


def test_another_thread_gets_its_own_context_and_the_same_frames():
    env = dexvil.make_env("door", size=32)
    env.reset(seed=1)
    here = env.render_frame()
    result = {}

    def draw():
        other = dexvil.make_env("door", size=32)
        other.reset(seed=1)
        result["frame"], result["context"] = other.render_frame(), other._renderer._gl
        other.close()

    thread = threading.Thread(target=draw)
    thread.start()
    thread.join(timeout=60)
    assert result["context"] is not env._renderer._gl
    assert np.array_equal(result["frame"], here)
    env.close()


def test_closed_renderer_and_unknown_camera_are_clear_errors():
    env = dexvil.make_env("door", camera=None)
    env.reset(seed=0)
    renderer = create_renderer(env.model, 32)
    with pytest.raises(ValueError, match="The model has no camera named 'nowhere'"):
        renderer.update_scene(env.data, camera="nowhere")
    renderer.update_scene(env.data, camera="vil_camera")
    out = np.zeros((32, 32, 3), np.uint8)
    assert renderer.render(out=out) is out and out.any()
    renderer.close()
    renderer.close()  # closing twice is harmless
    with pytest.raises(RuntimeError, match="This renderer is closed"):
        renderer.render()
    assert render._thread.context is not None  # the shared context outlives its renderers
    env.close()
