"""dexvil.jobs.evaluate, value by value: the intervals, the summary, policy adaptation, videos, a run's report.

Real envs at 32×32 with short horizons, the real relocate expert (it succeeds on seed 10000 within 72
steps), and a real (untrained) student checkpoint for `evaluate_run`.
"""

import hashlib
import json
import math
import os
from dataclasses import replace

import imageio_ffmpeg
import numpy as np
import pytest
import torch

from dexvil.core.tasks import get_task
from dexvil.experts import load_expert
from dexvil.jobs.evaluate import (
    _GREEN,
    _GREY,
    _RED,
    EvalSummary,
    _Onboard,
    evaluate,
    evaluate_policy,
    evaluate_run,
    evaluate_student,
    record_video,
    student_video,
    summarize,
    video_frames,
    wilson_interval,
)
from dexvil.sim.env import env_from_config
from dexvil.sim.rollout import EnvConfig, EpisodeResult, run_episode


def _wilson(successes, trials, z):
    """The Wilson bounds in their other textbook form: (2s + z² ± z·√(z² + 4s(n − s)/n)) / (2(n + z²))."""
    root = z * math.sqrt(z * z + 4 * successes * (trials - successes) / trials)
    return ((2 * successes + z * z - root) / (2 * (trials + z * z)),
            (2 * successes + z * z + root) / (2 * (trials + z * z)))


@pytest.mark.parametrize("successes, trials", [(0, 1), (1, 1), (0, 7), (1, 7), (3, 7), (6, 7), (7, 7), (27, 50),
                                               (999, 1000)])
def test_wilson_interval_equals_the_textbook_bounds(successes, trials):
    low, high = _wilson(successes, trials, 1.959964)
    assert wilson_interval(successes, trials) == pytest.approx((max(0.0, low), min(1.0, high)), abs=1e-12)
    assert wilson_interval(successes, trials, z=1.0) == pytest.approx(_wilson(successes, trials, 1.0), abs=1e-12)
    assert 0.0 <= wilson_interval(successes, trials)[0] <= successes / trials <= wilson_interval(successes, trials)[1]


def test_wilson_interval_of_no_trials_is_everything():
    assert wilson_interval(0, 0) == (0.0, 1.0) and wilson_interval(0, 0, z=3.0) == (0.0, 1.0)
    assert wilson_interval(0, 5)[0] == 0.0 and wilson_interval(5, 5)[1] == 1.0


def _result(seed, success, episode_return=1.0, seconds=0.5):
    return EpisodeResult(seed=seed, success=success, goal_achieved_steps=30 if success else 0,
                         episode_return=episode_return, length=200, seconds=seconds)


def test_summarize_every_field():
    results = [_result(0, True, 2.0, 1.0), _result(1, False, -1.0, 2.0), _result(2, True, 5.0, 3.0),
               _result(3, True, 0.0, 6.0)]
    summary = summarize(results)
    assert summary == EvalSummary(episodes=4, success_rate=0.75, success_ci95=wilson_interval(3, 4),
                                  mean_return=1.5, seconds_per_episode=3.0)
    assert summary.as_dict() == {"episodes": 4, "success_rate": 0.75, "success_ci95": wilson_interval(3, 4),
                                 "mean_return": 1.5, "seconds_per_episode": 3.0}
    assert type(summary.mean_return) is float and type(summary.seconds_per_episode) is float
    with pytest.raises(ValueError, match=r"^No episodes to summarise\.$"):
        summarize([])


class _Both:
    """Callable and with act/reset: act wins."""

    def __init__(self):
        self.seen, self.resets = [], 0

    def __call__(self, obs):
        raise AssertionError("act() is preferred over calling the object")

    def act(self, obs):
        self.seen.append(sorted(obs))
        return [0.5, -0.5]

    def reset(self):
        self.resets += 1


def test_onboard_adapts_any_policy():
    obs = {"rgb": np.zeros(1), "proprio": np.ones(2), "state": np.ones(3)}
    both = _Both()
    hidden = _Onboard(both, see_state=False)
    action = hidden.act(obs)
    assert action.dtype == np.float32 and action.tolist() == [0.5, -0.5]
    assert both.seen == [["proprio", "rgb"]]
    _Onboard(both, see_state=True).act(obs)
    assert both.seen[-1] == ["proprio", "rgb", "state"]
    hidden.reset()
    assert both.resets == 1
    seen = []
    plain = _Onboard(lambda o: seen.append(sorted(o)) or np.float64([1.0]), see_state=False)
    plain.reset()  # a function has no reset: nothing happens
    assert plain.act(obs).dtype == np.float32 and seen == [["proprio", "rgb"]]

    class NotCallableReset:
        reset = 3

        def act(self, obs):
            return [0.0]

    _Onboard(NotCallableReset(), see_state=False).reset()
    with pytest.raises(TypeError, match=r"^Expected a callable \(observation dict → action\) or an object with "
                                        r"act\(\), got int\.$"):
        _Onboard(42, see_state=False)
    with pytest.raises(TypeError, match="got NotCallableReset"):
        _Onboard(type("NotCallableReset", (), {"act": 1})(), see_state=False)


def zero_relocate(obs):
    return np.zeros(30, np.float32)


def test_evaluate_policy_runs_the_held_out_seeds_with_a_progress_bar(capsys):
    config = EnvConfig(task="relocate", size=32, horizon=4)
    summary, results = evaluate_policy(config, _Onboard(zero_relocate, False), 2, seed=21, progress=True)
    assert [r.seed for r in results] == [21, 22] and [r.length for r in results] == [4, 4]
    assert summary == summarize(results)
    assert "eval: 100%" in capsys.readouterr().err
    _, results = evaluate_policy(config, _Onboard(zero_relocate, False), 1, progress=False)
    assert [r.seed for r in results] == [10000] and capsys.readouterr().err == ""


def test_evaluate_with_one_worker_takes_a_lambda_and_env_options(tmp_path, capsys):
    summary, results = evaluate(lambda obs: np.zeros(30), "relocate", episodes=2, seed=3, size=32, horizon=5,
                                video=tmp_path / "relocate.mp4", video_episodes=3, progress=False)
    assert [r.seed for r in results] == [3, 4] and [r.length for r in results] == [5, 5]
    assert summary.episodes == 2 and summary.success_rate == 0.0 and capsys.readouterr().err == ""
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(tmp_path / "relocate.mp4"))
    assert frames == 10, "two episodes recorded: video_episodes is capped at the episodes evaluated"
    expert = load_expert("relocate")
    summary, results = evaluate(expert, "relocate", episodes=1, size=32, horizon=72, see_state=True, progress=False)
    assert [r.seed for r in results] == [10000] and summary.success_rate == 1.0, "the expert sees the state"
    with pytest.raises(KeyError):
        evaluate(expert, "relocate", episodes=1, size=32, horizon=2, progress=False)  # no state without see_state


class PidPolicy:
    """Zero actions; leaves a file named after the process that acted (module level: it pickles)."""

    def __init__(self, folder):
        self.folder = folder

    def reset(self):
        pass

    def act(self, obs):
        (self.folder / str(os.getpid())).touch()
        return np.zeros(30, np.float32)


def test_evaluate_with_workers_acts_in_worker_processes_and_checks_that_the_policy_pickles(tmp_path):
    summary, results = evaluate(PidPolicy(tmp_path), "relocate", episodes=2, seed=5, workers=2, size=32, horizon=3,
                                progress=False)
    assert [r.seed for r in results] == [5, 6] and summary.episodes == 2
    pids = {int(path.name) for path in tmp_path.iterdir()}
    assert pids and os.getpid() not in pids, "the episodes ran in worker processes"
    with pytest.raises(ValueError, match=r"^The policy cannot be sent to worker processes \(.*\): define it at module "
                                         r"level \(not a lambda or a local function\), or evaluate with workers=1\.$"):
        evaluate(lambda obs: np.zeros(30), "relocate", episodes=2, workers=2, size=32, horizon=3, progress=False)


def test_evaluate_policy_defaults_to_one_process_with_a_progress_bar(tmp_path, capsys):
    evaluate_policy(EnvConfig(task="relocate", size=32, horizon=2), PidPolicy(tmp_path), 2)  # (one runs here anyway)
    assert [path.name for path in tmp_path.iterdir()] == [str(os.getpid())]
    assert "eval: 100%" in capsys.readouterr().err


def _views(config, policy, seed):
    """Per step: the student's frame, the `fixed` view and whether the goal was achieved, from a plain rollout."""
    views, achieved = [], []
    env = env_from_config(config)
    result = run_episode(env, policy, seed, on_step=lambda obs, action, info: (
        views.append((obs["rgb"][-1], env.render_frame("fixed"))), achieved.append(bool(info["success"]))))
    env.close()
    return views, achieved, result.success


def _check_frames(frames, views, scale, bar):
    for frame, (student, third) in zip(frames, views, strict=True):
        assert frame.shape == (32 * scale + bar, 64 * scale, 3) and frame.dtype == np.uint8
        np.testing.assert_array_equal(frame[:32 * scale:scale, :32 * scale:scale], student)
        np.testing.assert_array_equal(frame[:32 * scale:scale, 32 * scale::scale], third)
        assert (frame[32 * scale:] == frame[-1, 0]).all(), "the bar has one colour"


def test_video_frames_of_a_success_show_both_views_and_the_verdict_bar():
    config = EnvConfig(task="relocate", size=32, horizon=72)
    expert = load_expert("relocate")
    frames = video_frames(config, expert, [10000], scale=1, fps=5, third_person="fixed")
    views, achieved, success = _views(config, expert, 10000)
    assert success and any(achieved) and not all(achieved)
    _check_frames(frames, views, scale=1, bar=4)  # 32 // 16 = 2 < 4
    expected = [_GREEN if achieved[t] else _GREY for t in range(70)] + [_GREEN, _GREEN]  # tail: 5 // 2 steps
    assert [tuple(f[-1, 0]) for f in frames] == [tuple(c) for c in expected]


def test_video_frames_of_failures_episode_after_episode():
    config = EnvConfig(task="relocate", size=32, horizon=6)
    zero = _Onboard(zero_relocate, False)
    frames = video_frames(config, zero, [1, 2], scale=3, fps=1)  # tail: max(1, 1 // 2) = 1 step
    assert len(frames) == 12
    _check_frames(frames, _views(config, zero, 1)[0] + _views(config, zero, 2)[0], scale=3, bar=6)  # 96 // 16
    assert [tuple(f[-1, 0]) for f in frames] == ([tuple(_GREY)] * 5 + [tuple(_RED)]) * 2
    frames = video_frames(config, zero, [1], scale=1, fps=4)
    assert [tuple(f[-1, 0]) for f in frames] == [tuple(_GREY)] * 4 + [tuple(_RED)] * 2


def _untrained_student():
    from dexvil.networks.models import ModelConfig, VisuomotorPolicy

    spec = get_task("relocate")
    model_config = ModelConfig(image_size=32, proprio_dim=spec.proprio_dim, touch_dim=len(spec.touch_sensors),
                               action_dim=spec.action_dim)
    torch.manual_seed(0)
    return model_config, VisuomotorPolicy(model_config)


def _same_weights(a, b) -> bool:
    return all(torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values(), strict=True))


def test_evaluate_student_and_its_video_roll_out_the_network_as_a_student_policy(capsys, monkeypatch):
    import dexvil.jobs.evaluate
    from dexvil.networks.policy import StudentPolicy

    calls = []

    def spy(real):
        """`real`, its arguments recorded (the rollouts below are real; sparse rewards cannot tell seeds apart)."""
        def call(*args, **kwargs):
            calls.append((args, kwargs))
            return real(*args, **kwargs)
        return call

    monkeypatch.setattr(dexvil.jobs.evaluate, "evaluate_policy", spy(evaluate_policy))
    monkeypatch.setattr(dexvil.jobs.evaluate, "video_frames", spy(video_frames))
    _, model = _untrained_student()
    config = EnvConfig(task="relocate", size=32, horizon=14)
    summary = evaluate_student(model, config, 2, seed=40, workers=1)
    (args, kwargs), = calls
    assert args[0] == config and args[2] == 2 and kwargs == {"seed": 40, "workers": 1, "progress": False}
    assert isinstance(args[1], StudentPolicy) and _same_weights(args[1].model, model)
    expected = evaluate_policy(config, args[1], 2, seed=40, progress=False)[0]
    assert summary == replace(expected, seconds_per_episode=summary.seconds_per_episode)
    assert capsys.readouterr().err == "", "no bar by default"
    evaluate_student(model, config, 1, seed=40, workers=2, progress=True)
    assert calls[-1][1] == {"seed": 40, "workers": 2, "progress": True}
    assert "eval: 100%" in capsys.readouterr().err
    frames = student_video(model, config, 41)
    args, kwargs = calls[-1]
    assert args[0] == config and args[2] == [41] and kwargs == {"scale": 2, "fps": 25}
    assert isinstance(args[1], StudentPolicy) and _same_weights(args[1].model, model)
    expected = video_frames(config, StudentPolicy.snapshot(model), [41], scale=2, fps=25)
    assert len(frames) == 14 and all(np.array_equal(a, b) for a, b in zip(frames, expected, strict=True))
    assert [tuple(f[-1, 0]) for f in frames] == [tuple(_GREY)] * 2 + [tuple(_RED)] * 12, "25 fps: a 12-frame tail"


@pytest.fixture
def student_run(tmp_path):
    from dexvil.core.config import RunConfig, write_run_config
    from dexvil.networks.policy import save_checkpoint

    model_config, model = _untrained_student()
    run = tmp_path / "run"
    write_run_config(run, RunConfig(model=model_config, env=EnvConfig(task="relocate", size=32, horizon=3),
                                    dataset_env_args={}, train={}))
    save_checkpoint(run, model, torch.optim.SGD(model.parameters(), lr=0.1), {"epoch": 0})
    return run


def test_evaluate_run_writes_and_reuses_its_report(student_run, capsys):
    sha = hashlib.sha256((student_run / "checkpoint" / "model.safetensors").read_bytes()).hexdigest()
    report = evaluate_run(student_run, 2, seed=40, progress=False)
    path = student_run / "eval_seed40_n2.json"
    assert json.loads(path.read_text()) == json.loads(json.dumps(report)) and path.read_text().endswith("}\n")
    assert path.read_text().startswith('{\n  "run": ')  # indented by 2
    assert report["run"] == str(student_run) and report["task"] == "relocate" and report["seeds"] == [40, 41]
    assert report["checkpoint_sha256"] == sha and report["episodes"] == 2
    assert [e["seed"] for e in report["per_episode"]] == [40, 41] and report["per_episode"][0]["length"] == 3
    assert set(report) == {"run", "task", "seeds", "episodes", "success_rate", "success_ci95", "mean_return",
                           "seconds_per_episode", "checkpoint_sha256", "per_episode", "shift"}
    assert report["shift"] == {"factors": [], "level": "easy"}, "no shift unless asked"
    path.write_text(json.dumps({**report, "marker": 1}))
    capsys.readouterr()
    assert evaluate_run(student_run, 2, seed=40, progress=False, reuse=True)["marker"] == 1, "same checkpoint: reused"
    assert "marker" not in evaluate_run(student_run, 2, seed=40, progress=False), "reuse is asked for"
    path.write_text(json.dumps({**report, "marker": 1, "checkpoint_sha256": "0" * 64}))
    assert "marker" not in evaluate_run(student_run, 2, seed=40, progress=False, reuse=True), "another checkpoint"
    path.write_text('{"run": ')  # a damaged cache (killed mid-write): evaluated again, and written anew
    assert evaluate_run(student_run, 2, seed=40, progress=False, reuse=True)["checkpoint_sha256"] == sha
    assert json.loads(path.read_text())["seeds"] == [40, 41]
    assert capsys.readouterr().err == "", "progress=False: no progress bar"
    capsys.readouterr()
    assert evaluate_run(student_run, 1)["seeds"] == [10000, 10000]
    assert "eval: 100%" in capsys.readouterr().err, "a progress bar by default"
    assert (student_run / "eval_seed10000_n1.json").is_file()


def test_evaluate_defaults(capsys):
    """100 episodes from seed 10000, with a progress bar."""
    summary, results = evaluate(zero_relocate, "relocate", size=32, horizon=1)
    assert summary.episodes == 100 and [r.seed for r in results] == list(range(10000, 10100))
    assert "eval: 100%" in capsys.readouterr().err


def test_evaluate_video_defaults(tmp_path):
    """3 video episodes at 4× scale and 50 fps."""
    evaluate(zero_relocate, "relocate", episodes=4, size=32, horizon=2, video=tmp_path / "v.mp4", progress=False)
    reader = imageio_ffmpeg.read_frames(str(tmp_path / "v.mp4"))
    meta = next(reader)
    assert meta["size"] == (256, 144) and meta["fps"] == 50.0  # 32·4 + 8 = 136 rows, resized to 144 by the MP4
    rest = list(reader)
    assert len(rest) == 6, "3 episodes of two steps"
    first = _unresized(rest[0], (144, 256), 136)[:128:4, 128::4]
    env = env_from_config(EnvConfig(task="relocate", size=32))
    env.reset(seed=10000)
    fixed, student = env.render_frame("fixed").astype(float), env.render_frame("vil_camera").astype(float)
    env.close()
    assert np.abs(first - fixed).mean() < 0.5 * np.abs(first - student).mean(), "the third-person view is `fixed`"


def _unresized(raw, size, height):
    """An MP4 frame with its rows back to `height` (imageio resizes frames to a multiple of 16 rows)."""
    frame = np.frombuffer(raw, np.uint8).reshape(*size, 3).astype(float)
    return frame[np.minimum(((np.arange(height) + 0.5) * size[0] / height).astype(int), size[0] - 1)]


def test_record_video_passes_scale_view_and_fps_on(tmp_path):
    config = EnvConfig(task="relocate", size=32, horizon=8)
    path = record_video(config, _Onboard(zero_relocate, False), [7], tmp_path / "v.mp4", scale=2, fps=10,
                        third_person="close")
    assert path == tmp_path / "v.mp4"
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    assert meta["size"] == (128, 80) and meta["fps"] == 10.0  # 32·2 + 4 = 68 rows, resized to 80 by the MP4
    frames = [_unresized(raw, (80, 128), 68) for raw in reader]
    right = frames[0][:64, 64:].reshape(32, 2, 32, 2, 3).mean((1, 3))  # back to 32×32 (the MP4 is lossy)
    env = env_from_config(config)
    env.reset(seed=7)
    views = {camera: env.render_frame(camera).astype(float) for camera in ("close", "fixed", "vil_camera")}
    env.close()
    error = {camera: np.abs(right - view).mean() for camera, view in views.items()}
    assert error["close"] < 0.8 * min(error["fixed"], error["vil_camera"]), error
    red = [bool(np.abs(frame[66, 64] - _RED).max() < 40) for frame in frames]  # the bar: rows 64-67
    assert red == [False] * 3 + [True] * 5, "the verdict over the last half second (5 frames) at 10 fps"


def test_video_frames_defaults():
    frames = video_frames(EnvConfig(task="relocate", size=32, horizon=30), _Onboard(zero_relocate, False), [0])
    assert frames[0].shape == (136, 256, 3)
    env = env_from_config(EnvConfig(task="relocate", size=32, horizon=30))
    env.reset(seed=0)
    np.testing.assert_array_equal(frames[0][:128:4, 128::4], env.render_frame("fixed"))
    env.close()
    bars = [tuple(frame[-1, 0]) for frame in frames]
    assert bars == [tuple(_GREY)] * 5 + [tuple(_RED)] * 25, "the verdict over the last half second at 50 fps"
