"""Domain randomisation kernels (paper table A2).

Two groups, each one launch (the actuation drawn at resets, Kp, Kd, motor strength and delay,
is the PD control's: ``kernels/pd_control.py``):

- model properties per env (trunk and link masses with their inertias, trunk CoM offset, payload,
  friction of every robot shape) from the nominal values, launched when the model is (re)sampled;
  the caller then notifies the solver. ``restitution_kernel`` writes the MuJoCo contact damping
  ratio that stands in for restitution afterwards;
- perturbations on intervals (velocity pushes, external trunk forces).

Random draws come from ``random_streams``: one stream per draw site, call and env, so the same
seed gives the same draws.
"""

from __future__ import annotations

import warp as wp

from .random_streams import SITE_FORCE, SITE_MODEL, SITE_PUSH, stream_seed


@wp.kernel
def randomize_model_kernel(
    nominal_mass: wp.array[float],
    nominal_com: wp.array[wp.vec3],
    nominal_inertia: wp.array[wp.mat33],
    nominal_mu: wp.array[float],
    body_stride: int,
    shape_stride: int,
    base_body: int,
    flags: wp.vec4i,
    trunk_mass_factor: wp.vec2,
    link_mass_factor: wp.vec2,
    com_offset: wp.vec2,
    payload_mass: wp.vec2,
    friction_enabled: int,
    friction_range: wp.vec2,
    ground_friction: float,
    restitution_enabled: int,
    restitution_range: wp.vec2,
    seed: int,
    counter: int,
    # outputs
    body_mass: wp.array[float],
    body_inv_mass: wp.array[float],
    body_com: wp.array[wp.vec3],
    body_inertia: wp.array[wp.mat33],
    body_inv_inertia: wp.array[wp.mat33],
    shape_mu: wp.array[float],
    env_friction: wp.array[float],
    env_restitution: wp.array[float],
    env_payload: wp.array[float],
    env_com_offset: wp.array[wp.vec3],
):
    """Resample one env's model properties; launch dim num_envs.

    ``flags`` = (trunk mass, link masses, CoM offset, payload) switches. Every body's inertia is
    scaled with its mass (same shape, new density). The trunk gets ``factor * m + payload``
    (clamped to stay positive) and a CoM offset [m]. Every robot shape of the env gets the contact
    friction (mu + ground_friction) / 2 of the sampled coefficient mu and the ground's (PhysX's
    default combine rule, under which the paper's range was drawn; the caller makes the ground
    frictionless so that MuJoCo's larger-of-two rule picks this value). Outputs per env: friction
    (the sampled mu), restitution, payload [kg], CoM offset [m] (the privileged quantities); arrays
    of the model (body_*, shape_mu) are per model entry.
    """
    env = wp.tid()
    rng = wp.rand_init(stream_seed(seed, counter, SITE_MODEL), env)
    payload = float(0.0)
    if flags[3] != 0:
        payload = wp.randf(rng, payload_mass[0], payload_mass[1])
    offset = wp.vec3(0.0, 0.0, 0.0)
    if flags[2] != 0:
        offset = wp.vec3(
            wp.randf(rng, com_offset[0], com_offset[1]),
            wp.randf(rng, com_offset[0], com_offset[1]),
            wp.randf(rng, com_offset[0], com_offset[1]),
        )
    for local in range(body_stride):
        b = env * body_stride + local
        m0 = nominal_mass[local]
        factor = float(1.0)
        m = m0
        if local == base_body:
            if flags[0] != 0:
                factor = wp.randf(rng, trunk_mass_factor[0], trunk_mass_factor[1])
            m = wp.max(factor * m0 + payload, 0.1 * m0)
            body_com[b] = nominal_com[local] + offset
        else:
            if flags[1] != 0:
                factor = wp.randf(rng, link_mass_factor[0], link_mass_factor[1])
            m = factor * m0
            body_com[b] = nominal_com[local]
        inertia = nominal_inertia[local] * (m / m0)
        body_mass[b] = m
        body_inv_mass[b] = 1.0 / m
        body_inertia[b] = inertia
        body_inv_inertia[b] = wp.inverse(inertia)
    mu = float(-1.0)
    if friction_enabled != 0:
        mu = wp.randf(rng, friction_range[0], friction_range[1])
    for local in range(shape_stride):
        s = env * shape_stride + local
        if mu >= 0.0:
            shape_mu[s] = 0.5 * (mu + ground_friction)
        else:
            shape_mu[s] = nominal_mu[local]
    e = float(0.0)
    if restitution_enabled != 0:
        e = wp.randf(rng, restitution_range[0], restitution_range[1])
    env_friction[env] = mu
    env_restitution[env] = e
    env_payload[env] = payload
    env_com_offset[env] = offset


@wp.kernel
def restitution_kernel(
    env_restitution: wp.array[float],
    ground_restitution: float,
    min_damping_ratio: float,
    # outputs
    geom_solref: wp.array2d[wp.vec2],
):
    """Contact damping ratio standing in for a restitution coefficient; launch (num_envs, ngeom).

    A contact's restitution is the mean of the robot's drawn e and the ground's (PhysX's default
    combine rule, under which the paper's ranges were drawn): e_c = (e + e_ground) / 2. A damped
    contact spring bounces back with e_c = exp(-zeta pi / sqrt(1 - zeta^2)), so
    zeta = -ln e_c / sqrt(pi^2 + ln^2 e_c) (e_c = 0 -> zeta = 1, critically damped, MuJoCo's
    default). The time constant (first entry) is kept.
    """
    env, g = wp.tid()
    e = 0.5 * (env_restitution[env] + ground_restitution)
    zeta = float(1.0)
    if e > 1.0e-6:
        l = wp.log(e)
        zeta = -l / wp.sqrt(wp.pi * wp.pi + l * l)
    zeta = wp.max(zeta, min_damping_ratio)
    ref = geom_solref[env, g]
    geom_solref[env, g] = wp.vec2(ref[0], zeta)


@wp.kernel
def perturbation_kernel(
    episode_step: wp.array[wp.int32],
    dof_stride: int,
    push_enabled: int,
    push_interval: int,
    push_velocity_xy: float,
    force_enabled: int,
    force_interval: int,
    force_range: wp.vec2,
    force_substeps: int,
    substeps_per_step: int,
    seed: int,
    step_counter: wp.array[int],
    # outputs
    joint_qd: wp.array[float],
    external_force: wp.array[wp.vec3],
    external_force_left: wp.array[wp.int32],
):
    """Velocity pushes and external trunk forces on their intervals; launch dim num_envs.

    Every ``push_interval`` policy steps of an episode the base gets a new planar velocity
    uniform in +/- ``push_velocity_xy`` [m/s]. An external force [N, world frame, at the trunk
    CoM], uniform in ``force_range`` per axis, is drawn at the start of an episode and every
    ``force_interval`` steps; it acts for the next ``force_substeps`` physics substeps and is then
    gone until the next draw: ``external_force_left`` (what is left of them) drops by the
    ``substeps_per_step`` substeps just simulated before a new draw (the PD kernel reads it).
    """
    env = wp.tid()
    step = episode_step[env]
    if push_enabled != 0 and step > 0 and step % push_interval == 0:
        rng = wp.rand_init(stream_seed(seed, step_counter[0], SITE_PUSH), env)
        joint_qd[env * dof_stride + 0] = wp.randf(rng, -push_velocity_xy, push_velocity_xy)
        joint_qd[env * dof_stride + 1] = wp.randf(rng, -push_velocity_xy, push_velocity_xy)
    external_force_left[env] = wp.max(external_force_left[env] - substeps_per_step, 0)
    if force_enabled == 0:
        external_force[env] = wp.vec3(0.0, 0.0, 0.0)
        external_force_left[env] = 0
    elif step % force_interval == 0:
        external_force_left[env] = force_substeps
        rng = wp.rand_init(stream_seed(seed, step_counter[0], SITE_FORCE), env)
        external_force[env] = wp.vec3(
            wp.randf(rng, force_range[0], force_range[1]),
            wp.randf(rng, force_range[0], force_range[1]),
            wp.randf(rng, force_range[0], force_range[1]),
        )
