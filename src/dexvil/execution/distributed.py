"""Multi-process data-parallel training with torch DDP: joining a process group and launching one.

`dexvil train` joins a group when it runs under `torchrun` (WORLD_SIZE > 1 in
the environment) or when `dexvil train --ddp G` launched it: G processes on
this machine, NCCL on GPUs (one per process) and gloo on CPUs. Rank 0 writes
checkpoints, metrics and evaluations; the others only train. `--ddp` ranks meet
through a file (no port to pick, so none to lose to another process in between).
"""

from __future__ import annotations

import os
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NoReturn

import torch
import torch.distributed as dist

from dexvil.core.errors import DexvilError

_RENDEZVOUS = "DEXVIL_DDP_RENDEZVOUS"
"""The init_method `launch` gives its ranks (torchrun's ranks use env://: MASTER_ADDR and MASTER_PORT)."""


@dataclass(frozen=True)
class Group:
    """This process's place in the training group (rank 0 of 1 when not distributed)."""

    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    def mean(self, value: float) -> float:
        """The mean of `value` over all ranks."""
        if self.world == 1:
            return value
        total = torch.tensor([value], dtype=torch.float64)
        dist.all_reduce(total)
        return float(total.item()) / self.world

    def barrier(self) -> None:
        if self.world > 1:
            dist.barrier()


def join_group(device: torch.device) -> Group:
    """The current group, joining it first when the environment describes one (torchrun's variables)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world == 1:
        return Group()
    if not dist.is_initialized():
        dist.init_process_group(backend="nccl" if device.type == "cuda" else "gloo",
                                init_method=os.environ.get(_RENDEZVOUS, "env://"), world_size=world,
                                rank=int(os.environ["RANK"]))
    return Group(rank=dist.get_rank(), world=dist.get_world_size(), local_rank=int(os.environ.get("LOCAL_RANK", "0")))


def launch(entry: Callable[[Sequence[str]], int], argv: Sequence[str], processes: int) -> int:
    """Run `entry(argv)` in `processes` local processes forming one group (as torchrun would).

    Returns 0 once every rank has finished; a rank that raises or exits with an error status raises DexvilError.
    """
    import torch.multiprocessing as mp

    with tempfile.TemporaryDirectory(prefix="dexvil-ddp-") as folder:
        rendezvous = f"file://{Path(folder) / 'rendezvous'}"
        context = mp.start_processes(_run_rank, args=(entry, list(argv), processes, rendezvous), nprocs=processes,
                                     join=False, start_method="spawn")
        try:
            while not context.join():
                pass
        except (mp.ProcessRaisedException, mp.ProcessExitedException) as error:  # a rank raised, or exited with an error
            raise DexvilError(f"A DDP training process failed: {str(error).strip().splitlines()[-1]}") from None
    return 0


def _run_rank(rank: int, entry: Callable[[Sequence[str]], int], argv: list[str], world: int, rendezvous: str) -> None:
    os.environ.update({_RENDEZVOUS: rendezvous, "WORLD_SIZE": str(world), "RANK": str(rank), "LOCAL_RANK": str(rank)})
    leave_group(entry(argv))


def leave_group(status: int) -> NoReturn:
    """End this process, a rank of a training group (torchrun's or `launch`'s), with `status`: at once where it
    failed (the launcher stops the others), else once every rank's work is written.

    It leaves without tearing gloo down: its C++ threads aborted a rank on CI (SIGABRT, "terminate called without an
    active exception") both when it left alone and after a barrier, in destroy_process_group or the interpreter's
    teardown. The process ends here, so there is nothing left for that teardown to free.
    """
    if status == 0 and dist.is_initialized():
        dist.barrier()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)
