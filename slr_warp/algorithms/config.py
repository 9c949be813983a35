"""Configuration of the learning side: networks, PPO and the SLR triplet loss.

Plain dataclasses whose defaults are the paper's numbers (SLR, CoRL 2024, appendix tables
A3/A4, which match the rsl_rl PPO defaults). The functions at the bottom build the named
variants; nothing is changed behind the caller's back (``__post_init__`` only validates).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

AdvantageNormalization = Literal["batch", "minibatch", "none"]
LearningRateSchedule = Literal["adaptive", "fixed"]
TripletVariant = Literal["paper", "released"]


@dataclass
class NetworkConfig:
    """Layer sizes of the encoder phi, actor pi, critic V and transition model mu.

    Paper table A3: encoder [256, 128], actor/critic [512, 256, 128], transition [256, 128],
    latent z of 20 dims. The released code uses an encoder of [256, 128, 64] and a transition
    model with one hidden layer of 32 (see :func:`released_network`).
    """

    actor_hidden_dims: tuple[int, ...] = (512, 256, 128)
    critic_hidden_dims: tuple[int, ...] = (512, 256, 128)
    encoder_hidden_dims: tuple[int, ...] = (256, 128)
    transition_hidden_dims: tuple[int, ...] = (256, 128)
    latent_dim: int = 20
    activation: str = "elu"
    init_noise_std: float = 1.0

    def __post_init__(self) -> None:
        if self.latent_dim <= 0:
            raise ValueError(f"latent_dim must be positive, got {self.latent_dim}")
        if self.init_noise_std <= 0.0:
            raise ValueError(f"init_noise_std must be positive, got {self.init_noise_std}")


@dataclass
class PPOConfig:
    """PPO hyper-parameters (paper table A4 = rsl_rl defaults).

    ``num_steps_per_env`` x number of envs is the rollout buffer (paper: 24 x 4096); the
    runner uses it to size :class:`~slr_warp.algorithms.storage.RolloutStorage`.
    ``advantage_normalization``: ``"batch"`` normalises with the mean/std of the whole
    rollout (rsl_rl's default), ``"minibatch"`` with each minibatch's own statistics,
    ``"none"`` leaves advantages as they are.
    """

    num_steps_per_env: int = 24
    num_learning_epochs: int = 5
    num_mini_batches: int = 4
    clip_param: float = 0.2
    value_loss_coef: float = 1.0
    use_clipped_value_loss: bool = True
    entropy_coef: float = 0.01
    gamma: float = 0.99
    lam: float = 0.95
    learning_rate: float = 1e-3
    schedule: LearningRateSchedule = "adaptive"
    desired_kl: float = 0.01
    lr_factor: float = 1.5
    lr_min: float = 1e-5
    lr_max: float = 1e-2
    max_grad_norm: float = 1.0
    adam_eps: float = 1e-8
    advantage_normalization: AdvantageNormalization = "batch"

    def __post_init__(self) -> None:
        if self.schedule not in ("adaptive", "fixed"):
            raise ValueError(f"unknown schedule {self.schedule!r}")
        if self.advantage_normalization not in ("batch", "minibatch", "none"):
            raise ValueError(f"unknown advantage_normalization {self.advantage_normalization!r}")
        if self.num_mini_batches < 1 or self.num_learning_epochs < 1:
            raise ValueError("num_mini_batches and num_learning_epochs must be >= 1")
        if not self.lr_min <= self.learning_rate <= self.lr_max:
            raise ValueError("learning_rate must lie in [lr_min, lr_max]")


@dataclass
class SLRConfig:
    """The SLR triplet loss (paper Eq. 5) and the released code's variant.

    ``variant="paper"``: ``max(||z1 - z~||^2 - ||z1 - z_neg||^2 + margin, 0)``.
    ``variant="released"``: ``||z1 - z~||^2 + max(0, margin - ||z1 - z_neg||^2)``.
    ``coef`` multiplies the loss before it is added to the PPO loss (paper alpha = 1.0;
    released code 1e-3). ``detach_negative`` stops the gradient through the negative
    latents (as the released code does); ``detach_next_latent`` stops it through the anchor
    z_{t+1} = phi(o^H_{t+1}) as well (off by default: the paper updates phi with the loss).
    """

    variant: TripletVariant = "paper"
    coef: float = 1.0
    margin: float = 1.0
    detach_negative: bool = True
    detach_next_latent: bool = False

    def __post_init__(self) -> None:
        if self.variant not in ("paper", "released"):
            raise ValueError(f"unknown triplet variant {self.variant!r}")
        if self.margin < 0.0:
            raise ValueError(f"margin must be non-negative, got {self.margin}")


@dataclass
class AlgorithmConfig:
    """Everything the learning side needs, grouped (written next to checkpoints)."""

    method: Literal["slr", "ppo"] = "slr"
    network: NetworkConfig = field(default_factory=NetworkConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    slr: SLRConfig = field(default_factory=SLRConfig)


def paper_network() -> NetworkConfig:
    """Network sizes of the paper (table A3)."""
    return NetworkConfig()


def released_network() -> NetworkConfig:
    """Network sizes of the authors' released code."""
    return NetworkConfig(encoder_hidden_dims=(256, 128, 64), transition_hidden_dims=(32,))


def paper_ppo() -> PPOConfig:
    """PPO hyper-parameters of the paper (table A4)."""
    return PPOConfig()


def paper_slr() -> SLRConfig:
    """Triplet loss of the paper: Eq. 5, margin 1.0, alpha 1.0."""
    return SLRConfig()


def released_slr() -> SLRConfig:
    """Triplet loss of the released code: unhinged positive term, coefficient 1e-3."""
    return SLRConfig(variant="released", coef=1e-3)


def slr_paper() -> AlgorithmConfig:
    """SLR exactly as the paper describes it."""
    return AlgorithmConfig(method="slr", network=paper_network(), ppo=paper_ppo(), slr=paper_slr())


def slr_released() -> AlgorithmConfig:
    """SLR with the released code's network sizes and loss variant."""
    return AlgorithmConfig(
        method="slr", network=released_network(), ppo=paper_ppo(), slr=released_slr()
    )


def ppo_baseline() -> AlgorithmConfig:
    """Plain PPO on o_t only (no encoder, no triplet loss)."""
    return AlgorithmConfig(method="ppo", network=paper_network(), ppo=paper_ppo())
