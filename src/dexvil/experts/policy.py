"""`ExpertPolicy`: a compact-state Gaussian MLP expert, evaluated in numpy."""

from __future__ import annotations

import hashlib
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from safetensors.numpy import load_file, save_file

from dexvil.core.errors import ConfigError, DexvilError, MissingFileError
from dexvil.core.jsonio import read_json, write_json
from dexvil.experts.pickle_reader import WEIGHT_NAMES

_SCALE_EPS = 1e-8  # mjrl's FCNetwork divides by (in_scale + 1e-8)


class ChecksumError(DexvilError, ValueError):
    """A file's sha256 is not the one it must have."""


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: Path) -> str:
    return sha256_bytes(Path(path).read_bytes())


@dataclass(frozen=True)
class ExpertPolicy:
    """Deterministic action of an mjrl Gaussian MLP: its mean (tanh hidden layers).

    `act` takes the expert's compact state, or an observation dict holding it
    under "state"; a batch of states (N × D) gives a batch of actions.
    """

    weights: Mapping[str, np.ndarray]
    metadata: Mapping[str, Any] = field(default_factory=dict)

    @property
    def state_dim(self) -> int:
        return int(self.weights["W0"].shape[1])

    @property
    def action_dim(self) -> int:
        return int(self.weights["W2"].shape[0])

    @property
    def hidden_sizes(self) -> tuple[int, int]:
        return int(self.weights["W0"].shape[0]), int(self.weights["W1"].shape[0])

    def reset(self) -> None:
        """Experts have no memory; here for the Policy protocol."""

    def act(self, state: np.ndarray | Mapping[str, np.ndarray]) -> np.ndarray:
        if isinstance(state, Mapping):
            state = state["state"]
        w = self.weights
        x = np.asarray(state, np.float32)
        if x.shape[-1] != self.state_dim:
            raise ValueError(f"This expert reads {self.state_dim}-dim states, got shape {x.shape}.")
        if "in_shift" in w:
            x = (x - w["in_shift"]) / (w["in_scale"] + _SCALE_EPS)
        h = np.tanh(x @ w["W0"].T + w["b0"])
        h = np.tanh(h @ w["W1"].T + w["b1"])
        a = h @ w["W2"].T + w["b2"]
        if "out_shift" in w:
            a = a * w["out_scale"] + w["out_shift"]
        return a.astype(np.float32)

    def save(self, path: Path) -> None:
        """Write `path` (.safetensors) and beside it a .json of metadata and the weights' sha256.

        Each file is written to a temporary name and renamed, weights first: an
        interrupted save leaves a pair that `load` rejects, never a mixed one.
        """
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        weights_tmp = path.with_name(path.name + ".tmp")
        save_file({k: np.ascontiguousarray(v) for k, v in self.weights.items()}, str(weights_tmp))
        metadata = {**self.metadata, "weights_sha256": sha256_file(weights_tmp)}
        os.replace(weights_tmp, path)
        write_json(path.with_suffix(".json"), metadata, sort_keys=True)

    @classmethod
    def load(cls, path: Path) -> ExpertPolicy:
        """Read a policy written by `save`, checking the weights' sha256 (no pickle involved)."""
        path = Path(path)
        meta_path = path.with_suffix(".json")
        if not path.is_file() or not meta_path.is_file():
            raise MissingFileError(f"No dexvil expert at {path} (it needs {path.name} and {meta_path.name}).")
        metadata = read_json(meta_path, "fetch the expert again with `dexvil experts fetch --force`")
        actual = sha256_file(path)
        if actual != metadata.get("weights_sha256"):
            raise ChecksumError(
                f"{path} has sha256 {actual} but its metadata expects {metadata.get('weights_sha256')}: "
                "the converted expert was modified; delete it and fetch or import it again."
            )
        weights = load_file(str(path))
        missing = [name for name in WEIGHT_NAMES if name not in weights]
        if missing:
            raise ConfigError(f"{path} is not a dexvil expert: it lacks {', '.join(missing)}.")
        return cls(weights=weights, metadata=metadata)

    @classmethod
    def from_mjrl_weights(cls, weights: Mapping[str, np.ndarray | None], metadata: Mapping[str, Any]) -> ExpertPolicy:
        """From `read_mjrl_policy` output; normalisers that are None are left out."""
        kept = {k: v for k, v in weights.items() if v is not None}
        paired = {("in_shift", "in_scale"), ("out_shift", "out_scale")}
        for shift, scale in paired:
            if (shift in kept) != (scale in kept):
                raise ConfigError(f"The policy has {shift if shift in kept else scale} without its pair.")
        return cls(weights=kept, metadata=dict(metadata))
