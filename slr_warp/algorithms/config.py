"""Configuration of the learning side: networks, PPO, the SLR triplet loss and the baselines.

Plain dataclasses whose defaults are the paper's numbers (SLR, CoRL 2024, appendix tables
A3/A4, which match the rsl_rl PPO defaults). The functions at the bottom build the named
variants; nothing is changed behind the caller's back. Every field declares its valid values
(:mod:`slr_warp.config_fields`).

Methods (``AlgorithmConfig.method``): ``"ppo"`` (SLR w/o latent), ``"slr"``, and the paper's
ablations ``"implicit"``, ``"explicit"``, ``"slr_explicit"``, ``"slr_implicit"`` plus
``"him"`` (see :mod:`slr_warp.algorithms.methods`).
"""

from __future__ import annotations

import typing
from dataclasses import dataclass, field
from typing import Literal

from slr_warp.config_fields import one_of, ranged

AdvantageNormalization = Literal["batch", "minibatch", "none"]
LearningRateSchedule = Literal["adaptive", "fixed"]
TripletVariant = Literal["paper", "released"]
Method = Literal["slr", "ppo", "implicit", "explicit", "slr_explicit", "slr_implicit", "him"]
METHODS: tuple[str, ...] = (
    "slr", "ppo", "implicit", "explicit", "slr_explicit", "slr_implicit", "him",
)
ESTIMATION_TARGETS: tuple[str, ...] = ("base_lin_vel", "privileged")
"""Quantities an explicit estimator may regress (names of rollout extras)."""
Activation = Literal["elu", "relu", "tanh", "leaky_relu"]
ACTIVATIONS: tuple[str, ...] = typing.get_args(Activation)
"""Activations between the hidden layers (``networks.mlp``)."""


@dataclass
class NetworkConfig:
    """Layer sizes of the encoder phi, actor pi, critic V and transition model mu.

    Paper table A3: encoder [256, 128], actor/critic [512, 256, 128], transition [256, 128],
    latent z of 20 dims. The released code uses an encoder of [256, 128, 64] and a transition
    model with one hidden layer of 32 (see :func:`released_network`).
    """

    actor_hidden_dims: tuple[int, ...] = ranged((512, 256, 128), ">= 1")
    critic_hidden_dims: tuple[int, ...] = ranged((512, 256, 128), ">= 1")
    encoder_hidden_dims: tuple[int, ...] = ranged((256, 128), ">= 1")
    transition_hidden_dims: tuple[int, ...] = ranged((256, 128), ">= 1")
    latent_dim: int = ranged(20, ">= 1")
    activation: Activation = "elu"
    init_noise_std: float = ranged(1.0, "> 0")


@dataclass
class PPOConfig:
    """PPO hyper-parameters (paper table A4 = rsl_rl defaults).

    ``num_steps_per_env`` x number of envs is the rollout buffer (paper: 24 x 4096); the
    runner uses it to size :class:`~slr_warp.algorithms.storage.RolloutStorage`.
    ``advantage_normalization``: ``"batch"`` normalises with the mean/std of the whole
    rollout (rsl_rl's default), ``"minibatch"`` with each minibatch's own statistics,
    ``"none"`` leaves advantages as they are.
    """

    num_steps_per_env: int = ranged(24, ">= 1")
    num_learning_epochs: int = ranged(5, ">= 1")
    num_mini_batches: int = ranged(4, ">= 1")
    clip_param: float = ranged(0.2, "> 0", "the PPO clip")
    value_loss_coef: float = ranged(1.0, ">= 0", "the value-loss weight")
    use_clipped_value_loss: bool = True
    entropy_coef: float = ranged(0.01, ">= 0", "the entropy bonus")
    gamma: float = ranged(0.99, "(0, 1]", "the discount")
    lam: float = ranged(0.95, "(0, 1]", "the GAE lambda")
    learning_rate: float = ranged(1e-3, "(0, 1]")
    schedule: LearningRateSchedule = "adaptive"
    desired_kl: float = ranged(0.01, "> 0", "the adaptive learning rate's KL target")
    lr_factor: float = ranged(1.5, ">= 1", "the adaptive learning rate's step factor")
    lr_min: float = ranged(1e-5, "(0, 1]")
    lr_max: float = ranged(1e-2, "(0, 1]")
    max_grad_norm: float = ranged(1.0, "> 0", "the gradient-norm clip (0 would stop all learning)")
    adam_eps: float = ranged(1e-8, "> 0", "Adam's epsilon")
    advantage_normalization: AdvantageNormalization = "batch"

    def relation_problems(self, prefix: str) -> list[str]:
        if not self.lr_min <= self.learning_rate <= self.lr_max:
            return [f"{prefix}learning_rate must lie in [lr_min, lr_max] = [{self.lr_min}, {self.lr_max}], "
                    f"got {self.learning_rate}"]
        return []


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
    coef: float = ranged(1.0, ">= 0", "the triplet loss weight")
    margin: float = ranged(1.0, ">= 0")
    detach_negative: bool = True
    detach_next_latent: bool = False


@dataclass
class PrivilegedConfig:
    """Which privileged quantities, besides e_t, training (never deployment) may read.

    e_t (paper Sec. 4.2: friction, restitution, 4 foot heights above the terrain [m], 4 foot
    contacts (0/1)) and the base linear velocity (3, body frame, m/s) are always available as a
    target or critic input; their sizes are the env's (:class:`~slr_warp.algorithms.shapes.EnvShapes`).
    ``critic_height_scan`` appends the terrain height scan (17 x 11 points, m) to a privileged
    critic's input; the env must then be built with ``EnvConfig.height_scan = True``.
    """

    critic_height_scan: bool = False


@dataclass
class ImplicitConfig:
    """Implicit privileged latent, one-stage regularised student (ROA-style).

    Teacher l_t = mu(e_t) (RMA's environment-factor encoder: [256, 128] -> 8), trained by the
    PPO gradient through actor and critic; student phi(o^H) ([256, 128] -> 8) trained by
    ``student_coef * ||phi(o^H) - sg(l_t)||^2``; the teacher is pulled towards the student by
    ``regularization_coef * ||l_t - sg(phi(o^H))||^2``. Rollouts and PPO use l_t; the
    deployed policy uses phi(o^H).
    """

    latent_dim: int = ranged(8, ">= 1")
    teacher_hidden_dims: tuple[int, ...] = ranged((256, 128), ">= 1")
    student_hidden_dims: tuple[int, ...] = ranged((256, 128), ">= 1")
    student_coef: float = ranged(1.0, ">= 0")
    regularization_coef: float = ranged(0.1, ">= 0")


@dataclass
class ExplicitConfig:
    """Explicit estimator e~ = phi(o^H) regressing ``targets`` (concurrent estimation).

    ``targets`` are concatenated in order; default e_t alone (10 values, the paper's explicit
    method), ``("base_lin_vel", "privileged")`` adds the base velocity (13 values, the stronger
    ``explicit-velocity`` variant); physical units, no normalisation. The estimator learns only from
    ``coef * MSE``; the actor and critic read sg(e~). ``learning_rate`` gives the estimator its
    own Adam group (fixed rate, own gradient clipping at ``max_grad_norm``) so that its
    gradient never shrinks PPO's through the shared clip; ``None`` puts it in PPO's group.
    """

    hidden_dims: tuple[int, ...] = ranged((256, 128), ">= 1")
    targets: tuple[str, ...] = one_of(("privileged",), ESTIMATION_TARGETS, "the estimated quantities", nonempty=True)
    coef: float = ranged(1.0, ">= 0")
    learning_rate: float | None = ranged(1e-3, "(0, 1]")
    max_grad_norm: float = ranged(1.0, "> 0")


@dataclass
class HIMConfig:
    """Hybrid Internal Model (HIM) estimator.

    History encoder o^H -> [v~ (3), z (``latent_dim``)] ([128, 64] hidden), z L2-normalised;
    target encoder o_{t+1} -> [128, 64] -> ``latent_dim``, normalised; ``num_prototypes``
    learned unit prototypes; swapped-prediction loss with Sinkhorn-Knopp codes
    (``sinkhorn_epsilon``, ``sinkhorn_iterations``) and softmax ``temperature`` (HIM's
    released value 3.0; SwAV uses 0.1). Own Adam group (``learning_rate``, clipping at
    ``max_grad_norm``) as HIM's separate estimator optimiser.
    """

    encoder_hidden_dims: tuple[int, ...] = ranged((128, 64), ">= 1")
    target_hidden_dims: tuple[int, ...] = ranged((128, 64), ">= 1")
    latent_dim: int = ranged(16, ">= 1")
    num_prototypes: int = ranged(32, ">= 2")
    temperature: float = ranged(3.0, "> 0")
    sinkhorn_epsilon: float = ranged(0.05, "> 0")
    sinkhorn_iterations: int = ranged(3, ">= 1")
    velocity_coef: float = ranged(1.0, ">= 0")
    swap_coef: float = ranged(1.0, ">= 0")
    learning_rate: float | None = ranged(1e-3, "(0, 1]")
    max_grad_norm: float = ranged(10.0, "> 0")


@dataclass
class AlgorithmConfig:
    """Everything the learning side needs, grouped (written next to checkpoints).

    Every method's section is present (unused ones keep their defaults) so that a saved
    config always reads back into the same dataclasses.
    """

    method: Method = "slr"
    network: NetworkConfig = field(default_factory=NetworkConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    slr: SLRConfig = field(default_factory=SLRConfig)
    privileged: PrivilegedConfig = field(default_factory=PrivilegedConfig)
    implicit: ImplicitConfig = field(default_factory=ImplicitConfig)
    explicit: ExplicitConfig = field(default_factory=ExplicitConfig)
    him: HIMConfig = field(default_factory=HIMConfig)


def paper_network() -> NetworkConfig:
    """Network sizes of the paper (table A3)."""
    return NetworkConfig()


def released_network() -> NetworkConfig:
    """Network sizes of the authors' released code."""
    return NetworkConfig(encoder_hidden_dims=(256, 128, 64), transition_hidden_dims=(32,))


ARCHITECTURES = {"paper": paper_network, "released": released_network}
"""Network-size presets accepted by ``--arch``: the paper's table A3, or the released code's
(encoder [256, 128, 64], transition model with one hidden layer of 32)."""
ARCHITECTURE_FIELDS = ("actor_hidden_dims", "critic_hidden_dims", "encoder_hidden_dims", "transition_hidden_dims")
"""The NetworkConfig fields an architecture preset sets."""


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
    """SLR with the paper's networks, PPO settings and triplet loss (Eq. 5, alpha 1.0).

    The paper does not say whether the negatives pass gradient; they are detached as in the
    released code (``SLRConfig.detach_negative``).
    """
    return AlgorithmConfig(method="slr", network=paper_network(), ppo=paper_ppo(), slr=paper_slr())


def slr_released() -> AlgorithmConfig:
    """SLR with the released code's network sizes and loss variant."""
    return AlgorithmConfig(
        method="slr", network=released_network(), ppo=paper_ppo(), slr=released_slr()
    )


def ppo_baseline() -> AlgorithmConfig:
    """Plain PPO on o_t only (no encoder, no triplet loss)."""
    return AlgorithmConfig(method="ppo", network=paper_network(), ppo=paper_ppo())


def implicit_baseline() -> AlgorithmConfig:
    """Ablation "Implicit": teacher latent of e_t in training, regularised student deployed."""
    return AlgorithmConfig(method="implicit", network=paper_network(), ppo=paper_ppo())


def explicit_baseline() -> AlgorithmConfig:
    """Ablation "Explicit" (paper): policy on [o_t, sg(e~)], e~ regressing e_t."""
    return AlgorithmConfig(method="explicit", network=paper_network(), ppo=paper_ppo())


def explicit_with_velocity() -> AlgorithmConfig:
    """"Explicit" that also estimates the base velocity: e~ regressing [base_lin_vel, e_t] (a
    stronger cue than the paper's explicit method; not one of its rows)."""
    return AlgorithmConfig(method="explicit", network=paper_network(), ppo=paper_ppo(),
                           explicit=ExplicitConfig(targets=("base_lin_vel", "privileged")))


def slr_with_explicit() -> AlgorithmConfig:
    """Ablation "SLR w/ explicit": [o_t, sg(z), sg(e~)], triplet loss + estimation loss."""
    return AlgorithmConfig(
        method="slr_explicit", network=paper_network(), ppo=paper_ppo(), slr=paper_slr()
    )


def slr_with_implicit() -> AlgorithmConfig:
    """Ablation "SLR w/ implicit": [o_t, sg(z), l_t], triplet loss + implicit losses."""
    return AlgorithmConfig(
        method="slr_implicit", network=paper_network(), ppo=paper_ppo(), slr=paper_slr()
    )


def him_baseline() -> AlgorithmConfig:
    """HIM: policy on [o_t, sg(v~), sg(z)], privileged critic on [o_t, v, e_t, height scan]
    (HIM's released configs give the critic the 187-point height scan)."""
    return AlgorithmConfig(method="him", network=paper_network(), ppo=paper_ppo(),
                           privileged=PrivilegedConfig(critic_height_scan=True))
