"""Proximal policy optimisation with plug-in loss extensions.

The update follows rsl_rl: clipped surrogate, clipped value loss, entropy bonus, an
adaptive learning rate driven by the KL divergence between the rollout policy and the
current one, gradient-norm clipping and a single Adam over every parameter.

Methods that add a representation loss (SLR's triplet loss, an explicit estimator, ...)
plug in as *extensions* instead of subclassing PPO. An extension is any object with

* ``loss(batch: Batch, policy: nn.Module) -> tuple[Tensor, dict[str, Tensor | float]]``:
  a scalar already multiplied by its own coefficient, added to the PPO loss, and scalars
  to log (logged as ``"<extension name>/<key>"``, averaged over the minibatches);
* ``state_dict() -> dict`` and ``load_state_dict(state: dict) -> None``;
* optionally ``parameters() -> Iterable[nn.Parameter]`` for networks the extension owns
  (they join the one optimiser; parameters already in the policy are not added twice);
* optionally ``param_group() -> dict | None`` with ``"params"``, ``"lr"`` and
  ``"max_grad_norm"``: those parameters (even if they live in the policy) get an Adam group
  of their own with a fixed learning rate and their own gradient clipping, like a separate
  estimator optimiser. Only the first group (the policy's) follows the adaptive schedule.

Rollout extras (``Batch.extras``: privileged e_t, base velocity, ...) reach the policy's
``evaluate`` as its ``privileged`` argument; what a policy does with them is its own business.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from typing import Any, Protocol, runtime_checkable

import torch
from torch import Tensor, nn

from slr_warp.algorithms.config import PPOConfig
from slr_warp.algorithms.storage import Batch, RolloutStorage


@runtime_checkable
class Extension(Protocol):
    """A loss term that plugs into :class:`PPO` (see the module docstring)."""

    def loss(self, batch: Batch, policy: nn.Module) -> tuple[Tensor, dict[str, Any]]: ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...


def gaussian_kl(old_mean: Tensor, old_std: Tensor, mean: Tensor, std: Tensor) -> Tensor:
    """KL(old || new) of diagonal Gaussians, summed over the action dims: (B, A) -> (B,)."""
    return torch.sum(
        torch.log(std / old_std)
        + (old_std.square() + (old_mean - mean).square()) / (2.0 * std.square())
        - 0.5,
        dim=-1,
    )


@torch.no_grad()
def adaptive_learning_rate_(
    learning_rate: Tensor,
    kl: Tensor,
    desired_kl: float,
    factor: float = 1.5,
    lr_min: float = 1e-5,
    lr_max: float = 1e-2,
) -> Tensor:
    """rsl_rl's KL rule on a 0-d tensor, in place and without leaving the device: divide by
    ``factor`` if kl > 2 * desired, multiply if 0 < kl < desired / 2, keep otherwise (``kl == 0``,
    the first minibatch, keeps it); clamp to [lr_min, lr_max].

    Reading the KL on the host every minibatch would stall the GPU until the CPU had queued the
    next step; the optimiser reads the rate from this tensor instead.
    """
    scale = torch.where(
        kl > 2.0 * desired_kl,
        1.0 / factor,
        torch.where((kl > 0.0) & (kl < desired_kl / 2.0), factor, 1.0),
    )
    return learning_rate.mul_(scale.to(learning_rate.dtype)).clamp_(lr_min, lr_max)


def _normalize(values: Tensor, mean: Tensor, std: Tensor) -> Tensor:
    return (values - mean) / (std + 1e-8)


class PPO:
    """PPO over a policy with the ``act/evaluate/value`` interface of ``networks.py``.

    Args:
        policy: :class:`~slr_warp.algorithms.networks.ActorCritic` or
            :class:`~slr_warp.algorithms.methods.policy.LatentActorCritic` (or alike).
        cfg: hyper-parameters; paper defaults when ``None``.
        extensions: name -> extension whose loss is added to the PPO loss.
    """

    def __init__(
        self,
        policy: nn.Module,
        cfg: PPOConfig | None = None,
        extensions: Mapping[str, Extension] | None = None,
    ) -> None:
        self.policy = policy
        self.cfg = cfg or PPOConfig()
        self.extensions: dict[str, Extension] = dict(extensions or {})
        # The adaptive learning rate lives on the parameters' device (0-d, float32) and is the
        # ``lr`` of every adaptive Adam group, so that the KL rule never syncs with the host.
        params = self._parameters()
        self._lr = torch.tensor(self.cfg.learning_rate, dtype=torch.float32, device=params[0].device if params else None)
        # Set by a data-parallel runner: averages gradients and the KL over processes.
        self.distributed = None
        # On CUDA one fused kernel updates every parameter instead of several per tensor (the
        # minibatch step is launch-bound at these network sizes; BENCHMARKS.md).
        on_cuda = all(p.is_cuda for p in params)
        self.optimizer = torch.optim.Adam(
            self._parameter_groups(), lr=self.cfg.learning_rate, eps=self.cfg.adam_eps, fused=True if on_cuda else None
        )
        self._bind_learning_rate()

    def _parameters(self) -> list[nn.Parameter]:
        params = list(self.policy.parameters())
        seen = {id(p) for p in params}
        for ext in self.extensions.values():
            owned: Iterable[nn.Parameter] = ext.parameters() if hasattr(ext, "parameters") else ()
            for p in owned:
                if id(p) not in seen:
                    params.append(p)
                    seen.add(id(p))
        return params

    def _parameter_groups(self) -> list[dict[str, Any]]:
        """PPO's group first (adaptive lr, ``cfg.max_grad_norm``), then the extensions' own."""
        own: list[dict[str, Any]] = []
        claimed: set[int] = set()
        for ext in self.extensions.values():
            group = ext.param_group() if hasattr(ext, "param_group") else None
            if not group:
                continue
            params = [p for p in group["params"] if id(p) not in claimed]
            claimed.update(id(p) for p in params)
            own.append({
                "params": params,
                "lr": float(group["lr"]),
                "max_grad_norm": float(group.get("max_grad_norm", self.cfg.max_grad_norm)),
                "adaptive": False,
            })
        main = [p for p in self._parameters() if id(p) not in claimed]
        shared = {"max_grad_norm": self.cfg.max_grad_norm, "adaptive": True}
        return [{"params": main, **shared}, *own]

    @property
    def learning_rate(self) -> float:
        """The adaptive learning rate (reading it waits for the GPU)."""
        return float(self._lr)

    @learning_rate.setter
    def learning_rate(self, value: float) -> None:
        self._set_learning_rate(value)

    def _set_learning_rate(self, learning_rate: float) -> None:
        self._lr.fill_(float(learning_rate))
        self._bind_learning_rate()

    def _bind_learning_rate(self) -> None:
        for group in self.optimizer.param_groups:
            if group.get("adaptive", True):
                group["lr"] = self._lr

    @torch.no_grad()
    def compute_returns(
        self,
        storage: RolloutStorage,
        obs: Tensor,
        history: Tensor | None,
        privileged: Mapping[str, Tensor] | None = None,
    ) -> None:
        """Bootstrap with V(o_T, o^H_T[, e_T]) of the state after the last step and run GAE."""
        last_values = self.policy.value(obs, history, privileged)
        storage.compute_returns(last_values, self.cfg.gamma, self.cfg.lam)

    def _ppo_loss(self, batch: Batch) -> tuple[Tensor, dict[str, Tensor]]:
        cfg = self.cfg
        ev = self.policy.evaluate(batch.obs, batch.history, batch.actions, batch.extras)
        with torch.no_grad():
            kl = gaussian_kl(batch.old_mean, batch.old_std, ev.mean, ev.std).mean()
            if self.distributed is not None:
                self.distributed.mean_(kl)  # every rank adapts its lr identically
        if cfg.schedule == "adaptive":
            adaptive_learning_rate_(self._lr, kl, cfg.desired_kl, cfg.lr_factor, cfg.lr_min, cfg.lr_max)
        ratio = torch.exp(ev.log_prob - batch.old_log_prob)
        advantages = batch.advantages
        surrogate = torch.max(
            -advantages * ratio,
            -advantages * torch.clamp(ratio, 1.0 - cfg.clip_param, 1.0 + cfg.clip_param),
        ).mean()
        value_loss = self._value_loss(ev.value, batch)
        entropy = ev.entropy.mean()
        loss = surrogate + cfg.value_loss_coef * value_loss - cfg.entropy_coef * entropy
        with torch.no_grad():
            clip_fraction = ((ratio - 1.0).abs() > cfg.clip_param).float().mean()
        logs = {
            "surrogate": surrogate.detach(),
            "value": value_loss.detach(),
            "entropy": entropy.detach(),
            "kl": kl,
            "clip_fraction": clip_fraction,
        }
        return loss, logs

    def _value_loss(self, value: Tensor, batch: Batch) -> Tensor:
        """Mean squared error of V against the returns, clipped around the rollout's values."""
        cfg = self.cfg
        value_error = (value - batch.returns).square()
        if not cfg.use_clipped_value_loss:
            return value_error.mean()
        clipped = batch.old_values + (value - batch.old_values).clamp(-cfg.clip_param, cfg.clip_param)
        return torch.max(value_error, (clipped - batch.returns).square()).mean()

    def critic_step(self, batch: Batch) -> dict[str, Tensor]:
        """One gradient step of the value loss alone, on the critic's own layers: a critic warm-up
        (a fresh critic beside a trained actor). The actor, its std, the encoder and every other
        network keep their weights (their gradients are dropped, so Adam leaves them and their
        moments untouched) and the learning rate is not adapted (the policy does not move)."""
        cfg = self.cfg
        value_loss = self._value_loss(self.policy.value(batch.obs, batch.history, batch.extras), batch)
        self.optimizer.zero_grad(set_to_none=True)
        (cfg.value_loss_coef * value_loss).backward()
        critic = {id(p) for p in self.policy.critic.parameters()}
        for group in self.optimizer.param_groups:
            for p in group["params"]:
                if id(p) not in critic:
                    p.grad = None
        if self.distributed is not None:
            self.distributed.average_gradients(list(self.policy.critic.parameters()))
        for group in self.optimizer.param_groups:
            params = [p for p in group["params"] if p.grad is not None]
            if params:
                nn.utils.clip_grad_norm_(params, group.get("max_grad_norm", cfg.max_grad_norm))
        self.optimizer.step()
        return {"value": value_loss.detach()}

    def advantage_statistics(self, storage: RolloutStorage) -> tuple[Tensor | None, Tensor | None]:
        """Mean and std of the whole rollout's advantages (0-d) for batch normalisation, else None."""
        if self.cfg.advantage_normalization == "batch":
            return storage.advantages.mean(), storage.advantages.std()
        return None, None

    def minibatch_step(self, batch: Batch, adv_mean: Tensor | None, adv_std: Tensor | None) -> dict[str, Tensor]:
        """One gradient step on ``batch``: losses, backward, clipping per group, Adam.

        Returns the detached scalars to log (0-d tensors, still on the device). Nothing here
        waits for the GPU, so the step can be replayed as a CUDA graph.
        """
        cfg = self.cfg
        if cfg.advantage_normalization == "batch":
            batch = dataclasses.replace(batch, advantages=_normalize(batch.advantages, adv_mean, adv_std))
        elif cfg.advantage_normalization == "minibatch":
            adv = batch.advantages
            batch = dataclasses.replace(batch, advantages=_normalize(adv, adv.mean(), adv.std()))
        loss, logs = self._ppo_loss(batch)
        for name, ext in self.extensions.items():
            ext_loss, ext_logs = ext.loss(batch, self.policy)
            loss = loss + ext_loss
            logs.update({f"{name}/{key}": value for key, value in ext_logs.items()})
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.distributed is not None:
            self.distributed.average_gradients(
                [p for group in self.optimizer.param_groups for p in group["params"]]
            )
        for group in self.optimizer.param_groups:
            nn.utils.clip_grad_norm_(group["params"], group.get("max_grad_norm", cfg.max_grad_norm))
        self.optimizer.step()
        return {key: value.detach() if isinstance(value, Tensor) else value for key, value in logs.items()}

    def update(
        self, storage: RolloutStorage, generator: torch.Generator | None = None, critic_only: bool = False
    ) -> dict[str, float]:
        """Run ``num_learning_epochs x num_mini_batches`` gradient steps on a full rollout
        whose returns are computed, then clear the storage (``critic_only``: steps of
        :meth:`critic_step`).

        Returns the mean over minibatches of ``surrogate``, ``value``, ``entropy``, ``kl``,
        ``clip_fraction`` and every extension's ``"<name>/<key>"`` (``value`` alone with
        ``critic_only``), plus the final ``lr``.
        """
        adv_mean, adv_std = self.advantage_statistics(storage)
        sums: dict[str, Tensor | float] = {}
        count = 0
        for index in storage.minibatch_indices(self.cfg.num_mini_batches, self.cfg.num_learning_epochs, generator):
            batch = storage.gather(index)
            logs = self.critic_step(batch) if critic_only else self.minibatch_step(batch, adv_mean, adv_std)
            for key, value in logs.items():
                sums[key] = sums.get(key, 0.0) + value
            count += 1
        storage.clear()
        means = {key: float(value) / count for key, value in sums.items()}
        means["lr"] = self.learning_rate
        return means

    def _optimized_names(self) -> list[list[str]]:
        """The names of each optimiser group's parameters, in the order its state numbers them
        (policy parameters by name, others as ``extension.<k>``)."""
        names = {id(p): n for n, p in self.policy.named_parameters()}
        counter = iter(range(1 << 30))
        return [[names.get(id(p)) or f"extension.{next(counter)}" for p in group["params"]]
                for group in self.optimizer.param_groups]

    def state_dict(self) -> dict[str, Any]:
        """Model, optimiser (with its parameters' names), learning rate and each extension's state."""
        return {
            "model": self.policy.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "optimizer_parameters": self._optimized_names(),
            "learning_rate": self.learning_rate,
            "extensions": {name: ext.state_dict() for name, ext in self.extensions.items()},
        }

    def load_state_dict(self, state: Mapping[str, Any], load_optimizer: bool = True) -> None:
        """Inverse of :meth:`state_dict`; ``load_optimizer=False`` restores the model only. A
        model saved under older parameter names (the policy's ``legacy_names``) is renamed, and
        an optimiser state whose parameters came in another order follows them to their places."""
        renamed = self.policy.legacy_names(state["model"]) if hasattr(self.policy, "legacy_names") else {}
        model = {renamed.get(k, k): v for k, v in state["model"].items()}
        self.policy.load_state_dict(model)
        for name, ext in self.extensions.items():
            if name in state.get("extensions", {}):
                ext.load_state_dict(state["extensions"][name])
        if load_optimizer:
            current = self._optimized_names()
            # written before the names were saved: each group's policy parameters in the order of the saved model
            position = {name: i for i, name in enumerate(model)}
            saved = state.get("optimizer_parameters") or [
                sorted(group, key=lambda n: position.get(n, len(position))) for group in current]
            self.optimizer.load_state_dict(_reorder(state["optimizer"], saved, current))
            self._set_learning_rate(float(state["learning_rate"]))


def _reorder(optimizer: Mapping[str, Any], saved: list[list[str]], current: list[list[str]]) -> dict[str, Any]:
    """``optimizer`` (a state dict numbering its parameters in ``saved`` order, group by group)
    numbered in ``current`` order instead."""
    if [sorted(g) for g in saved] != [sorted(g) for g in current]:
        raise ValueError("the checkpoint's optimiser holds other parameters than this policy's")
    if saved == current:
        return dict(optimizer)
    flat_saved = [name for group in saved for name in group]
    index = {name: i for i, name in enumerate(name for group in current for name in group)}
    state = {index[flat_saved[i]]: value for i, value in optimizer["state"].items()}
    return {**optimizer, "state": state}
