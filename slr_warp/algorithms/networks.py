"""Networks: an MLP builder, the Gaussian actor-critic base and the plain PPO actor-critic.

Shapes: ``B`` batch (environments or flattened samples), ``O`` observation size (45),
``H`` history length (10), ``A`` action size (12), ``Z`` latent size (20).

All policies share one interface, so PPO does not know which method it trains:

* ``act(obs, history, privileged=None) -> PolicyStep``: sampled actions, their
  log-probabilities, values and the Gaussian's mean/std (stored for the KL of the adaptive
  learning rate);
* ``act_inference(obs, history) -> Tensor``: the deterministic mean action (B, A) from
  proprioception only (what a deployed policy computes);
* ``evaluate(obs, history, actions, privileged=None) -> PolicyEvaluation``: log-probabilities,
  entropy, values, mean and std of the current policy for stored actions;
* ``value(obs, history, privileged=None) -> Tensor``: V (B,), e.g. to bootstrap the last step.

``privileged`` maps rollout-extra names to (B, ...) tensors of training-only quantities
(e_t, base velocity, ...); :class:`ActorCritic` ignores it and ``history`` (it may be ``None``).
SLR and the baselines are :class:`~slr_warp.algorithms.methods.policy.LatentActorCritic` over
latent blocks (:mod:`slr_warp.algorithms.methods`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import torch
from torch import Tensor, nn
from torch.distributions import Normal

from slr_warp.algorithms.config import NetworkConfig

Privileged = Mapping[str, Tensor] | None
"""Training-only inputs by rollout-extra name, each (B, ...); ``None`` when there are none."""

_ACTIVATIONS: dict[str, type[nn.Module]] = {
    "elu": nn.ELU,
    "relu": nn.ReLU,
    "tanh": nn.Tanh,
    "leaky_relu": nn.LeakyReLU,
}


def flatten_history(history: Tensor | None) -> Tensor:
    """o^H (B, H, O), or already flat (B, H*O) -> (B, H*O), as every history encoder reads it."""
    if history is None:
        raise ValueError("this policy needs the observation history")
    return history.reshape(history.shape[0], -1)


def mlp(
    input_dim: int, hidden_dims: Sequence[int], output_dim: int, activation: str = "elu"
) -> nn.Sequential:
    """Linear layers with ``activation`` between them and none after the output layer."""
    if activation not in _ACTIVATIONS:
        raise ValueError(f"unknown activation {activation!r}; choose from {sorted(_ACTIVATIONS)}")
    layers: list[nn.Module] = []
    size = input_dim
    for hidden in hidden_dims:
        layers += [nn.Linear(size, hidden), _ACTIVATIONS[activation]()]
        size = hidden
    layers.append(nn.Linear(size, output_dim))
    return nn.Sequential(*layers)


class PolicyStep(NamedTuple):
    """Output of ``act``: actions (B, A), log_prob (B,), value (B,), mean (B, A), std (B, A)."""

    actions: Tensor
    log_prob: Tensor
    value: Tensor
    mean: Tensor
    std: Tensor


class PolicyEvaluation(NamedTuple):
    """Output of ``evaluate``: log_prob (B,), entropy (B,), value (B,), mean/std (B, A)."""

    log_prob: Tensor
    entropy: Tensor
    value: Tensor
    mean: Tensor
    std: Tensor


class _GaussianActorCritic(nn.Module):
    """Diagonal Gaussian policy with a state-independent learned log-std.

    Subclasses build ``self.actor``/``self.critic`` and implement ``_inputs``.
    """

    def __init__(self, action_dim: int, init_noise_std: float) -> None:
        super().__init__()
        self.action_dim = action_dim
        self.log_std = nn.Parameter(torch.full((action_dim,), float(init_noise_std)).log())
        self.actor: nn.Module
        self.critic: nn.Module

    def _inputs(
        self, obs: Tensor, history: Tensor | None, privileged: Privileged = None
    ) -> tuple[Tensor, Tensor]:
        """Return (actor input, critic input)."""
        raise NotImplementedError

    def _distribution(self, actor_input: Tensor) -> Normal:
        mean = self.actor(actor_input)
        std = self.log_std.exp().expand_as(mean)
        return Normal(mean, std, validate_args=False)

    def act(
        self, obs: Tensor, history: Tensor | None = None, privileged: Privileged = None
    ) -> PolicyStep:
        """Sample actions for a rollout step. obs (B, O), history (B, H, O)."""
        actor_input, critic_input = self._inputs(obs, history, privileged)
        dist = self._distribution(actor_input)
        actions = dist.sample()
        value = self.critic(critic_input).squeeze(-1)
        return PolicyStep(actions, dist.log_prob(actions).sum(-1), value, dist.mean, dist.stddev)

    def act_inference(self, obs: Tensor, history: Tensor | None = None) -> Tensor:
        """Deterministic action: the Gaussian's mean (B, A)."""
        actor_input, _ = self._inputs(obs, history)
        return self.actor(actor_input)

    def evaluate(
        self,
        obs: Tensor,
        history: Tensor | None,
        actions: Tensor,
        privileged: Privileged = None,
    ) -> PolicyEvaluation:
        """Log-probability of stored ``actions`` (B, A) under the current policy, etc."""
        actor_input, critic_input = self._inputs(obs, history, privileged)
        dist = self._distribution(actor_input)
        value = self.critic(critic_input).squeeze(-1)
        return PolicyEvaluation(
            dist.log_prob(actions).sum(-1), dist.entropy().sum(-1), value, dist.mean, dist.stddev
        )

    def value(
        self, obs: Tensor, history: Tensor | None = None, privileged: Privileged = None
    ) -> Tensor:
        """State value V (B,)."""
        _, critic_input = self._inputs(obs, history, privileged)
        return self.critic(critic_input).squeeze(-1)

    @property
    def action_std(self) -> Tensor:
        """Current exploration std (A,)."""
        return self.log_std.exp()


class ActorCritic(_GaussianActorCritic):
    """Plain PPO: actor pi(o_t) and critic V(o_t); no encoder, history ignored."""

    def __init__(self, obs_dim: int, action_dim: int, network: NetworkConfig | None = None) -> None:
        network = network or NetworkConfig()
        super().__init__(action_dim, network.init_noise_std)
        self.obs_dim = obs_dim
        self.actor = mlp(obs_dim, network.actor_hidden_dims, action_dim, network.activation)
        self.critic = mlp(obs_dim, network.critic_hidden_dims, 1, network.activation)

    def _inputs(
        self, obs: Tensor, history: Tensor | None, privileged: Privileged = None
    ) -> tuple[Tensor, Tensor]:
        return obs, obs
