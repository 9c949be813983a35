"""Configuration of the Go2 locomotion environment.

Plain dataclasses with the paper's defaults (SLR, CoRL 2024, and the legged_gym conventions its
released code uses), built by functions. Nothing here is changed behind the caller's back: a config
that a function returns is the config that runs, and it is saved next to every checkpoint.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from slr_warp.config_fields import checked, config_problems, ranged
from slr_warp.kernels.reward_terms import PARAMS as REWARD_PARAMS
from slr_warp.kernels.reward_terms import REWARD_TERMS
from slr_warp.kernels.reward_terms import TERMS as REWARD_TABLE
from slr_warp.robots import go2


def _weights(self) -> np.ndarray:
    """Weights in ``REWARD_TERMS`` order, shape (K,), float32 (not yet dt-scaled)."""
    return np.array([getattr(self, name) for name in REWARD_TERMS], dtype=np.float32)


def _enabled_terms(self) -> tuple[str, ...]:
    """Names of the terms with a non-zero weight, in ``REWARD_TERMS`` order."""
    return tuple(name for name in REWARD_TERMS if getattr(self, name) != 0.0)


RewardConfig = dataclasses.make_dataclass(
    "RewardConfig",
    [(t.name, float, ranged(t.weight, "any")) for t in REWARD_TABLE]
    + [(p.name, float, ranged(p.default, p.valid, p.doc)) for p in REWARD_PARAMS]
    + [
        # clip each step's total reward at 0, as the released code does (legged_gym's
        # only_positive_rewards) and the paper's curves come from; False: the plain sum of Table A1
        ("only_positive_rewards", bool, dataclasses.field(default=True)),
    ],
    namespace={"weights": _weights, "enabled_terms": _enabled_terms},
)
RewardConfig.__module__ = __name__
RewardConfig.__doc__ = """Reward weights per second of simulated time (one field per term of
``kernels/reward_terms.py``'s ``TERMS``, defaults from the paper's Table A1; a weight of exactly 0
turns its term off), the terms' parameters (one field per ``RewardParam`` of the table, e.g.
``tracking_sigma``, ``base_height_target`` [m]) and ``only_positive_rewards``."""


def paper_rewards() -> RewardConfig:
    """The paper's reward set (appendix Table A1; joint torques 0 as in the released code)."""
    return RewardConfig()


def released_code_rewards() -> RewardConfig:
    """Table A1 with the released code's foot clearance weight (-0.5) instead of -0.01."""
    return RewardConfig(foot_clearance=-0.5)


@dataclass
class CommandConfig:
    """Velocity commands (vx, vy, yaw rate), sampled per env.

    Ranges are (min, max) in m/s and rad/s. In heading mode a heading is sampled instead of a yaw
    rate and the yaw-rate command follows ``clip(heading_gain * wrap(heading - yaw), -1, 1)``.

    With ``curriculum`` on, ``lin_vel_x`` / ``lin_vel_y`` are the starting ranges (the released
    code's [-0.5, 0.5]): once per episode length, if the episodes that ended since the last check
    earned on average more than ``curriculum_threshold`` of the maximum linear-velocity tracking
    reward, every bound moves out by ``curriculum_step``, up to ``curriculum_max_lin_vel_x`` / ``_y`` (released code: 1.5
    forward, 1.0 backward, 1.0 sideways). The narrow start lets standing still out-earn the exploration
    noise's penalties under the only-positive clip; wide commands do not (docs/experiments/2026-12-15-command-range.md).
    """

    # Seconds between command draws; 0: never (commands stay as set, see Go2Env.set_commands).
    resample_time_s: float = ranged(10.0, ">= 0")
    lin_vel_x: tuple[float, float] = ranged((-0.5, 0.5), "any", ordered=True)
    lin_vel_y: tuple[float, float] = ranged((-0.5, 0.5), "any", ordered=True)
    ang_vel_yaw: tuple[float, float] = ranged((-1.0, 1.0), "any", ordered=True)
    heading: tuple[float, float] = ranged((-math.pi, math.pi), "any", ordered=True)
    heading_mode: bool = True
    heading_gain: float = ranged(0.5, ">= 0")
    yaw_rate_limit: float = ranged(1.0, "> 0")
    # Planar commands with a norm below this are set to zero (standing still is a task too).
    min_lin_vel_norm: float = ranged(0.2, ">= 0")
    curriculum: bool = True
    curriculum_max_lin_vel_x: tuple[float, float] = ranged((-1.0, 1.5), "any", ordered=True)
    curriculum_max_lin_vel_y: tuple[float, float] = ranged((-1.0, 1.0), "any", ordered=True)
    curriculum_step: float = ranged(0.1, "> 0")
    curriculum_threshold: float = ranged(0.8, "(0, 1]")

    def relation_problems(self, prefix: str) -> list[str]:
        """The curriculum's limits hold zero and the starting ranges."""
        if not self.curriculum:
            return []
        for name in ("lin_vel_x", "lin_vel_y"):
            lo, hi = getattr(self, name)
            top_lo, top_hi = getattr(self, f"curriculum_max_{name}")
            if not (top_lo <= min(lo, 0.0) and max(hi, 0.0) <= top_hi):
                return [f"{prefix}curriculum_max_{name} ({top_lo}, {top_hi}) must contain zero and the starting "
                        f"range {prefix}{name} ({lo}, {hi}); widen it or set {prefix}curriculum = False"]
        return []


@dataclass
class ObservationConfig:
    """Scales and noise of the 45-dim proprioceptive observation o_t and its history o^H.

    Layout: base angular velocity (3), projected gravity (3), commands (3), joint position minus
    default (12), joint velocity (12), previous action (12). Noise is uniform in [-n, n] in scaled
    units, added after scaling.
    """

    ang_vel_scale: float = ranged(0.25, "> 0")
    lin_vel_cmd_scale: float = ranged(2.0, "> 0")
    yaw_cmd_scale: float = ranged(0.25, "> 0")
    joint_pos_scale: float = ranged(1.0, "> 0")
    joint_vel_scale: float = ranged(0.05, "> 0")
    history_length: int = ranged(10, ">= 1")
    clip: float = ranged(100.0, "> 0", "the observation clip")
    add_noise: bool = True
    noise_ang_vel: float = ranged(0.2, ">= 0")
    noise_gravity: float = ranged(0.05, ">= 0")
    noise_joint_pos: float = ranged(0.01, ">= 0")
    noise_joint_vel: float = ranged(0.075, ">= 0")


@dataclass
class TerminationConfig:
    """When an episode ends early.

    ``base_contact``: a contact of the trunk (base or head geometry) with the terrain ends it.
    On by default although the released code has no such termination: without it robots learn to
    lie on their bellies (docs/experiments/2026-12-15-trunk-contact-termination.md). Evaluation
    always counts a trunk contact as a fall (``go2_eval_env``).
    ``max_tilt_rad``: a base tilt (angle between body z and world z) above this ends it.
    Worlds with non-finite state or joint speeds above ``max_joint_speed`` (rad/s) are treated as
    diverged: they are reset and counted, never allowed to stop a run.
    """

    base_contact: bool = True
    max_tilt_rad: float = ranged(1.0, "(0, pi]", "the base tilt that ends an episode [rad]")
    max_joint_speed: float = ranged(1000.0, "> 0")
    max_base_speed: float = ranged(100.0, "> 0")


@dataclass
class InitStateConfig:
    """Initial state at reset: upright, at a uniform yaw, by default (see :func:`released_init_state`
    for the released code's random orientation)."""

    # Base height above the terrain at reset [m].
    spawn_height: float = ranged(0.42, "> 0")
    # Extra base height uniform in [0, spawn_height_jitter] m.
    spawn_height_jitter: float = ranged(0.0, ">= 0")
    # Uniform factor on the default joint positions (paper table A2: [0.5, 1.5]).
    joint_pos_factor: tuple[float, float] = ranged((0.5, 1.5), ">= 0", ordered=True)
    randomize_yaw: bool = True
    # An orientation uniform over all rotations in place of the upright, yawed spawn.
    random_orientation: bool = False
    # Uniform xy offset around the spawn origin, metres.
    xy_offset: float = ranged(1.0, ">= 0")
    # Uniform base linear / angular velocity at reset, m/s and rad/s.
    base_lin_vel: float = ranged(0.5, ">= 0")
    base_ang_vel: float = ranged(0.5, ">= 0")


@dataclass
class RandomizationConfig:
    """Domain randomisation with the paper's ranges (table A2); every part can be switched off.

    Model properties (masses, CoM, payload, friction, restitution) are drawn per env when the env
    is built and again on ``env.randomize_model()``; actuation (Kp, Kd, motor strength, delay) is
    drawn per env at every reset; external forces and velocity pushes hit on intervals.
    Ranges are (min, max); factors multiply the nominal value.
    """

    trunk_mass: bool = True
    trunk_mass_factor: tuple[float, float] = ranged((0.8, 1.2), "> 0", ordered=True)
    link_mass: bool = True
    link_mass_factor: tuple[float, float] = ranged((0.8, 1.2), "> 0", ordered=True)
    com_offset: bool = True
    # Trunk CoM shift per axis [m] (paper 0.1; released code 0.05).
    com_offset_range: tuple[float, float] = ranged((-0.1, 0.1), "any", ordered=True)
    payload: bool = True
    # Mass added to the trunk [kg]; the trunk must keep more than 10% of its mass (see relation_problems).
    payload_mass: tuple[float, float] = ranged((-1.0, 3.0), "any", ordered=True)
    friction: bool = True
    friction_range: tuple[float, float] = ranged((0.2, 2.75), ">= 0", ordered=True)
    # The drawn mu is the robot's: a contact gets (mu + ground_friction) / 2, PhysX's rule in the paper's
    # setup, so [0.2, 2.75] gives contact friction [0.6, 1.875] (docs/experiments/2026-12-16-friction-robot-ground-mean.md).
    ground_friction: float = ranged(1.0, ">= 0")
    # MuJoCo has no restitution: e_c = (e + ground_restitution) / 2 (PhysX's mean rule) becomes the
    # damping ratio zeta = -ln(e_c) / sqrt(pi^2 + ln(e_c)^2), floored at restitution_min_damping_ratio,
    # because e itself made resting contacts ring (docs/experiments/2026-12-14-restitution-damping-ratio.md).
    restitution: bool = True
    restitution_range: tuple[float, float] = ranged((0.0, 1.0), "[0, 1]", ordered=True)
    ground_restitution: float = ranged(0.0, "[0, 1]")
    restitution_min_damping_ratio: float = ranged(0.2, ">= 0")
    motor_strength: bool = True
    motor_strength_factor: tuple[float, float] = ranged((0.8, 1.2), "> 0", ordered=True)
    kp: bool = True
    kp_factor: tuple[float, float] = ranged((0.8, 1.2), "> 0", ordered=True)
    kd: bool = True
    kd_factor: tuple[float, float] = ranged((0.8, 1.2), "> 0", ordered=True)
    # System delay in physics steps (paper: [0, 3 dt]); the applied target lags by that many substeps
    # (at most the env's decimation, see EnvConfig.relation_problems).
    delay: bool = True
    delay_steps: tuple[int, int] = ranged((0, 3), ">= 0", ordered=True)
    # A trunk force uniform in the range per axis [N], drawn every interval and acting for the duration:
    # the released code's one-step disturbance every 8 policy steps, not a held force (the paper gives
    # only the range; docs/experiments/2026-12-15-external-force-one-step.md).
    external_force: bool = True
    external_force_range: tuple[float, float] = ranged((-30.0, 30.0), "any", ordered=True)
    external_force_interval_s: float = ranged(0.16, "> 0")
    external_force_duration_s: float = ranged(0.005, "> 0")
    push: bool = True
    push_interval_s: float = ranged(15.0, "> 0")
    push_velocity_xy: float = ranged(1.0, ">= 0")

    def relation_problems(self, prefix: str) -> list[str]:
        """A payload that would take the trunk below 10% of its mass (where the kernel clamps it)."""
        if not self.payload:
            return []
        factor = self.trunk_mass_factor[0] if self.trunk_mass else 1.0
        lightest = factor * go2.BASE_MASS + self.payload_mass[0]
        if lightest < 0.1 * go2.BASE_MASS:
            return [f"{prefix}payload_mass {self.payload_mass} would leave the trunk ({go2.BASE_MASS} kg x "
                    f"trunk_mass_factor {factor:g}) with {lightest:.2f} kg, below 10% of its mass: raise its minimum "
                    f"above {0.1 * go2.BASE_MASS - factor * go2.BASE_MASS:.2f} kg"]
        return []


def no_randomization() -> RandomizationConfig:
    """Every randomisation off (nominal robot, no disturbances)."""
    cfg = RandomizationConfig()
    for f in dataclasses.fields(cfg):
        if f.type in ("bool", bool):
            setattr(cfg, f.name, False)
    return cfg


def released_termination() -> TerminationConfig:
    """The released code's episodes: they end by time-out only (no trunk-contact or tilt ending;
    diverged worlds are still reset)."""
    return TerminationConfig(base_contact=False, max_tilt_rad=math.pi)


TERMINATIONS = {"paper": TerminationConfig, "released": released_termination}
"""Presets accepted by ``--termination``: ours (trunk contact or a tilt past 1 rad ends an episode,
see :class:`TerminationConfig`) and the released code's (time-out only)."""


def released_init_state() -> InitStateConfig:
    """The released code's spawn: an orientation uniform over all rotations (upside down too) and a
    base U(0, 0.2) m higher; it goes with the time-out-only termination (``--termination released``)."""
    return InitStateConfig(random_orientation=True, spawn_height_jitter=0.2)


SPAWNS = {"paper": InitStateConfig, "released": released_init_state}
"""Presets accepted by ``--spawn``: ours (upright at a uniform yaw) and the released code's (any
orientation, a little higher)."""


def released_randomization() -> RandomizationConfig:
    """The released Go2 code's milder ranges (its ``go2_config.py``), in place of the paper's table A2.

    Friction [0.2, 1.25], payload [-1, 2] kg, CoM +/-0.05 m, motor strength, Kp and Kd x[0.9, 1.1],
    pushes of 1 m/s every 15 s; restitution, delay and the external force off. Its config draws no
    trunk or link mass factors (only the payload), so those are off too.
    """
    return RandomizationConfig(
        trunk_mass=False,
        link_mass=False,
        com_offset_range=(-0.05, 0.05),
        payload_mass=(-1.0, 2.0),
        friction_range=(0.2, 1.25),
        restitution=False,
        motor_strength_factor=(0.9, 1.1),
        kp_factor=(0.9, 1.1),
        kd_factor=(0.9, 1.1),
        delay=False,
        external_force=False,
    )


RANDOMIZATIONS = {
    "paper": RandomizationConfig,
    "released": released_randomization,
    "none": no_randomization,
}
"""Presets accepted by ``--randomization`` and the functions building them."""


FootContact = Literal["prism", "surface"]
FOOT_CONTACTS: tuple[str, ...] = typing.get_args(FootContact)
Integrator = Literal["implicitfast", "implicit", "euler", "rk4", "discrete"]
"""MuJoCo-Warp's integrators (MuJoCo's names)."""
Cone = Literal["pyramidal", "elliptic"]


@dataclass
class SolverConfig:
    """MuJoCo-Warp solver sizing and options (per world)."""

    # Contacts are pooled over worlds (nconmax x N); constraint rows are per world, sized above the
    # peaks seen while robots fall (docs/experiments/2026-12-14-solver-buffer-sizes.md).
    nconmax: int = ranged(32, ">= 1")
    njmax: int = ranged(256, ">= 1")
    iterations: int = ranged(10, ">= 1")
    ls_iterations: int = ranged(20, ">= 1")
    integrator: Integrator = "implicitfast"
    cone: Cone = "pyramidal"
    # Contacts deeper than this many times the robot geom's bounding radius are clamped to that
    # depth (MuJoCo-Warp's heightfield collision now and then reports metre-deep contacts that
    # blow a world up; see kernels/contact_depth.py, docs/experiments/2026-12-14-diverged-worlds.md).
    # 0 turns the clamp off.
    contact_depth_limit: float = ranged(1.0, ">= 0")
    # How the foot spheres collide with a heightfield terrain (see kernels/foot_contact.py):
    # "prism" = MuJoCo-Warp's own collision (GJK/EPA per terrain prism, up to 4 contacts per foot),
    # "surface" = one contact per foot with the triangulated surface (two in a concave crease),
    # from this project's kernel, which learnt more slowly (docs/experiments/2026-12-18-foot-surface-contact.md).
    # No effect on a plane.
    foot_contact: FootContact = "prism"


CudaStream = Literal["blocking", "non_blocking"]
CUDA_STREAMS: tuple[str, ...] = typing.get_args(CudaStream)


@dataclass
class EnvConfig:
    """Go2 environment: N worlds, 50 Hz policy, 200 Hz physics."""

    num_envs: int = ranged(4096, ">= 1")
    seed: int = ranged(1, "[0, 2147483647]", "a 32-bit seed")
    sim_dt: float = ranged(0.005, "(0, 0.05]", "the physics step [s]")
    # Physics steps per policy step: even, since the state double-buffer swaps once per substep.
    decimation: int = ranged(4, ">= 2")
    episode_length_s: float = ranged(20.0, "> 0", "the episode length")
    action_scale: float = ranged(0.25, "> 0")
    action_clip: float = ranged(100.0, "> 0")
    kp: float = ranged(20.0, "> 0", "N m/rad")
    kd: float = ranged(0.5, "> 0", "N m s/rad")
    # The released code's control, not in the paper: the hip (abduction) actions scaled by 0.5 and
    # the joint target built from (1 - w) a_t + w a_{t-1} with w = 0.2 (see CONTROLS).
    hip_action_scale: float = ranged(1.0, "> 0", "1: the paper, 0.5: the released code")
    action_filter: float = ranged(0.0, "[0, 1)", "the weight of a_(t-1)")
    use_cuda_graph: bool = True
    # The CUDA stream that Warp and torch share (see slr_warp/envs/device.py): "blocking" = Warp's
    # own stream (it synchronises with the legacy default stream), "non_blocking" = a stream made
    # by torch, which does not. Warp frees an array's memory on the legacy default stream, so on
    # the non-blocking stream an array must outlive the queued work that reads it (the env keeps
    # its arrays for its lifetime). No effect on CPU.
    cuda_stream: CudaStream = "blocking"
    # Privileged terrain height scan around the base (17 x 11 points) for baselines' critics.
    height_scan: bool = False
    # Leg geoms that collide with nothing (groups "hips", "thighs", "calves" or geom names of
    # assets/go2/go2.xml): fewer robot-terrain pairs in MuJoCo-Warp's narrowphase. Every geom
    # collides by default, as in the paper's simulator.
    non_colliding_geoms: tuple[str, ...] = checked((), lambda names: _geom_problem(names))
    commands: CommandConfig = field(default_factory=CommandConfig)
    observations: ObservationConfig = field(default_factory=ObservationConfig)
    termination: TerminationConfig = field(default_factory=TerminationConfig)
    init_state: InitStateConfig = field(default_factory=InitStateConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    rewards: RewardConfig = field(default_factory=paper_rewards)
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)

    def relation_problems(self, prefix: str) -> list[str]:
        """Relations between fields of different sections that a run needs."""
        r, p = self.randomization, prefix
        if self.decimation % 2:
            return [f"{p}decimation must be even: the state double-buffer swaps once per substep, got {self.decimation}"]
        if self.action_filter > 0.0 and self.observations.clip < self.action_clip:
            return [f"the action filter reads a_(t-1) from the observation: {p}observations.clip "
                    f"({self.observations.clip}) must be >= {p}action_clip ({self.action_clip})"]
        if self.init_state.random_orientation and self.termination.max_tilt_rad < math.pi:
            share = (1.0 + math.cos(self.termination.max_tilt_rad)) / 2.0
            return [f"a random initial orientation tilts {share:.0%} of the robots past {p}termination.max_tilt_rad "
                    f"({self.termination.max_tilt_rad:g}), which ends their episodes at once: use --termination "
                    "released (or raise max_tilt_rad to pi)"]
        if r.delay_steps[1] > self.decimation:
            return [f"{p}randomization.delay_steps {r.delay_steps} must lie in [0, decimation={self.decimation}]"]
        if r.external_force_duration_s > max(r.external_force_interval_s, self.sim_dt):
            return [f"{p}randomization.external_force_duration_s {r.external_force_duration_s} must be at most "
                    f"external_force_interval_s ({r.external_force_interval_s}); it is rounded to whole physics "
                    f"steps of {self.sim_dt} s"]
        return []

    @property
    def policy_dt(self) -> float:
        """Control period in seconds (sim_dt * decimation)."""
        return self.sim_dt * self.decimation

    @property
    def max_episode_steps(self) -> int:
        """Episode length in policy steps."""
        return int(math.ceil(self.episode_length_s / self.policy_dt))


CONTROLS: dict[str, dict[str, float]] = {
    "paper": {"kp": 20.0, "kd": 0.5, "hip_action_scale": 1.0, "action_filter": 0.0},
    "released": {"kp": 40.0, "kd": 1.0, "hip_action_scale": 0.5, "action_filter": 0.2},
}
"""Joint control presets (EnvConfig fields): the paper's PD gains, or the released code's gains,
hip action scale and action filter."""


def go2_env(num_envs: int = 4096, seed: int = 1) -> EnvConfig:
    """The training environment with the paper's defaults."""
    return EnvConfig(num_envs=num_envs, seed=seed)


def go2_eval_env(cfg: EnvConfig) -> EnvConfig:
    """An evaluation copy of ``cfg``: no observation noise, no domain randomisation, no pushes or
    external forces, no initial-pose randomisation; a trunk contact ends an episode (a fall).

    The observation layout is the same as in training (the encoder's input contract).
    """
    out = dataclasses.replace(
        cfg,
        observations=dataclasses.replace(cfg.observations, add_noise=False),
        randomization=no_randomization(),
        init_state=dataclasses.replace(
            cfg.init_state, joint_pos_factor=(1.0, 1.0), xy_offset=0.0, base_lin_vel=0.0, base_ang_vel=0.0,
            randomize_yaw=False, random_orientation=False, spawn_height_jitter=0.0,
        ),
        termination=dataclasses.replace(cfg.termination, base_contact=True),
        commands=dataclasses.replace(cfg.commands, curriculum=False),
    )
    return out


def _geom_problem(names: tuple[str, ...]) -> str | None:
    try:
        go2.leg_geoms(names)
    except ValueError as exc:
        return str(exc)
    return None


def validate(cfg: EnvConfig) -> None:
    """Raise ValueError with the first reason why ``cfg`` cannot run (its declared ranges and
    relations, :func:`slr_warp.config_fields.config_problems`)."""
    problems = config_problems(cfg)
    if problems:
        raise ValueError(problems[0])
