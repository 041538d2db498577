"""The visuomotor network: shapes for any image size, fusion modes, inputs, loss."""

import pytest
import torch

from dexvil.networks.models import ModelConfig, SpatialSoftmax, VisuomotorPolicy


def _inputs(batch, frames, size, seed=0):
    generator = torch.Generator().manual_seed(seed)
    rgb = torch.randint(0, 256, (batch, frames, size, size, 3), dtype=torch.uint8, generator=generator)
    return rgb, torch.randn(batch, 59, generator=generator), torch.randint(0, 2, (batch, 21), generator=generator).float()


@pytest.mark.parametrize("size", [32, 48, 64, 128])
@pytest.mark.parametrize("fusion", ["late", "early"])
def test_any_image_size_and_fusion(size, fusion):
    model = VisuomotorPolicy(ModelConfig(image_size=size, proprio_dim=59, touch_dim=21, action_dim=28, fusion=fusion))
    assert model(*_inputs(2, 3, size)).shape == (2, 28)
    per_frame = (size // 8) ** 2 * 32  # three 2× poolings, 32 maps in the last conv
    assert model.features[2].in_features == per_frame * (3 if fusion == "late" else 1)
    assert model.encoder[0].in_channels == (3 if fusion == "late" else 9)


def test_the_papers_layers():
    model = VisuomotorPolicy(ModelConfig(image_size=128, proprio_dim=59, touch_dim=21, action_dim=28))
    convs = [m for m in model.encoder if isinstance(m, torch.nn.Conv2d)]
    assert [c.out_channels for c in convs] == [16, 32, 32, 32] and all(c.kernel_size == (3, 3) for c in convs)
    assert sum(isinstance(m, torch.nn.BatchNorm2d) for m in model.encoder) == 4
    assert sum(isinstance(m, torch.nn.MaxPool2d) for m in model.encoder) == 3
    assert model.features[2].out_features == 200 and model.head[0].out_features == 128 + 59 + 21


def test_without_touch_or_proprio_the_inputs_are_not_read():
    config = ModelConfig(image_size=32, proprio_dim=59, touch_dim=21, action_dim=28, use_touch=False, use_proprio=False)
    model = VisuomotorPolicy(config).eval()
    rgb, _, _ = _inputs(2, 3, 32)
    assert model(rgb).shape == (2, 28)
    assert model.head[0].in_features == 200


def test_normalisation_and_loss_learn_a_fixed_batch():
    model = VisuomotorPolicy(ModelConfig(image_size=32, proprio_dim=59, touch_dim=21, action_dim=28))
    model.set_stats({"proprio_mean": torch.full((59,), 2.0), "proprio_std": torch.zeros(59),
                     "action_mean": torch.full((28,), 0.5), "action_std": torch.full((28,), 0.1)})
    assert torch.all(model.proprio_std == 1e-3), "a joint that never moves does not divide by zero"
    assert torch.allclose(model.unnormalise_action(model.normalise_action(torch.ones(28))), torch.ones(28))
    rgb, proprio, touch = _inputs(16, 3, 32)
    action = 0.5 + 0.1 * torch.randn(16, 28, generator=torch.Generator().manual_seed(1))
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    losses = []
    for _ in range(30):
        loss = model.loss(model(rgb, proprio + 2.0, touch), action)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert losses[-1] < losses[0] - 1.0
    mse = VisuomotorPolicy(ModelConfig(image_size=32, proprio_dim=59, touch_dim=21, action_dim=28, loss="mse"))
    assert mse.loss(torch.zeros(2, 28), mse.action_mean.expand(2, 28)).item() == 0.0


def test_bad_options_are_clear():
    with pytest.raises(ValueError, match="Unknown fusion 'middle'"):
        ModelConfig(image_size=32, proprio_dim=1, touch_dim=1, action_dim=1, fusion="middle")
    with pytest.raises(ValueError, match="Unknown loss"):
        ModelConfig(image_size=32, proprio_dim=1, touch_dim=1, action_dim=1, loss="l1")
    with pytest.raises(ValueError, match="Unknown encoder 'resnet'"):
        ModelConfig(image_size=32, proprio_dim=1, touch_dim=1, action_dim=1, encoder="resnet")


def test_spatial_softmax_finds_a_peak():
    layer = SpatialSoftmax(in_channels=1, keypoints=1, height=9, width=17)
    with torch.no_grad():
        layer.to_keypoints.weight.fill_(1.0)
        layer.to_keypoints.bias.zero_()
        layer.log_temperature.fill_(-3.0)  # sharp
    maps = torch.zeros(2, 1, 9, 17)
    maps[0, 0, 0, 16] = 1.0  # top right
    maps[1, 0, 4, 4] = 1.0  # centre row, a quarter across
    assert torch.allclose(layer(maps), torch.tensor([[1.0, -1.0], [-0.5, 0.0]]), atol=1e-3)


@pytest.mark.parametrize("fusion", ["late", "early"])
def test_spatial_softmax_policy_shapes(fusion):
    config = ModelConfig(image_size=64, proprio_dim=59, touch_dim=21, action_dim=28, fusion=fusion,
                         encoder="spatial-softmax", encoder_options={"keypoints": 16})
    model = VisuomotorPolicy(config)
    assert model(*_inputs(2, 3, 64)).shape == (2, 28)
    assert sum(isinstance(m, torch.nn.MaxPool2d) for m in model.encoder) == 2
    assert model.features[2].in_features == 2 * 16 * (3 if fusion == "late" else 1)


def test_spatial_softmax_policy_learns_where_a_small_dot_is():
    """What relocate needs: regress the position of a 2-px object from pixels."""
    generator = torch.Generator().manual_seed(0)
    config = ModelConfig(image_size=32, proprio_dim=1, touch_dim=1, action_dim=2, frames=1, use_proprio=False,
                         use_touch=False, encoder="spatial-softmax", encoder_options={"keypoints": 8}, loss="mse")
    torch.manual_seed(0)
    model = VisuomotorPolicy(config)
    optimizer = torch.optim.Adam(model.parameters(), lr=3e-3)

    def batch(n):
        where = torch.randint(2, 30, (n, 2), generator=generator)
        rgb = torch.zeros(n, 1, 32, 32, 3, dtype=torch.uint8)
        for i, (row, col) in enumerate(where.tolist()):
            rgb[i, 0, row:row + 2, col:col + 2] = 255
        return rgb, (where.float() - 16) / 16

    for _ in range(150):
        rgb, target = batch(32)
        loss = model.loss(model(rgb), target)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    model.eval()
    rgb, target = batch(64)
    with torch.no_grad():
        error = (model(rgb) - target).abs().mean().item()
    assert error < 0.03, f"mean error {error:.3f} of the [-1, 1] range (guessing the centre gives ~0.45)"




@pytest.mark.parametrize("fusion,encoder", [("late", "flatten"), ("late", "spatial-softmax"), ("early", "flatten")])
def test_stacks_over_distinct_frames_equal_the_stacked_forward(fusion, encoder):
    config = ModelConfig(image_size=32, proprio_dim=59, touch_dim=21, action_dim=28, fusion=fusion, encoder=encoder)
    model = VisuomotorPolicy(config).eval()
    frames, proprio, touch = _inputs(7, 1, 32)
    stacks = torch.tensor([[0, 0, 0], [0, 0, 1], [0, 1, 2], [4, 5, 6], [3, 3, 3]])
    with torch.no_grad():
        expected = model(frames[:, 0][stacks], proprio[:5], touch[:5])
        got = model(frames[:, 0], proprio[:5], touch[:5], stacks=stacks)
    torch.testing.assert_close(got, expected, rtol=1e-5, atol=1e-5)
    if fusion == "late":
        assert model.encode_frames(frames[:, 0]).shape[0] == 7
    else:
        with pytest.raises(ValueError, match="only with late fusion"):
            model.encode_frames(frames[:, 0])
