"""dexvil.algos.lifecycle: the resume check, the time limit, when the student is evaluated, and the Ctrl-C
sentence, the same for every algorithm."""

from dataclasses import replace

import pytest

from dexvil.algos import compose
from dexvil.algos.configs import VisualRLConfig
from dexvil.algos.lifecycle import Lifecycle, open_run
from dexvil.core.config import CheckpointError, PolicyOptions, TrainConfig, read_run_config


def _run(touch=True):
    return compose("visual-rl", VisualRLConfig(task="door", size=32), PolicyOptions(use_touch=touch), TrainConfig())


def test_open_run_refuses_a_taken_folder_and_a_resume_with_nothing_to_resume(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(CheckpointError, match=r"run has no run to resume: drop --resume to start one\.$"):
        open_run(out, _run(), resume=True)
    (out / "metrics.jsonl").parent.mkdir()
    (out / "metrics.jsonl").write_text('{"epoch": 1}\n')
    assert open_run(out, _run(), resume=False) == read_run_config(out)
    assert not (out / "metrics.jsonl").exists(), "a new run starts with no metrics"
    with pytest.raises(CheckpointError, match="already holds a run: pass --resume to continue it, or choose another"):
        open_run(out, _run(), resume=False)


def test_a_resume_keeps_the_folders_student_unless_told_to_refuse_another(tmp_path):
    out = tmp_path / "run"
    first = open_run(out, _run(), resume=False)
    (out / "metrics.jsonl").write_text('{"epoch": 1}\n')
    other = replace(_run(touch=False), train={**first.train, "seed": 7})
    resumed = open_run(out, other, resume=True)
    assert (resumed.model, resumed.env) == (first.model, first.env) and resumed.train["seed"] == 7
    assert (out / "metrics.jsonl").read_text() == '{"epoch": 1}\n', "a resumed run keeps its metrics"
    with pytest.raises(CheckpointError, match="was trained with other model or env options"):
        open_run(out, other, resume=True, keep_student=False)
    bigger = compose("visual-rl", VisualRLConfig(task="door", size=64), PolicyOptions(), TrainConfig())
    with pytest.raises(CheckpointError, match=r"was trained on a dataset with .*'size': 32.*but this one has .*'size': 64"):
        open_run(out, bigger, resume=True)


def test_evaluation_schedule_time_limit_and_the_ctrl_c_sentence(tmp_path):
    settings = TrainConfig(eval_every=2, eval_episodes=3, max_minutes=0.5)
    life = Lifecycle(tmp_path, _run(), settings, unit="PPO iteration", main=False)
    assert [life.evaluates(epoch, final=epoch == 5) for epoch in range(1, 6)] == [False, True, False, True, True]
    assert not Lifecycle(tmp_path, _run(), TrainConfig(eval_every=2), main=False).evaluates(2, final=True)
    assert (life.out_of_time(29.9), life.out_of_time(30.0)) == (False, True)
    assert not Lifecycle(tmp_path, _run(), TrainConfig(), main=False).out_of_time(1e9), "no limit by default"
    closed = []
    with pytest.raises(KeyboardInterrupt) as interrupt, life.running(lambda: 4, lambda: closed.append(True)):
        raise KeyboardInterrupt
    assert str(interrupt.value) == (f"interrupted: the last checkpoint (PPO iteration 4) is in {tmp_path}; rerun "
                                    "with --resume to continue.")
    assert closed == [True]
