"""The policy classes beyond the paper's network: diffusion (against diffusers' schedulers) and the chunking
transformer; action chunks from the dataset; chunked acting (receding horizon, temporal ensembling); and
both classes trained, resumed and evaluated through the CLI, a diffusion student under DAgger."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from dexvil.cli.commands import main
from dexvil.core.config import MODELS
from dexvil.core.errors import ConfigError
from dexvil.data.dataset import DemoDataset
from dexvil.networks.diffusion import ddim_step, ddim_timesteps, squared_cosine_betas
from dexvil.networks.policy import StudentPolicy, load_model

SMALL = {"diffusion": {"horizon": 4, "action_steps": 2, "down_dims": (16, 32)},
         "act": {"horizon": 4, "dim_model": 32, "n_heads": 4, "dim_feedforward": 64, "encoder_layers": 1}}


def tiny(policy: str, **options):
    """A policy class's network on 16² single frames, 3 actions."""
    observation = dict(image_size=16, proprio_dim=2, touch_dim=2, action_dim=3, frames=1, channels=(8, 8),
                       feature_dim=16, dropout=0.0, batch_norm=False)
    kind = MODELS.get(policy)
    return kind.build(kind.compose(observation, {**SMALL[policy], **options}))


# ------------------------------------------------------------------------- the noise schedule
def test_the_schedule_and_ddim_match_diffusers():
    diffusers = pytest.importorskip("diffusers")
    reference = diffusers.DDPMScheduler(num_train_timesteps=100, beta_schedule="squaredcos_cap_v2")
    betas = squared_cosine_betas(100)
    np.testing.assert_allclose(betas.numpy(), reference.betas.numpy(), rtol=1e-5)
    alphas_cumprod = torch.cumprod(1 - betas, 0).float()

    for prediction in ("epsilon", "sample"):  # the network predicts the noise, or the clean sample
        ddim = diffusers.DDIMScheduler(num_train_timesteps=100, beta_schedule="squaredcos_cap_v2", clip_sample=True,
                                       set_alpha_to_one=True, steps_offset=0, prediction_type=prediction)
        ddim.set_timesteps(10)
        levels = ddim_timesteps(100, 10)
        assert levels == ddim.timesteps.tolist()
        generator = torch.Generator().manual_seed(0)
        ours = theirs = torch.randn(2, 3, 4, generator=generator)
        for t, previous in zip(levels, [*levels[1:], -1]):
            output = torch.randn(2, 3, 4, generator=generator)  # a stand-in for the network's prediction
            ours = ddim_step(output, t, previous, ours, alphas_cumprod, 1.0, prediction)
            theirs = ddim.step(output, t, theirs).prev_sample
            torch.testing.assert_close(ours, theirs, rtol=1e-4, atol=1e-5)


def test_chunk_options_are_checked():
    with pytest.raises(ConfigError, match="multiple of 2"):
        tiny("diffusion", horizon=3)
    with pytest.raises(ConfigError, match="1 ≤ action_steps ≤ horizon"):
        tiny("act", action_steps=5)
    with pytest.raises(ConfigError, match="The act policy has no option down_dims"):
        tiny("act", down_dims=(8,))


# ------------------------------------------------------------------------------ they learn
@pytest.mark.parametrize("policy, options, steps", [("diffusion", {}, 800),
                                                   ("diffusion", {"prediction": "epsilon"}, 800), ("act", {}, 150)])
def test_each_class_learns_a_chunk_that_depends_on_the_picture(policy, options, steps):
    """Black frames → one chunk, white frames → another: after training, each picture's sampled chunk is
    nearer its own target than the other's (a network that ignored its condition could not)."""
    torch.manual_seed(0)
    model = tiny(policy, **options)
    frames = torch.stack([torch.zeros(16, 16, 3, dtype=torch.uint8), torch.full((16, 16, 3), 255, dtype=torch.uint8)])
    targets = torch.tensor([[[0.5, -0.5, 0.2]] * 4, [[-0.6, 0.3, 0.8], [-0.6, 0.3, 0.7], [-0.5, 0.3, 0.6],
                                                      [-0.4, 0.3, 0.5]]])
    batch = {"frames": frames, "stacks": torch.arange(2).repeat(16)[:, None], "proprio": torch.zeros(32, 2),
             "touch": torch.zeros(32, 2), "action": targets[:, 0].repeat(16, 1), "actions": targets.repeat(16, 1, 1)}
    optimizer = torch.optim.Adam(model.parameters(), lr=3e-3)
    for _ in range(steps):
        loss = model.training_loss(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    model.eval()
    with torch.no_grad():
        chunks = model.actions(model.encode(frames[:, None]), torch.zeros(2, 2), torch.zeros(2, 2))
    assert chunks.shape == (2, 4, 3)
    error = (chunks[:, None] - targets[None]).abs().mean(dim=(2, 3))  # [sample, target]
    assert error[0, 0] < error[0, 1] and error[1, 1] < error[1, 0], error
    assert error.diagonal().max() < 0.15, error


@pytest.mark.parametrize("policy", ["visuomotor", "diffusion", "act"])
def test_without_proprio_velocity_a_class_reads_positions_and_not_velocities(policy):
    """--no-proprio-velocity: the joint velocities (entries 3-5 of 3 joints' positions, velocities and the palm's
    position) change nothing a network computes; a position does."""
    torch.manual_seed(0)
    observation = dict(image_size=16, proprio_dim=9, touch_dim=2, action_dim=3, frames=1, channels=(8, 8),
                       feature_dim=16, dropout=0.0, batch_norm=False, proprio_velocity=False)
    kind = MODELS.get(policy)
    model = kind.build(kind.compose(observation, SMALL.get(policy, {}))).eval()
    frames = torch.zeros(1, 1, 16, 16, 3, dtype=torch.uint8)
    proprio = torch.randn(1, 9)

    def acted(proprio: torch.Tensor) -> torch.Tensor:
        if hasattr(model, "generator"):
            model.generator.manual_seed(0)
        with torch.no_grad():
            return model.actions(model.encode(frames), proprio, torch.zeros(1, 2))

    moved = proprio.clone()
    moved[:, 3:6] += 5.0
    assert torch.equal(acted(proprio), acted(moved)), "velocities are not fed"
    moved[:, 0] += 5.0
    assert not torch.equal(acted(proprio), acted(moved)), "positions are"


# -------------------------------------------------------------------------------- the dataset
def test_the_dataset_gives_action_chunks_padded_at_the_episode_end(door_dataset):
    data = DemoDataset(door_dataset, frames=3, split="all")
    first_length = data.episode_lengths[0]
    indices = torch.tensor([0, first_length - 2, first_length])
    batch = data.frame_batch(indices, horizon=4)
    actions = data.batch(torch.arange(first_length + 4))["action"]
    torch.testing.assert_close(batch["actions"][0], actions[0:4])
    # Two steps before the end: its last two actions, then the last one repeated (never the next episode's).
    torch.testing.assert_close(batch["actions"][1], actions[[first_length - 2, first_length - 1,
                                                             first_length - 1, first_length - 1]])
    torch.testing.assert_close(batch["actions"][2], actions[first_length : first_length + 4])
    assert "actions" not in data.frame_batch(indices), "horizon 1: the single actions only"


# ------------------------------------------------------------------------------ chunked acting
class _Counting(torch.nn.Module):
    """Chunk k of an episode is k·10 + (0, 1, …, horizon−1), as a test of how chunks are executed."""

    def __init__(self, config) -> None:
        super().__init__()
        self.config, self.horizon, self.calls = config, config.horizon, 0

    def encode(self, rgb):
        return rgb

    def actions(self, encoded, proprio, touch):
        self.calls += 1
        chunk = 10.0 * (self.calls - 1) + torch.arange(self.horizon, dtype=torch.float32)
        return chunk[None, :, None].expand(1, -1, 2)


def _acted(config, steps: int) -> list[float]:
    student = StudentPolicy(_Counting(config), cache_frames=False)
    student.reset()
    obs = {"rgb": np.zeros((1, 2, 2, 3), np.uint8)}
    return [float(student.act(obs)[0]) for _ in range(steps)]


def test_receding_horizon_executes_action_steps_of_each_chunk():
    config = MODELS.get("diffusion").compose(dict(image_size=16, proprio_dim=2, touch_dim=2, action_dim=2),
                                             {"horizon": 4, "action_steps": 3})
    assert _acted(config, 7) == [0, 1, 2, 10, 11, 12, 20]


def test_temporal_ensembling_averages_every_chunks_action_for_the_step():
    config = MODELS.get("act").compose(dict(image_size=16, proprio_dim=2, touch_dim=2, action_dim=2),
                                       {"horizon": 3, "ensemble": 0.5})
    acted = _acted(config, 4)
    w = np.exp(-0.5 * np.arange(3))
    # Step 1: chunk 0's action 1 and chunk 1's action 0; step 2 onwards: three chunks overlap.
    expected = [0.0, (w[0] * 1 + w[1] * 10) / w[:2].sum(), (w[0] * 2 + w[1] * 11 + w[2] * 20) / w.sum(),
                (w[0] * 12 + w[1] * 21 + w[2] * 30) / w.sum()]
    np.testing.assert_allclose(acted, expected, rtol=1e-6)


# --------------------------------------------------------------------- through the CLI, end to end
FLAGS = {"diffusion": ["--down-dims", "16,32", "--horizon", "4", "--action-steps", "2", "--inference-steps", "4"],
         "act": ["--horizon", "4", "--dim-model", "32", "--n-heads", "4", "--dim-feedforward", "64"]}


@pytest.mark.parametrize("policy", ["diffusion", "act"])
def test_a_policy_class_trains_resumes_and_evaluates_with_workers(policy, door_dataset, tmp_path, capsys):
    run = tmp_path / policy
    common = ["train", "bc", "--dataset", str(door_dataset), "--out", str(run), "--policy", policy, *FLAGS[policy],
              "--batch-size", "32", "--workers", "1"]
    assert main([*common, "--epochs", "1"]) == 0
    assert main([*common, "--epochs", "2", "--resume"]) == 0
    stored = json.loads((run / "config.json").read_text())["model"]
    assert stored["type"] == policy and stored["horizon"] == 4
    lines = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert [line["epoch"] for line in lines] == [1, 2]
    _, model = load_model(run)
    assert type(model).__name__ == {"diffusion": "DiffusionPolicy", "act": "ChunkingTransformer"}[policy]
    capsys.readouterr()
    assert main(["eval", str(run), "--episodes", "2", "--workers", "2", "--json"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert main(["eval", str(run), "--episodes", "2", "--workers", "1", "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert [e["episode_return"] for e in first["per_episode"]] == [e["episode_return"] for e in again["per_episode"]], \
        "an episode depends on its seed alone, not on the worker that ran it"


def test_dagger_trains_a_diffusion_student(tmp_path):
    run = tmp_path / "dagger"
    assert main(["train", "dagger", "--task", "door", "--out", str(run), "--policy", "diffusion", *FLAGS["diffusion"],
                 "--rounds", "2", "--episodes-per-round", "2", "--epochs-per-round", "1", "--size", "32",
                 "--eval-episodes", "1", "--workers", "1", "--batch-size", "32"]) == 0
    rounds = [json.loads(line) for line in (run / "dagger.jsonl").read_text().splitlines()]
    assert [r["trajectories"] for r in rounds] == [2, 4] and rounds[1]["beta"] < 1
    assert json.loads((run / "config.json").read_text())["model"]["type"] == "diffusion"
