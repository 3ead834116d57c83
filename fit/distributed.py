"""Data-parallel helpers over ``torch.distributed`` (gloo): one process per rank, agents split by rank.

Launched by ``torchrun --nproc_per_node=N ...`` (which sets ``RANK``, ``WORLD_SIZE``,
``MASTER_ADDR``, ``MASTER_PORT``); without those variables everything runs in one process and
the collectives are no-ops.

``NEUROANT_DIST_TIMEOUT_S`` (default 86400 s = one day): the process group's timeout, i.e. how
long a collective waits for the other ranks. It is that long because of :func:`shutdown`'s final
barrier, where the other ranks wait for rank 0's main-only work (outputs, evaluation), which can
outlast torch's 30 min default. A dead rank is still noticed at once (gloo sees its connections
close and torchrun stops the others); only a live but stuck rank now waits the full timeout.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from datetime import timedelta

import torch
import torch.distributed as dist


@dataclass(frozen=True)
class Group:
    """This process's place in the run: ``rank`` of ``world_size``."""

    rank: int = 0
    world_size: int = 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    def agent_slice(self, n_agents: int) -> tuple[int, int]:
        """The contiguous block ``[lo, hi)`` of global agent indices this rank simulates."""
        if n_agents < self.world_size:
            raise ValueError(f"--agents {n_agents} must be at least the number of processes ({self.world_size})")
        lo = self.rank * n_agents // self.world_size
        hi = (self.rank + 1) * n_agents // self.world_size
        return lo, hi

    def all_reduce_sum(self, x: torch.Tensor) -> torch.Tensor:
        """The sum over ranks of ``x`` (a new detached tensor; ``x`` itself unchanged)."""
        y = x.detach().clone()
        if self.world_size > 1:
            dist.all_reduce(y, op=dist.ReduceOp.SUM)
        return y

    def broadcast(self, x: torch.Tensor) -> torch.Tensor:
        """Rank 0's ``x`` on every rank (a new tensor)."""
        y = x.detach().clone()
        if self.world_size > 1:
            dist.broadcast(y, src=0)
        return y

    def barrier(self) -> None:
        if self.world_size > 1:
            dist.barrier()


def init_from_env() -> Group:
    """Join the process group ``torchrun`` describes in the environment (gloo), or a single process."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return Group()
    if not dist.is_initialized():
        # Import this before the group exists: its ten collectives default to ``group=group.WORLD``,
        # evaluated at import. Imported later (torch._dynamo imports it, and the first torch.optim
        # optimizer imports torch._dynamo) the defaults hold the live group, destroy_process_group()
        # cannot free it, and gloo's threads outlive it until the interpreter's own teardown, where
        # a rank aborted ("terminate called without an active exception").
        import torch.distributed.nn.functional  # noqa: F401

        dist.init_process_group(backend="gloo", timeout=dist_timeout())
    return Group(rank=dist.get_rank(), world_size=dist.get_world_size())


def dist_timeout() -> timedelta:
    """The process group's timeout: ``NEUROANT_DIST_TIMEOUT_S`` seconds (module docstring)."""
    return timedelta(seconds=float(os.environ.get("NEUROANT_DIST_TIMEOUT_S", "86400")))


def shutdown(group: Group, barrier: bool = True) -> None:
    """Leave the process group; with ``barrier`` (a run that succeeded) only once every rank is done.

    Without the barrier the other ranks tore their gloo connections down and exited while rank 0
    was still in the group (its main-only outputs and evaluation). After a failure there is no
    barrier: the other ranks may never come (and torchrun stops them anyway).
    """
    if group.world_size > 1 and dist.is_initialized():
        if barrier:
            dist.barrier()  # waits up to dist_timeout() for rank 0
        dist.destroy_process_group()
