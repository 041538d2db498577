"""Action chunking with a transformer (ACT, Zhao et al., RSS 2023), without its CVAE.

The shared per-frame encoder gives one token per frame; proprioception and touch are a token each; a
transformer encoder reads them (with learned position embeddings) and a decoder turns `horizon` learned
queries into a chunk of actions, trained with an L1 loss in the env's action box (`BoxActions`). Acting ensembles the
chunks over time (`StudentPolicy`). ACT's CVAE models the several ways a human operator does a task; the
compact-state experts here are deterministic, so there is one way to model and the encoder is left out.
"""

from __future__ import annotations

import torch
from torch import nn

from dexvil.core.encoders import ENCODERS
from dexvil.networks.configs import ChunkingConfig
from dexvil.networks.models import ACTION_BOX, BoxActions, FrameStudent

_DROPOUT = 0.1  # ACT's transformer dropout


class ChunkingTransformer(BoxActions, FrameStudent):
    """Frame, proprio and touch tokens → transformer → `horizon` actions in the action box."""

    def __init__(self, config: ChunkingConfig) -> None:
        super().__init__(config, fused=False)
        dropout = nn.Dropout(config.dropout) if ENCODERS.get(config.encoder).dropout else nn.Identity()
        self.frame_tokens = nn.Sequential(dropout, nn.Linear(self.token_dim, config.dim_model))
        self.side_tokens = nn.ModuleList(nn.Linear(size, config.dim_model) for size in config.side_dims)
        tokens = self.tokens + len(config.side_dims)
        self.positions = nn.Parameter(torch.randn(tokens, config.dim_model) * 0.02)
        self.queries = nn.Parameter(torch.randn(config.horizon, config.dim_model) * 0.02)
        self.transformer = nn.Transformer(config.dim_model, config.n_heads, config.encoder_layers,
                                          config.decoder_layers, config.dim_feedforward, _DROPOUT, batch_first=True)
        self.head = nn.Linear(config.dim_model, config.action_dim)

    def forward(self, encoded: torch.Tensor, proprio: torch.Tensor | None = None,
                touch: torch.Tensor | None = None) -> torch.Tensor:
        """Chunks (B, horizon, A) of encoded stacks (B, T, D)."""
        sides = zip(self.side_tokens, self.side_inputs(proprio, touch), strict=True)
        tokens = [self.frame_tokens(encoded), *(project(value.to(encoded.dtype))[:, None] for project, value in sides)]
        source = torch.cat(tokens, dim=1) + self.positions
        queries = self.queries.expand(len(encoded), -1, -1)
        return self.head(self.transformer(source, queries))

    def training_loss(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        predicted = self(self.encode(batch["frames"], batch["stacks"]), batch["proprio"], batch.get("touch"))
        return (predicted.float() - self.normalise_action(self.action_chunks(batch))).abs().mean()

    def actions(self, encoded: torch.Tensor, proprio: torch.Tensor | None,
                touch: torch.Tensor | None) -> torch.Tensor:
        return self(encoded, proprio, touch).float().clamp(-ACTION_BOX, ACTION_BOX)
