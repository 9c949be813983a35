"""Data-parallel training across the GPUs (or CPU processes) of one host with torch.distributed.

One process per GPU, started by ``torchrun --nproc_per_node N train_slr.py ...``: each rank owns a
Newton model with its own envs (seeded ``seed + rank``), gradients and the KL of the adaptive
learning rate are averaged over ranks, and only rank 0 logs and writes checkpoints. NCCL on GPUs,
gloo on CPUs.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass

import torch
import torch.distributed as dist


@dataclass
class Distributed:
    """The process group of this run: ``rank`` of ``world_size``, ``local_rank`` on this host."""

    rank: int
    world_size: int
    local_rank: int

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    def mean_(self, tensor: torch.Tensor) -> torch.Tensor:
        """In-place mean of ``tensor`` over ranks."""
        dist.all_reduce(tensor, op=dist.ReduceOp.SUM)
        tensor /= self.world_size
        return tensor

    def average_gradients(self, parameters) -> None:
        """Average ``.grad`` of ``parameters`` over ranks with one flat all-reduce."""
        grads = [p.grad for p in parameters if p.grad is not None]
        if not grads:
            return
        flat = torch.cat([g.reshape(-1) for g in grads])
        self.mean_(flat)
        offset = 0
        for g in grads:
            g.copy_(flat[offset : offset + g.numel()].view_as(g))
            offset += g.numel()

    def broadcast_module(self, module: torch.nn.Module) -> None:
        """Give every rank rank 0's parameters and buffers."""
        for tensor in module.state_dict().values():
            dist.broadcast(tensor, src=0)

    def from_main(self, value):
        """Rank 0's ``value`` (a small picklable object, e.g. why the run cannot start) on every rank."""
        box = [value]
        dist.broadcast_object_list(box, src=0)
        return box[0]

    def close(self, synchronize: bool = True) -> None:
        """Leave the process group. ``synchronize`` waits for every rank first: a rank tearing
        down its transport while a peer still uses it can abort the peer (seen with gloo). Pass
        False after an error, when other ranks may never arrive."""
        if dist.is_initialized():
            if synchronize:
                dist.barrier()
            dist.destroy_process_group()

    def exit(self, code: int = 0):
        """End this rank after every rank has arrived, without tearing the process group down.

        With gloo a rank sometimes aborted after training had finished, while the process
        group and interpreter were torn down ("terminate called without an active exception",
        SIGABRT; twice in about 25 two-rank CPU runs), so torchrun reported a failed job.
        Here the ranks meet at a barrier, flush their output and leave with ``os._exit``; the
        operating system closes the sockets. Write and close files before calling this.
        """
        if dist.is_initialized():
            dist.barrier()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


def from_environment(device: str) -> tuple[Distributed | None, str]:
    """Join the process group that ``torchrun`` describes in the environment, if any.

    Returns (None, device) for a single process; otherwise the group and this rank's device:
    ``cuda:LOCAL_RANK`` when ``device`` is CUDA, else ``cpu``.
    """
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    if world_size <= 1:
        return None, device
    rank = int(os.environ["RANK"])
    local_rank = int(os.environ.get("LOCAL_RANK", rank))
    cuda = device.startswith("cuda")
    if cuda:
        # NVLink multicast (NVLS) is kept off: it is not needed for gradient all-reduces here.
        os.environ.setdefault("NCCL_NVLS_ENABLE", "0")
        device = f"cuda:{local_rank}"
        torch.cuda.set_device(local_rank)
    dist.init_process_group(backend="nccl" if cuda else "gloo", rank=rank, world_size=world_size)
    return Distributed(rank=rank, world_size=world_size, local_rank=local_rank), device
