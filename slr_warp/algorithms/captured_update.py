"""PPO's learning phase with each minibatch step replayed as one CUDA graph.

A minibatch step (gather by index, PPO and extension losses, backward, clipping, fused Adam,
log sums) is about two thousand small kernel launches; for networks this small the GPU then
waits on the CPU that queues them. Replayed as a graph, the step is queued at once.

Everything the step touches stays at a fixed address for the whole run: the rollout storage's
buffers, the parameters and their gradients, Adam's state, the adaptive learning-rate tensor,
and the static tensors written before each replay here (the minibatch's sample indices and the
rollout's advantage statistics). One capture therefore serves every later update. Fresh
negatives for the triplet loss come from the CUDA generator, whose offset advances per replay.

On CPU, with ``enabled=False`` or with a data-parallel PPO (whose all-reduce would have to be
captured too), the same static-buffer path runs eagerly: the same arithmetic as
:meth:`PPO.update`, which the CPU tests compare against.
"""

from __future__ import annotations

import torch
from torch import Tensor

from slr_warp.algorithms.ppo import PPO
from slr_warp.algorithms.storage import RolloutStorage
from slr_warp.cuda_graph import capture


class CapturedUpdate:
    """``update()`` with the contract of :meth:`PPO.update` for one fixed storage.

    Args:
        ppo: the algorithm; its optimiser is switched to ``capturable`` when graphs are used.
        storage: the rollout storage every update reads.
        enabled: use a CUDA graph where possible (CUDA, single process).
        warm_up: minibatch steps run eagerly before the capture (lazy optimiser state and
            cuBLAS workspaces must exist first); at least 1.
    """

    def __init__(self, ppo: PPO, storage: RolloutStorage, enabled: bool = True, warm_up: int = 3) -> None:
        self.ppo, self.storage = ppo, storage
        device = storage.device
        self.index = torch.zeros(storage.minibatch_size(ppo.cfg.num_mini_batches), dtype=torch.long, device=device)
        self.adv_mean = torch.zeros((), device=device)
        self.adv_std = torch.ones((), device=device)
        self.sums: dict[str, Tensor] | None = None
        self.use_graph = bool(enabled) and device.type == "cuda" and ppo.distributed is None
        self.warm_up = max(int(warm_up), 1)
        self.graph: torch.cuda.CUDAGraph | None = None
        self._steps = 0
        if self.use_graph:
            for group in ppo.optimizer.param_groups:
                group["capturable"] = True  # Adam's step counters and lr stay on the device

    @property
    def captured(self) -> bool:
        return self.graph is not None

    def _step(self) -> None:
        """The captured body: one minibatch step from the static indices, its logs added to the sums."""
        batch_stats = self.ppo.cfg.advantage_normalization == "batch"
        logs = self.ppo.minibatch_step(
            self.storage.gather(self.index),
            self.adv_mean if batch_stats else None,
            self.adv_std if batch_stats else None,
        )
        if self.sums is None:  # created by the first (eager) step, so never inside the capture
            self.sums = {key: torch.zeros((), device=self.index.device) for key in logs}
        for key, value in logs.items():
            self.sums[key].add_(value)

    def _capture(self) -> None:
        self.ppo.optimizer.zero_grad(set_to_none=True)  # backward allocates the gradients in the graph's pool
        self.graph, _ = capture(self._step, self.index.device, "the PPO minibatch step", "runner.capture_update")

    def update(self, generator: torch.Generator | None = None) -> dict[str, float]:
        """All ``num_learning_epochs x num_mini_batches`` steps on the full storage, then clear it."""
        ppo, storage, cfg = self.ppo, self.storage, self.ppo.cfg
        mean, std = ppo.advantage_statistics(storage)
        if mean is not None:
            self.adv_mean.copy_(mean)
            self.adv_std.copy_(std)
        if self.sums is not None:
            for total in self.sums.values():
                total.zero_()
        count = 0
        for index in storage.minibatch_indices(cfg.num_mini_batches, cfg.num_learning_epochs, generator):
            self.index.copy_(index)
            if self.graph is None and self.use_graph and self._steps >= self.warm_up:
                self._capture()  # records the step without running it: the replay below runs it
            if self.graph is not None:
                self.graph.replay()
            else:
                self._step()
            self._steps += 1
            count += 1
        storage.clear()
        means = {key: float(total) / count for key, total in self.sums.items()}
        means["lr"] = ppo.learning_rate
        return means
