"""Rollout storage: preallocated on-device buffers, GAE and minibatches.

Shapes: ``T`` steps per env, ``N`` environments, ``O`` observation size, ``A`` action size,
history ``(H, O)``. Every per-step buffer has shape ``(T, N, ...)``; minibatches are drawn
from the flattened ``T*N`` samples.

A rollout step is written in two phases because the environment updates its observation
and history tensors in place during ``env.step``:

1. ``add_policy_step(obs, history, ...)`` before ``env.step`` (copies o_t and o^H_t);
2. ``add_env_step(rewards, dones, time_outs, next_history)`` after it (``next_history`` is
   the env's history tensor after the step: o^H_{t+1}, or the fresh episode's history for
   envs that were reset).

``add(...)`` does both at once when the caller already holds copies of the pre-step tensors.
Method-specific per-sample fields (privileged observations, estimator targets, ...) are
registered by name at construction with ``extra_fields`` and passed as ``extras``.

Construct the storage outside ``torch.inference_mode()`` (its buffers must be ordinary
tensors so that minibatches can enter the backward pass); filling it inside is fine.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field

import torch
from torch import Tensor


@dataclass
class Batch:
    """One minibatch of ``B`` flattened samples.

    obs (B, O); history, next_history (B, H, O) or None when the storage keeps no history;
    actions, old_mean, old_std (B, A); old_log_prob, old_values, returns, advantages,
    rewards, dones, time_outs (B,) float; extras: name -> (B, *shape).
    ``dones[i] = 1`` means the episode ended at this step, so ``next_history[i]`` already
    belongs to a new episode.
    """

    obs: Tensor
    history: Tensor | None
    next_history: Tensor | None
    actions: Tensor
    old_log_prob: Tensor
    old_values: Tensor
    old_mean: Tensor
    old_std: Tensor
    returns: Tensor
    advantages: Tensor
    rewards: Tensor
    dones: Tensor
    time_outs: Tensor
    extras: dict[str, Tensor] = field(default_factory=dict)


class RolloutStorage:
    """Fixed-size on-policy buffer of ``num_steps`` x ``num_envs`` transitions.

    Args:
        num_steps: rollout length T per environment.
        num_envs: number of environments N.
        obs_dim: size O of o_t.
        history_shape: shape of o^H_t, e.g. (10, 45); ``None`` stores no history
            (plain PPO on o_t).
        action_dim: size A of a_t.
        device: where the buffers live (the env's device).
        extra_fields: name -> per-env shape of extra float32 fields, e.g.
            ``{"privileged_obs": (10,)}``.
    """

    def __init__(
        self,
        num_steps: int,
        num_envs: int,
        obs_dim: int,
        history_shape: tuple[int, ...] | None,
        action_dim: int,
        device: torch.device | str = "cpu",
        extra_fields: Mapping[str, tuple[int, ...]] | None = None,
    ) -> None:
        self.num_steps = num_steps
        self.num_envs = num_envs
        self.device = torch.device(device)
        self.step = 0

        def buffer(*shape: int) -> Tensor:
            return torch.zeros(num_steps, num_envs, *shape, device=self.device)

        self.obs = buffer(obs_dim)
        self.history = buffer(*history_shape) if history_shape is not None else None
        self.next_history = buffer(*history_shape) if history_shape is not None else None
        self.actions = buffer(action_dim)
        self.log_probs = buffer()
        self.values = buffer()
        self.action_mean = buffer(action_dim)
        self.action_std = buffer(action_dim)
        self.rewards = buffer()
        self.dones = buffer()
        self.time_outs = buffer()
        self.returns = buffer()
        self.advantages = buffer()
        self.extras: dict[str, Tensor] = {
            name: buffer(*shape) for name, shape in (extra_fields or {}).items()
        }

    @property
    def batch_size(self) -> int:
        """Number of samples T*N in a full rollout."""
        return self.num_steps * self.num_envs

    def _copy_extras(self, extras: Mapping[str, Tensor] | None) -> None:
        for name, value in (extras or {}).items():
            if name not in self.extras:
                raise KeyError(f"extra field {name!r} was not registered at construction")
            self.extras[name][self.step].copy_(value)

    def add_policy_step(
        self,
        obs: Tensor,
        history: Tensor | None,
        actions: Tensor,
        log_prob: Tensor,
        values: Tensor,
        action_mean: Tensor,
        action_std: Tensor,
        extras: Mapping[str, Tensor] | None = None,
    ) -> None:
        """Copy what is known before ``env.step``: o_t (N, O), o^H_t (N, H, O), the policy's
        output (actions, mean, std (N, A); log_prob, values (N,)) and optional extras."""
        if self.step >= self.num_steps:
            raise RuntimeError("rollout storage is full; call clear() after the update")
        t = self.step
        self.obs[t].copy_(obs)
        if self.history is not None:
            self.history[t].copy_(history)
        self.actions[t].copy_(actions)
        self.log_probs[t].copy_(log_prob.reshape(self.num_envs))
        self.values[t].copy_(values.reshape(self.num_envs))
        self.action_mean[t].copy_(action_mean)
        self.action_std[t].copy_(action_std.expand_as(action_mean))
        self._copy_extras(extras)

    def add_env_step(
        self,
        rewards: Tensor,
        dones: Tensor,
        time_outs: Tensor,
        next_history: Tensor | None = None,
        extras: Mapping[str, Tensor] | None = None,
    ) -> None:
        """Copy the env's answer (rewards, dones, time_outs (N,), bool/uint8/float;
        next_history (N, H, O)) and advance to the next step."""
        t = self.step
        self.rewards[t].copy_(rewards.reshape(self.num_envs))
        self.dones[t].copy_(dones.reshape(self.num_envs))
        self.time_outs[t].copy_(time_outs.reshape(self.num_envs))
        if self.next_history is not None:
            if next_history is None:
                raise ValueError("this storage keeps histories: pass next_history")
            self.next_history[t].copy_(next_history)
        self._copy_extras(extras)
        self.step += 1

    def clear(self) -> None:
        """Start a new rollout (buffers are overwritten, not freed)."""
        self.step = 0

    def compute_returns(self, last_values: Tensor, gamma: float, lam: float) -> None:
        """Generalised advantage estimation with bootstrapping on time-outs.

        ``last_values`` (N,) is V(s_T) after the last step. For each step, backwards:

            r'_t    = r_t + gamma * V(s_t) * time_out_t
            delta_t = r'_t + gamma * V(s_{t+1}) * (1 - done_t) - V(s_t)
            A_t     = delta_t + gamma * lam * (1 - done_t) * A_{t+1}
            R_t     = A_t + V(s_t)

        A time-out is not a real end: the return should continue with V(s_{t+1}), but the env
        has already reset and s_{t+1} is gone, so (as rsl_rl does) V(s_t) stands in for it and
        is added to the reward, while ``done_t`` still cuts the recursion. Rewards stay
        unmodified in ``self.rewards``.
        """
        if self.step != self.num_steps:
            raise RuntimeError(f"rollout incomplete: {self.step}/{self.num_steps} steps stored")
        advantage = torch.zeros(self.num_envs, device=self.device)
        next_values = last_values.reshape(self.num_envs).to(self.device)
        for t in reversed(range(self.num_steps)):
            not_done = 1.0 - self.dones[t]
            rewards = self.rewards[t] + gamma * self.values[t] * self.time_outs[t]
            delta = rewards + gamma * next_values * not_done - self.values[t]
            advantage = delta + gamma * lam * not_done * advantage
            self.advantages[t] = advantage
            next_values = self.values[t]
        self.returns.copy_(self.advantages + self.values)

    def _flat(self, tensor: Tensor | None) -> Tensor | None:
        if tensor is None:
            return None
        return tensor.reshape(self.batch_size, *tensor.shape[2:])

    def minibatch_indices(
        self, num_mini_batches: int, num_epochs: int = 1, generator: torch.Generator | None = None
    ) -> Iterator[Tensor]:
        """The sample indices (B,) int64 of ``num_epochs * num_mini_batches`` shuffled minibatches.

        Each epoch draws a fresh permutation of the T*N samples (on ``self.device``; pass a
        ``generator`` on that device for a private random stream) and splits it into
        ``num_mini_batches`` equal parts; ``T*N % num_mini_batches`` samples are left out of
        that epoch. :meth:`gather` turns an index into a :class:`Batch`.
        """
        size = self.minibatch_size(num_mini_batches)
        for _ in range(num_epochs):
            order = torch.randperm(self.batch_size, device=self.device, generator=generator)
            for i in range(num_mini_batches):
                yield order[i * size : (i + 1) * size]

    def minibatch_size(self, num_mini_batches: int) -> int:
        size = self.batch_size // num_mini_batches
        if size < 1:
            raise ValueError(
                f"{self.batch_size} samples cannot fill {num_mini_batches} minibatches"
            )
        return size

    def gather(self, index: Tensor) -> Batch:
        """The samples ``index`` (B,) of the flattened rollout (T*N samples) as a :class:`Batch`."""
        flat = self._flat
        pick = lambda t: flat(t)[index] if t is not None else None  # noqa: E731
        return Batch(
            obs=pick(self.obs),
            history=pick(self.history),
            next_history=pick(self.next_history),
            actions=pick(self.actions),
            old_log_prob=pick(self.log_probs),
            old_values=pick(self.values),
            old_mean=pick(self.action_mean),
            old_std=pick(self.action_std),
            returns=pick(self.returns),
            advantages=pick(self.advantages),
            rewards=pick(self.rewards),
            dones=pick(self.dones),
            time_outs=pick(self.time_outs),
            extras={name: flat(value)[index] for name, value in self.extras.items()},
        )
