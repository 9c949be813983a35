"""Keeps a learning phase that went non-finite from reaching the weights or a checkpoint.

Before each learning phase the guard copies every tensor the phase changes (parameters, buffers,
the optimiser's state, the adaptive learning rate) into buffers of its own, in place; after it,
one check on the device says whether the logged losses and all parameters are finite. If not,
the copies are written back in place (so captured CUDA graphs keep their addresses), the update
counts as skipped, and after ``limit`` skipped updates in a row the run stops with
:class:`NonFiniteTraining`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import torch
from torch import Tensor

__all__ = ["NonFiniteGuard", "NonFiniteTraining", "non_finite_entries"]


class NonFiniteTraining(RuntimeError):
    """Training produced non-finite values that cannot be skipped (one line, what to check)."""


def _learning_tensors(alg) -> list[Tensor]:
    tensors = list(alg.policy.parameters()) + list(alg.policy.buffers())  # the objects: ids stay the same
    for state in alg.optimizer.state.values():
        tensors += [v for v in state.values() if isinstance(v, Tensor)]
    lr = getattr(alg, "_lr", None)
    if isinstance(lr, Tensor):
        tensors.append(lr)
    return tensors


def non_finite_entries(tree, prefix: str = "") -> list[str]:
    """Dotted names of the floating-point tensors in a nested dict/list that hold NaN or inf."""
    found = []
    if isinstance(tree, Tensor):
        if tree.is_floating_point() and not bool(torch.isfinite(tree).all()):
            found.append(prefix or "<tensor>")
    elif isinstance(tree, Mapping):
        for key, value in tree.items():
            found += non_finite_entries(value, f"{prefix}.{key}" if prefix else str(key))
    elif isinstance(tree, (list, tuple)):
        for i, value in enumerate(tree):
            found += non_finite_entries(value, f"{prefix}.{i}" if prefix else str(i))
    elif isinstance(tree, float) and not math.isfinite(tree):
        found.append(prefix or "<float>")
    return found


class NonFiniteGuard:
    """Skips learning phases whose losses or parameters are not finite; see the module docstring."""

    def __init__(self, alg, limit: int = 3) -> None:
        self.alg = alg
        self.limit = int(limit)
        self.skipped = 0  # updates skipped in the whole run
        self.in_a_row = 0
        self._sources: list[Tensor] = []
        self._copies: list[Tensor] = []

    def snapshot(self) -> None:
        """Copy the learning state (buffers are made once, and again only when it gains tensors)."""
        tensors = _learning_tensors(self.alg)
        if [id(t) for t in tensors] != [id(t) for t in self._sources]:
            self._sources = tensors
            self._copies = [t.detach().clone() for t in tensors]
        else:
            with torch.no_grad():
                for copy, source in zip(self._copies, self._sources):
                    copy.copy_(source)

    def finite(self, losses: Mapping[str, float]) -> bool:
        """True when every logged loss and every parameter is finite. With several processes
        only the parameters decide (they are the same on every rank; the logged losses are each
        rank's own), so that all ranks keep or roll back together."""
        local = getattr(self.alg, "distributed", None) is None
        if local and not all(math.isfinite(v) for v in losses.values() if isinstance(v, float)):
            return False
        params = [p for p in self.alg.policy.parameters()]
        return bool(torch.stack([torch.isfinite(p).all() for p in params]).all()) if params else True

    def restore(self) -> None:
        """Write the snapshot back in place; optimiser state made during the phase starts from zero."""
        known = {id(t) for t in self._sources}
        with torch.no_grad():
            for copy, source in zip(self._copies, self._sources):
                source.copy_(copy)
            for tensor in _learning_tensors(self.alg):
                if id(tensor) not in known:
                    tensor.zero_()  # Adam's moments and step count of a first update: their fresh values

    def check(self, losses: dict[str, float]) -> bool:
        """After a learning phase: True if it is kept; False if it was rolled back (counted).

        Raises :class:`NonFiniteTraining` after ``limit`` rolled-back phases in a row.
        """
        if self.finite(losses):
            self.in_a_row = 0
            return True
        self.restore()
        self.skipped += 1
        self.in_a_row += 1
        if self.in_a_row >= self.limit:
            shown = ", ".join(f"{k} {v:.3g}" for k, v in losses.items() if isinstance(v, float))
            raise NonFiniteTraining(
                f"{self.in_a_row} learning phases in a row gave non-finite losses or weights and were rolled back "
                f"(last: {shown}); the weights stay as they were. Check the reward weights and scales "
                "(env.rewards.*), the PPO settings and the observation clip; the last checkpoint is intact")
        return False
