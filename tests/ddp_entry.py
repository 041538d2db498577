"""A BC training entry for DDP tests: the paper's network without batch-norm and dropout.

Without them a training step does not depend on how a global batch is split
across processes, so G processes must follow one process's run exactly.
Module-level, so that spawned ranks can import it.
"""

from collections.abc import Sequence
from pathlib import Path

from dexvil.algos.bc import PolicyOptions, TrainConfig, train_bc

SPLIT_FREE = PolicyOptions(batch_norm=False, dropout=0.0)


def train(argv: Sequence[str]) -> int:
    """argv: DATASET OUT EPOCHS [resume]."""
    dataset, out, epochs, *resume = argv
    train_bc(dataset=Path(dataset), out=Path(out), options=SPLIT_FREE,
             config=TrainConfig(epochs=int(epochs), batch_size=64, lr=1e-3, seed=3), resume=bool(resume),
             progress=False)
    return 0
