"""The process group of data-parallel training: which process this is (`World`, from the
environment torchrun sets), its device, and the group's start and end (`process_group`).

``torchrun --nproc-per-node N`` (``python -m torch.distributed.run``) starts N processes and
gives each ``RANK`` (0 … WORLD_SIZE − 1 over all nodes), ``WORLD_SIZE``, ``LOCAL_RANK`` (0 …
N − 1 on its node) and the rendezvous (``MASTER_ADDR``, ``MASTER_PORT``). A process started
without it is a world of one that needs no group. The backend is NCCL where CUDA is
available (one GPU per local rank), gloo on CPUs.
"""

from __future__ import annotations

import datetime
import os
import sys
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import torch
import torch.distributed as dist

from hrca.errors import InvalidInputError

#: The variables torchrun sets for each process it starts.
LAUNCH_VARIABLES = ("RANK", "WORLD_SIZE", "LOCAL_RANK")


@dataclass(frozen=True)
class World:
    """This process among the processes of one training run.

    Attributes
    ----------
    rank : int
        0 … size − 1; rank 0 writes the checkpoints and logs.
    size : int
        Number of processes (all nodes).
    local_rank : int
        Index on this node: the GPU this process uses.
    launched : bool
        Started by torchrun (a process group is set up, even for a world of one).
    """

    rank: int = 0
    size: int = 1
    local_rank: int = 0
    launched: bool = False

    def __post_init__(self) -> None:
        if self.size < 1 or not 0 <= self.rank < self.size or self.local_rank < 0:
            raise InvalidInputError(
                f"need 0 ≤ rank < size and local_rank ≥ 0, got rank {self.rank}, size "
                f"{self.size}, local_rank {self.local_rank}"
            )

    @classmethod
    def from_environment(cls, environ: Mapping[str, str] | None = None) -> World:
        """The world torchrun describes in `environ` (default ``os.environ``), or a world of
        one where it sets none of RANK, WORLD_SIZE, LOCAL_RANK.

        Raises
        ------
        InvalidInputError
            If only some of them are set, or one is not an integer.
        """
        environ = os.environ if environ is None else environ
        present = [name for name in LAUNCH_VARIABLES if name in environ]
        if not present:
            return cls()
        if len(present) < len(LAUNCH_VARIABLES):
            raise InvalidInputError(
                f"torchrun sets all of {list(LAUNCH_VARIABLES)}; the environment has only {present}"
            )
        try:
            rank, size, local = (int(environ[name]) for name in LAUNCH_VARIABLES)
        except ValueError:
            values = {name: environ[name] for name in LAUNCH_VARIABLES}
            raise InvalidInputError(f"{values} are not integers") from None
        return cls(rank, size, local, launched=True)

    @property
    def main(self) -> bool:
        """Whether this is rank 0."""
        return self.rank == 0

    def device(self) -> torch.device:
        """This process's device: GPU `local_rank` where launched and CUDA is available,
        else the CPU (a process started without torchrun trains on the CPU)."""
        if self.launched and torch.cuda.is_available():
            return torch.device("cuda", self.local_rank)
        return torch.device("cpu")

    def backend(self) -> str:
        """ "nccl" for GPUs, "gloo" for CPUs."""
        return "nccl" if self.device().type == "cuda" else "gloo"


def torchrun_command(processes: int, module: str, arguments: Sequence[str]) -> list[str]:
    """The command that runs ``python -m module arguments`` as `processes` processes on this
    machine: ``torchrun --standalone`` (``python -m torch.distributed.run``, a rendezvous of
    its own on a free local port) with this interpreter."""
    return [
        *(sys.executable, "-m", "torch.distributed.run", "--standalone"),
        *(f"--nproc-per-node={processes}", "-m", module, *arguments),
    ]


@contextmanager
def process_group(world: World, timeout_s: float = 1800.0) -> Iterator[None]:
    """Join the process group of `world` for the duration of the block (nothing for a world
    not launched by torchrun). On leaving the block normally every rank waits for the others
    (a barrier) before the group is destroyed; on an error it is destroyed at once (torchrun
    then stops the other ranks).

    Parameters
    ----------
    world : World
        This process (`World.from_environment`).
    timeout_s : float
        How long [s] a collective operation waits for the other ranks.
    """
    if not world.launched:
        yield
        return
    device = world.device()
    if device.type == "cuda":
        torch.cuda.set_device(device)
    dist.init_process_group(
        world.backend(),
        timeout=datetime.timedelta(seconds=timeout_s),
        device_id=device if device.type == "cuda" else None,
    )
    try:
        yield
        dist.barrier()
    finally:
        dist.destroy_process_group()


def active() -> bool:
    """Whether this process is in an initialised process group."""
    return dist.is_available() and dist.is_initialized()


def mean_over_ranks(values: dict[str, float], device: torch.device) -> dict[str, float]:
    """The mean of each value over all ranks (the values themselves outside a group); every
    rank must call it with the same keys in the same order."""
    if not active() or not values:
        return values
    tensor = torch.tensor(list(values.values()), dtype=torch.float64, device=device)
    dist.all_reduce(tensor)
    tensor /= dist.get_world_size()
    return dict(zip(values, tensor.tolist(), strict=True))


def any_rank(flag: bool, device: torch.device) -> bool:
    """Whether `flag` is true on any rank (`flag` itself outside a group): a decision every
    rank takes together, such as stopping at a time limit."""
    if not active():
        return flag
    tensor = torch.tensor([1 if flag else 0], dtype=torch.int32, device=device)
    dist.all_reduce(tensor, op=dist.ReduceOp.MAX)
    return bool(tensor.item())
