"""Policy classes beyond the paper's network (`dexvil.models`): each shares its observation encoder
(`dexvil.models.FrameStudent`) and plugs into the one training loop through its `training_loss` and into
acting through `actions`, which may return a chunk of future actions."""
