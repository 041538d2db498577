"""Behaviour cloning, checkpoints, resume, evaluation and plots, on a real tiny dataset."""

import json
import shutil
from dataclasses import replace

import h5py
import imageio.v2 as imageio
import pytest
import torch
from PIL import Image, ImageSequence
from tensorboard_events import tensorboard_images, tensorboard_scalars

from dexvil.algos.bc import (
    PolicyOptions,
    TrainConfig,
    TrainingDiverged,
    _weight_average,
    _WeightAverage,
    scheduled_lr,
    train_bc,
)
from dexvil.cli.commands import main
from dexvil.core.errors import ConfigError
from dexvil.jobs.collect import CollectConfig, collect
from dexvil.networks.policy import (
    CheckpointError,
    StudentPolicy,
    load_model,
    load_training_state,
    read_run_config,
)
from dexvil.sim.env import env_from_config

TINY = TrainConfig(epochs=2, batch_size=64, eval_episodes=2, eval_workers=2, tensorboard=True)


@pytest.fixture(scope="module")
def trained_run(door_dataset, tmp_path_factory):
    run = tmp_path_factory.mktemp("runs") / "bc"
    result = train_bc(dataset=door_dataset, out=run, config=TINY, progress=False)
    assert result.epochs == 2 and result.steps == 2 * 10 and result.success_rate is not None
    return run


def test_run_folder_layout_and_metrics(trained_run, door_dataset):
    config = read_run_config(trained_run)
    assert config.env.task == "door" and config.env.camera == "vil_camera" and config.env.frames == 3
    assert config.model.image_size == 32 and config.model.use_touch and config.model.loss == "nll"
    assert {p.name for p in (trained_run / "checkpoint").iterdir()} == {"model.safetensors", "optimizer.pt", "trainer.pt"}
    lines = [json.loads(line) for line in (trained_run / "metrics.jsonl").read_text().splitlines()]
    assert [m["epoch"] for m in lines] == [1, 2] and lines[-1]["samples"] == 20 * 64
    assert lines[1]["train_loss"] < lines[0]["train_loss"]
    assert "success_rate" in lines[-1] and "success_rate" not in lines[0]
    _, model = load_model(trained_run)
    with h5py.File(door_dataset) as file:
        stats = file["stats/action_std"][()]
    assert torch.allclose(model.action_std, torch.as_tensor(stats).clamp_min(1e-3))


def test_resume_continues_the_same_run(trained_run, door_dataset, tmp_path):
    run, logged = tmp_path / "resumed", TrainConfig(epochs=1, batch_size=64, tensorboard=True)
    train_bc(dataset=door_dataset, out=run, config=logged, progress=False)
    with pytest.raises(CheckpointError, match="already holds a run: pass --resume"):
        train_bc(dataset=door_dataset, out=run, config=logged, progress=False)
    result = train_bc(dataset=door_dataset, out=run, config=replace(logged, epochs=3), resume=True, progress=False)
    assert (result.epochs, result.steps) == (3, 30)
    assert read_run_config(run).train["epochs"] == 3, "config.json holds the settings the run ends with"
    assert [json.loads(line)["epoch"] for line in (run / "metrics.jsonl").read_text().splitlines()] == [1, 2, 3]
    assert [step for step, _ in tensorboard_scalars(run, "epoch")] == [640, 1280, 1920], "the resumed run's too"


def test_a_weight_average_follows_its_warmed_up_decay_and_a_resume_takes_the_trained_weights_back():
    torch.manual_seed(0)
    model = torch.nn.Linear(3, 2)
    average = _WeightAverage(model, 0.9)
    start = average.model.weight.clone()
    with torch.no_grad():
        model.weight.add_(1.0)
    average.update(model, step=0)  # warm-up: min(0.9, 1/10) = 0.1 of the old average kept
    assert torch.allclose(average.model.weight, 0.1 * start + 0.9 * model.weight)
    kept = average.model.weight.clone()
    average.update(model, step=1000)  # past the warm-up: the decay itself
    assert torch.allclose(average.model.weight, 0.9 * kept + 0.1 * model.weight)
    trained = {name: value + 5.0 for name, value in model.state_dict().items()}
    checkpointed = {name: value.clone() for name, value in model.state_dict().items()}
    resumed = _weight_average(model, TrainConfig(ema=0.9), {"trained_weights": trained})
    assert torch.equal(resumed.model.weight, checkpointed["weight"]), "the checkpoint's weights are the average"
    assert torch.equal(model.weight, trained["weight"]), "training goes on from the trained weights"
    assert _weight_average(model, TrainConfig(), {}) is None


def test_with_a_weight_average_the_checkpoint_holds_it_and_the_run_resumes(door_dataset, tmp_path):
    """--ema: the checkpoint holds the average (what the student acts with), its trainer state the trained
    weights; a resumed run goes on from them."""
    ema, run = TrainConfig(epochs=1, batch_size=64, ema=0.9), tmp_path / "ema"
    train_bc(dataset=door_dataset, out=run, config=ema, progress=False)
    result = train_bc(dataset=door_dataset, out=run, config=replace(ema, epochs=2), resume=True, progress=False)
    assert (result.epochs, result.steps) == (2, 20)
    (_, averaged), (_, state) = load_model(run), load_training_state(run)
    assert all(not torch.equal(weight, state["trained_weights"][name]) for name, weight in averaged.named_parameters())
    with pytest.raises(ValueError, match=r"--ema 1.0 is not a decay: give one in \[0, 1\)"):
        train_bc(dataset=door_dataset, out=tmp_path / "bad", config=replace(ema, ema=1.0), progress=False)


def test_tensorboard_holds_every_number_of_metrics_jsonl(trained_run):
    lines = [json.loads(line) for line in (trained_run / "metrics.jsonl").read_text().splitlines()]
    for tag in ("train_loss", "train_seconds", "step", "epoch"):  # (this dataset has no validation split)
        steps, values = zip(*tensorboard_scalars(trained_run, tag))
        assert list(steps) == [m["samples"] for m in lines], tag
        assert list(values) == pytest.approx([m[tag] for m in lines], rel=1e-6), tag  # float32 in the events
    final = lines[-1]
    assert tensorboard_scalars(trained_run, "success_rate") == [(final["samples"], pytest.approx(final["success_rate"]))]
    assert [value for _, value in tensorboard_scalars(trained_run, "success_ci95_low")] == pytest.approx(
        [final["success_ci95"][0]])
    (step, video), = tensorboard_images(trained_run, "eval_video")
    frames = imageio.mimread(video)
    # The evaluation's first episode (200 steps; the GIF encoder merges identical consecutive frames).
    assert step == final["samples"] and 150 < len(frames) <= 200 and frames[0].shape == (68, 128, 3)


def test_mismatched_dataset_is_refused(trained_run, tmp_path):
    pen = tmp_path / "pen.hdf5"
    collect(CollectConfig(task="pen", episodes=1, out=pen, size=32), progress=False)
    with pytest.raises(CheckpointError, match="was trained on a dataset with .*'door'.*but this one has .*'pen'"):
        train_bc(dataset=pen, out=trained_run, config=TINY, resume=True, progress=False)


def test_nan_loss_stops_with_the_checkpoint_intact(door_dataset, tmp_path):
    run = tmp_path / "diverged"
    train_bc(dataset=door_dataset, out=run, config=TrainConfig(epochs=1, batch_size=64), progress=False)
    before = (run / "checkpoint" / "model.safetensors").read_bytes()
    poisoned = tmp_path / "poisoned.hdf5"
    shutil.copy(door_dataset, poisoned)
    with h5py.File(poisoned, "a") as file:
        file["data/demo_1/actions"][7, 3] = float("nan")
    with pytest.raises(TrainingDiverged, match=r"loss became nan at epoch 2, .* the last checkpoint \(epoch 1\)"):
        train_bc(dataset=poisoned, out=run, config=TrainConfig(epochs=3, batch_size=64), resume=True, progress=False)
    assert (run / "checkpoint" / "model.safetensors").read_bytes() == before


def test_options_reach_the_model(door_dataset, tmp_path):
    run = tmp_path / "options"
    options = PolicyOptions(camera="fixed", frames=2, fusion="early", use_touch=False, policy_options={"loss": "mse"})
    train_bc(dataset=door_dataset, out=run, options=options,
             config=TrainConfig(epochs=1, batch_size=64, augment="shift"), progress=False)
    config = read_run_config(run)
    assert (config.env.camera, config.env.frames, config.env.touch) == ("fixed", 2, "off")
    assert (config.model.fusion, config.model.use_touch, config.model.loss) == ("early", False, "mse")
    student = StudentPolicy.load(run)
    env = env_from_config(config.env)
    obs, info = env.reset(seed=0)
    assert "touch" not in obs and student.act({**obs, "state": info["state"]}).shape == (28,)


def test_init_encoder_starts_a_diffusion_run_from_a_trained_encoder_and_refuses_one_that_does_not_fit(
        trained_run, door_dataset, tmp_path):
    _, source = load_model(trained_run)
    diffusion = PolicyOptions(policy="diffusion", policy_options={"horizon": 4, "action_steps": 2})
    frozen = TrainConfig(epochs=1, batch_size=64, lr=1e-12, init_encoder=str(trained_run))  # steps too small to see
    train_bc(dataset=door_dataset, out=tmp_path / "started", options=diffusion, config=frozen, progress=False)
    train_bc(dataset=door_dataset, out=tmp_path / "fresh", options=diffusion, config=replace(frozen, init_encoder=None),
             progress=False)
    (_, started), (_, fresh) = load_model(tmp_path / "started"), load_model(tmp_path / "fresh")
    for part in ("encoder", "features"):
        for name, weight in getattr(source, part).named_parameters():
            assert torch.allclose(getattr(started, part).get_parameter(name), weight, atol=1e-8)
            assert not torch.allclose(getattr(fresh, part).get_parameter(name), weight, atol=1e-3)
    assert read_run_config(tmp_path / "started").train["init_encoder"] == str(trained_run)
    with pytest.raises(ConfigError, match="does not fit this run's"):
        train_bc(dataset=door_dataset, out=tmp_path / "two_frames", options=replace(diffusion, frames=2),
                 config=frozen, progress=False)


def test_cli_train_eval_video_and_plot(door_dataset, tmp_path, capsys):
    """Through the CLI with the keypoint encoder: train, reload the checkpoint to evaluate, GIF and MP4 videos."""
    run = tmp_path / "cli"
    assert main(["train", "--dataset", str(door_dataset), "--out", str(run), "--epochs", "1", "--batch-size", "64",
                 "--eval-episodes", "1", "--encoder", "spatial-softmax", "--keypoints", "8"]) == 0
    assert "1 epochs, 10 steps" in capsys.readouterr().out
    _, model = load_model(run)
    assert model.config.encoder == "spatial-softmax" and model.encoder[-1].to_keypoints.out_channels == 8
    video = tmp_path / "student.gif"
    assert main(["eval", str(run), "--episodes", "2", "--workers", "2", "--json", "--video", str(video),
                 "--video-episodes", "1"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["episodes"] == 2 and report["seeds"] == [10000, 10001] and len(report["per_episode"]) == 2
    frames = imageio.mimread(video)
    assert all(frame.shape == frames[0].shape for frame in frames)
    # One frame per step of door; Pillow merges identical consecutive frames into one of their summed duration.
    with Image.open(video) as gif:
        durations = [gif.info["duration"] for _ in ImageSequence.Iterator(gif)]
    assert sum(durations) == pytest.approx(200 * 20, abs=len(durations)), "200 steps of 20 ms (50 fps)"
    assert (run / "eval_seed10000_n2.json").is_file()
    assert not (run / "tensorboard").exists(), "TensorBoard only with --log tensorboard"
    assert main(["eval", str(run), "--episodes", "1", "--video", str(tmp_path / "student.avi")]) == 2
    assert "Unknown video format '.avi': use .mp4 or .gif." in capsys.readouterr().err
    assert main(["plot", str(run)]) == 0
    assert (run / "learning_curve.png").stat().st_size > 1000
    assert main(["eval", str(tmp_path / "nothing")]) == 2
    assert "is not a dexvil run" in capsys.readouterr().err


def test_plot_compares_the_held_out_success_of_several_runs(trained_run, tmp_path, capsys):
    other = shutil.copytree(trained_run, tmp_path / "other")
    compare = tmp_path / "figures" / "compare.png"
    assert main(["plot", str(trained_run), str(other), "--out", str(compare)]) == 0
    assert compare.stat().st_size > 10_000 and str(compare) in capsys.readouterr().out
    assert main(["plot", str(trained_run), str(other)]) == 2
    assert "Comparing several runs needs --out" in capsys.readouterr().err
    first_epoch = (other / "metrics.jsonl").read_text().splitlines()[0]  # trained_run evaluates after epoch 2 only
    (other / "metrics.jsonl").write_text(first_epoch + "\n")
    assert main(["plot", str(trained_run), str(other), "--out", str(compare)]) == 2
    assert f"{other} has no held-out evaluation to compare" in capsys.readouterr().err


def test_resume_of_a_run_interrupted_before_its_first_checkpoint_starts_it(trained_run, door_dataset, tmp_path):
    run = tmp_path / "early"
    shutil.copytree(trained_run, run)
    shutil.rmtree(run / "checkpoint")  # as if killed during epoch 1: config.json written, no checkpoint yet
    (run / "metrics.jsonl").unlink()
    result = train_bc(dataset=door_dataset, out=run, config=TrainConfig(epochs=1, batch_size=64), resume=True,
                      progress=False)
    assert result.epochs == 1 and (run / "checkpoint" / "model.safetensors").is_file()


def test_a_corrupt_checkpoint_is_one_sentence(trained_run, tmp_path, capsys):
    run = tmp_path / "corrupt"
    shutil.copytree(trained_run, run)
    (run / "checkpoint" / "model.safetensors").write_bytes(b"not a safetensors file")
    assert main(["eval", str(run), "--episodes", "1", "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "model.safetensors is not a readable safetensors file" in err
    assert "retrain the run, or restore the file" in err


def test_shift_augmentation_trains_but_validation_sees_unshifted_frames(tmp_path):
    from dexvil.data.dataset import DemoDataset

    data = tmp_path / "door10.hdf5"
    collect(CollectConfig(task="door", episodes=10, out=data, size=32, workers=2), progress=False)
    run = tmp_path / "shifted"
    result = train_bc(dataset=data, out=run, config=TrainConfig(epochs=1, batch_size=64, augment="shift"),
                      progress=False)
    _, model = load_model(run)
    valid = DemoDataset(data, split="valid")
    batch = valid.batch(torch.arange(len(valid)))
    with torch.no_grad():
        expected = model.eval().loss(model(batch["rgb"], batch["proprio"], batch["touch"]), batch["action"]).item()
    assert result.valid_loss == pytest.approx(expected, rel=1e-4), "validation frames are not shifted"
    assert read_run_config(run).train["augment"] == "shift"


class StepClock:
    """A clock that moves `step` seconds at each reading: every epoch then lasts exactly `step` seconds."""

    def __init__(self, step: float) -> None:
        self.now, self.step = 0.0, step

    def __call__(self) -> float:
        self.now += self.step
        return self.now


def test_max_minutes_stops_after_the_epoch_that_crosses_it(door_dataset, tmp_path):
    run, config = tmp_path / "timed", TrainConfig(epochs=10, batch_size=64, max_minutes=1.2)  # 72 s
    result = train_bc(dataset=door_dataset, out=run, config=config, progress=False, clock=StepClock(30.0))
    assert (result.epochs, result.train_seconds) == (3, 90.0), "30 s, 60 s, then 90 s ≥ 72 s"
    resumed = train_bc(dataset=door_dataset, out=run, config=replace(config, max_minutes=2.0), resume=True,
                       progress=False, clock=StepClock(30.0))
    assert (resumed.epochs, resumed.train_seconds) == (4, 120.0), "a resumed run counts the time already spent"


def test_ctrl_c_keeps_the_last_epoch_and_says_how_to_resume(door_dataset, tmp_path):
    run = tmp_path / "interrupted"

    def interrupt_after_second(metrics: dict) -> None:
        if metrics["epoch"] == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt, match=r"the last checkpoint \(epoch 2\) is in .*rerun with --resume"):
        train_bc(dataset=door_dataset, out=run, config=TrainConfig(epochs=3, batch_size=64), progress=False,
                 on_epoch=interrupt_after_second)
    assert [json.loads(line)["epoch"] for line in (run / "metrics.jsonl").read_text().splitlines()] == [1, 2]
    result = train_bc(dataset=door_dataset, out=run, config=TrainConfig(epochs=3, batch_size=64), resume=True,
                      progress=False)
    assert (result.epochs, result.steps) == (3, 30)


def test_cosine_schedule_resumes_where_it_stopped(door_dataset, tmp_path):
    cosine = TrainConfig(epochs=3, batch_size=64, lr=1e-3, lr_schedule="cosine")
    assert [scheduled_lr(cosine, epochs) for epochs in (0, 1.5, 3)] == pytest.approx([1e-3, 5e-4, 0.0])
    whole, resumed, constant = tmp_path / "whole", tmp_path / "resumed", tmp_path / "constant"
    train_bc(dataset=door_dataset, out=whole, config=cosine, progress=False)

    def interrupt_after_first(metrics: dict) -> None:
        if metrics["epoch"] == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_bc(dataset=door_dataset, out=resumed, config=cosine, progress=False, on_epoch=interrupt_after_first)
    train_bc(dataset=door_dataset, out=resumed, config=cosine, resume=True, progress=False)
    train_bc(dataset=door_dataset, out=constant, config=replace(cosine, lr_schedule="constant"), progress=False)
    lrs = {run: [json.loads(line)["lr"] for line in (run / "metrics.jsonl").read_text().splitlines()]
           for run in (whole, resumed, constant)}
    last_steps = [scheduled_lr(cosine, epoch + 9 / 10) for epoch in range(3)]  # 10 batches an epoch
    assert lrs[whole] == lrs[resumed] == pytest.approx(last_steps), "each epoch's last step, resumed or not"
    assert lrs[whole][-1] < 3e-5 and lrs[constant] == [1e-3] * 3
