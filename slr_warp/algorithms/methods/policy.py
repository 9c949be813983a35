"""One actor-critic for every latent method (SLR included): o_t plus a list of latent blocks.

Shapes: ``B`` batch, ``O`` observation size (45), ``H`` history length (10), ``A`` actions (12).

* actor (training):   pi([o_t, a_1, ..., a_k]) with (a_i, c_i) = block_i.features(o^H, privileged);
* actor (deployment): pi([o_t, d_1, ..., d_k]) with d_i = block_i.inference_features(o^H);
* critic: V([o_t, c_1, ..., c_k]) when ``critic_sees_latents``, and/or the privileged
  quantities ``critic_privileged`` (e.g. [base_lin_vel, e_t] for HIM's asymmetric critic).

``act_inference`` and :meth:`inference_encoder` (used by ``slr_warp.export``) read o_t and
o^H only; ``privileged`` inputs reach the training paths (``act``, ``evaluate``, ``value``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from torch import Tensor, nn

from slr_warp.algorithms.config import NetworkConfig
from slr_warp.algorithms.methods.base import ConcatEncoder, LatentBlock, Privileged
from slr_warp.algorithms.methods.extras import require
from slr_warp.algorithms.networks import _GaussianActorCritic, mlp


class LatentActorCritic(_GaussianActorCritic):
    """Gaussian actor-critic over [o_t, latent blocks].

    Args:
        method: the method's name (``"explicit"``, ``"him"``, ...), kept for export metadata.
        obs_dim, action_dim, history_length: O, A and H.
        blocks: name -> :class:`LatentBlock`, in actor-input order.
        network: actor/critic sizes, activation and initial std.
        critic_sees_latents: append the blocks' critic copies to the critic's input.
        critic_privileged: rollout extras (name -> per-env shape) appended to the critic's input.
    """

    def __init__(
        self,
        method: str,
        obs_dim: int,
        action_dim: int,
        history_length: int,
        blocks: Mapping[str, LatentBlock],
        network: NetworkConfig | None = None,
        *,
        critic_sees_latents: bool = True,
        critic_privileged: Mapping[str, tuple[int, ...]] | None = None,
    ) -> None:
        network = network or NetworkConfig()
        super().__init__(action_dim, network.init_noise_std)
        self.method = method
        self.obs_dim = obs_dim
        self.history_length = history_length
        self.blocks = nn.ModuleDict(dict(blocks))
        self.critic_sees_latents = critic_sees_latents
        self.critic_privileged = dict(critic_privileged or {})
        self.latent_dim = sum(block.feature_dim for block in self.blocks.values())
        critic_dim = obs_dim + (self.latent_dim if critic_sees_latents else 0)
        critic_dim += sum(int(torch.Size(shape).numel()) for shape in self.critic_privileged.values())
        act = network.activation
        self.actor = mlp(obs_dim + self.latent_dim, network.actor_hidden_dims, action_dim, act)
        self.critic = mlp(critic_dim, network.critic_hidden_dims, 1, act)
        for block in self.blocks.values():
            block.finish()

    def named_parameters(self, prefix: str = "", recurse: bool = True, remove_duplicate: bool = True):
        """The parameters in the order PPO's optimiser and gradient clip see them: the std, each
        block's inference head, the actor, the critic, then the blocks' training-only modules
        (SLR's transition model, ...): the deployed networks first, as they are built."""
        heads = {id(p) for block in self.blocks.values() for p in block.inference_head().parameters()}
        start = len(prefix) + 1 if prefix else 0

        def rank(item) -> int:
            name, param = item
            if id(param) in heads:
                return 1
            return {"log_std": 0, "actor": 2, "critic": 3}.get(name[start:].split(".")[0], 4)

        return iter(sorted(super().named_parameters(prefix, recurse, remove_duplicate), key=rank))

    @property
    def extra_fields(self) -> dict[str, tuple[int, ...]]:
        """Rollout extras the blocks, their losses and the critic read: name -> per-env shape."""
        fields: dict[str, tuple[int, ...]] = {}
        for block in self.blocks.values():
            fields.update(block.extra_fields)
        fields.update(self.critic_privileged)
        return fields

    def _inputs(
        self, obs: Tensor, history: Tensor | None, privileged: Privileged = None
    ) -> tuple[Tensor, Tensor]:
        actor_parts, critic_parts = [obs], [obs]
        for block in self.blocks.values():
            actor_block, critic_block = block.features(history, privileged)
            actor_parts.append(actor_block)
            if self.critic_sees_latents:
                critic_parts.append(critic_block)
        for name in self.critic_privileged:
            value = require(privileged, name, f"the {self.method} critic")
            critic_parts.append(value.reshape(value.shape[0], -1))
        return torch.cat(actor_parts, dim=-1), torch.cat(critic_parts, dim=-1)

    def encode(self, history: Tensor) -> Tensor:
        """Deployed latent: the blocks' inference features concatenated, (B, H, O) -> (B, L)."""
        return torch.cat([b.inference_features(history) for b in self.blocks.values()], dim=-1)

    def act_inference(self, obs: Tensor, history: Tensor | None = None) -> Tensor:
        """Deterministic action (B, A) from o_t (B, O) and o^H (B, H, O) only; like the training
        path, the actor sends no gradient into the encoders."""
        return self.actor(torch.cat((obs, self.encode(history).detach()), dim=-1))

    def inference_encoder(self) -> nn.Module:
        """Flat history (B, H*O) -> deployed latent (B, L); shares this policy's modules (a
        single block's own head, several blocks' heads concatenated)."""
        heads = [block.inference_head() for block in self.blocks.values()]
        return heads[0] if len(heads) == 1 else ConcatEncoder(heads)

    def legacy_names(self, model_state: Mapping[str, Tensor]) -> dict[str, str]:
        """Saved parameter name -> today's, for a state saved before SLR became a latent block
        (``encoder.*``, ``transition.*``); empty when ``model_state`` has today's names."""
        from slr_warp.algorithms.methods.self_learned import LEGACY_PREFIXES

        if list(self.blocks) != ["slr"] or any(key.startswith("blocks.") for key in model_state):
            return {}
        renamed = {}
        for key in model_state:
            for old, new in LEGACY_PREFIXES.items():
                if key.startswith(old):
                    renamed[key] = new + key[len(old):]
        return renamed

    def block_names(self) -> Sequence[str]:
        """Names of the latent blocks in actor-input order."""
        return list(self.blocks.keys())
