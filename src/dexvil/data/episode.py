"""`Episode`: one recorded rollout as arrays (numpy only: reading datasets loads no simulator)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Episode:
    """Arrays of one episode; row t is what was observed before action t."""

    seed: int
    actions: np.ndarray
    """(T, A) float32: the expert's label at every visited state."""
    executed_actions: np.ndarray
    """(T, A) float32: what was executed (label + noise, or another policy's action)."""
    states: np.ndarray
    """(T, S) float64: full sim states (`VisualHandEnv.get_sim_state`), for re-rendering."""
    images: dict[str, np.ndarray]
    """camera → (T, H, W, 3) uint8."""
    proprio: np.ndarray
    touch: np.ndarray
    """(T, 21) float32 raw touch values (binary = raw > 0)."""
    expert_state: np.ndarray
    rewards: np.ndarray
    dones: np.ndarray
    success: np.ndarray
    """(T,) bool: goal achieved after action t."""
    episode_success: bool
    goal_achieved_steps: int
    attrs: dict = field(default_factory=dict)

    @property
    def num_samples(self) -> int:
        return len(self.actions)

    @property
    def nbytes(self) -> int:
        """Uncompressed size of all arrays: an upper bound of its size on disk."""
        arrays = [self.actions, self.executed_actions, self.states, self.proprio, self.touch, self.expert_state,
                  self.rewards, self.dones, self.success, *self.images.values()]
        return sum(array.nbytes for array in arrays)
