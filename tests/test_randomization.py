"""Domain randomisation: ranges and coverage, reset-only resampling, seeds, dynamics, configs."""

import dataclasses

import numpy as np
import pytest
import torch
import warp as wp

from slr_warp.envs.config import RandomizationConfig, go2_env, go2_eval_env, no_randomization, released_randomization
from slr_warp.envs.go2_env import Go2Env
from slr_warp.envs.observations import observation_scales
from slr_warp.kernels import randomization as dr_k
from slr_warp.robots import go2

N = 48


def build(num_envs=N, seed=5, randomization=None, **changes):
    cfg = go2_env(num_envs=num_envs, seed=seed)
    if randomization is not None:
        cfg = dataclasses.replace(cfg, randomization=randomization)
    cfg = dataclasses.replace(cfg, use_cuda_graph=False, **changes)
    return Go2Env(cfg, device="cpu")


@pytest.fixture(scope="module")
def env():
    return build()


def covers(values, lo, hi, frac=0.15):
    values = np.asarray(values)
    return values.min() >= lo - 1e-6 and values.max() <= hi + 1e-6 and \
        values.min() < lo + frac * (hi - lo) and values.max() > hi - frac * (hi - lo)


def test_model_samples_in_range_and_reach_the_solver(env):
    r = env.cfg.randomization
    lay = env.layout
    friction = env.randomizer.friction.numpy()
    assert covers(friction, *r.friction_range)
    payload = env.randomizer.payload.numpy()
    assert covers(payload, *r.payload_mass)
    com = env.randomizer.com_offset.numpy()
    assert covers(com.ravel(), *r.com_offset_range)
    assert covers(env.randomizer.restitution.numpy(), *r.restitution_range)

    mass = env.model.body_mass.numpy().reshape(N, lay.body_stride)
    nominal = env.randomizer.nominal_mass.numpy()
    trunk = (mass[:, lay.base_body] - payload) / nominal[lay.base_body]
    assert covers(trunk, *r.trunk_mass_factor, frac=0.25)
    links = np.delete(mass / nominal, lay.base_body, axis=1)
    assert covers(links.ravel(), *r.link_mass_factor)
    assert len(np.unique(links.round(6))) > 0.9 * links.size  # independent per link and env
    inertia = env.model.body_inertia.numpy().reshape(N, lay.body_stride, 3, 3)
    nominal_inertia = env.randomizer.nominal_inertia.numpy()
    # every body's inertia scales with its drawn mass (the trunk's with its payload too)
    np.testing.assert_allclose(inertia, nominal_inertia[None] * (mass / nominal)[:, :, None, None], rtol=1e-5,
                               atol=1e-9)
    # the inverses Newton integrates with follow the drawn mass and inertia of every body
    inv_mass = env.model.body_inv_mass.numpy().reshape(N, lay.body_stride)
    np.testing.assert_allclose(inv_mass, 1.0 / mass, rtol=1e-5)
    inv_inertia = env.model.body_inv_inertia.numpy().reshape(N, lay.body_stride, 3, 3)
    np.testing.assert_allclose(inv_inertia, np.linalg.inv(inertia.astype(np.float64)), rtol=1e-4, atol=1e-6)
    com_model = env.model.body_com.numpy().reshape(N, lay.body_stride, 3)
    nominal_com = env.randomizer.nominal_com.numpy()
    np.testing.assert_allclose(com_model[:, lay.base_body], nominal_com[lay.base_body] + com, atol=1e-6)
    # only the trunk's centre of mass moves
    np.testing.assert_array_equal(np.delete(com_model, lay.base_body, axis=1),
                                  np.broadcast_to(np.delete(nominal_com, lay.base_body, axis=0), (N, lay.body_stride - 1, 3)))

    # every robot shape of env i has the robot-ground mean of friction_i and the ground's 1.0
    # (hand-worked: a drawn 0.2 gives 0.6, 2.75 gives 1.875); the ground is frictionless so that
    # MuJoCo's larger-of-two rule picks the robot shape's value
    assert r.ground_friction == 1.0
    contact = 0.5 * (friction + 1.0)
    mu = env.model.shape_material_mu.numpy()
    robot_mu = mu[: N * lay.shape_stride].reshape(N, lay.shape_stride)
    np.testing.assert_allclose(robot_mu, np.repeat(contact[:, None], lay.shape_stride, axis=1), rtol=1e-6)
    assert robot_mu.min() >= 0.6 - 1e-6 and robot_mu.max() <= 1.875 + 1e-6
    assert np.all(mu[N * lay.shape_stride:] == 0.0)
    # the MuJoCo-Warp model of each world got them too
    geom_friction = env.solver.mjw_model.geom_friction.numpy()[:, :, 0]
    foot_geoms = np.nonzero(env.solver.mjc_geom_to_newton_shape.numpy()[0] == lay.foot_shapes[0])[0]
    np.testing.assert_allclose(geom_friction[:, foot_geoms[0]], contact, rtol=1e-5)
    body_mass_mjw = env.solver.mjw_model.body_mass.numpy()
    np.testing.assert_allclose(body_mass_mjw.sum(axis=1), mass.sum(axis=1), rtol=1e-4)


def test_released_preset_draws_the_released_ranges_and_keeps_link_masses_nominal():
    env = build(randomization=released_randomization())
    lay = env.layout
    assert covers(env.randomizer.friction.numpy(), 0.2, 1.25)
    payload = env.randomizer.payload.numpy()
    assert covers(payload, -1.0, 2.0)
    assert covers(env.randomizer.com_offset.numpy().ravel(), -0.05, 0.05)
    mass = env.model.body_mass.numpy().reshape(N, lay.body_stride)
    nominal = env.randomizer.nominal_mass.numpy()
    expected = np.repeat(nominal[None], N, axis=0)
    expected[:, lay.base_body] += payload  # the payload is the only mass change
    np.testing.assert_allclose(mass, expected, rtol=1e-6, atol=1e-6)
    assert covers(env.pd_control.kp.numpy().ravel() / go2.KP, 0.9, 1.1)
    assert covers(env.pd_control.kd.numpy().ravel() / go2.KD, 0.9, 1.1)
    assert covers(env.pd_control.motor_strength.numpy().ravel(), 0.9, 1.1)
    assert np.all(env.pd_control.delay.numpy() == 0)
    r = env.cfg.randomization
    assert not (r.restitution or r.external_force or r.delay) and r.push


def test_restitution_sets_contact_damping_ratio(env):
    r = env.cfg.randomization
    e = 0.5 * (env.randomizer.restitution.numpy().astype(np.float64) + r.ground_restitution)
    zeta = np.where(e > 1e-6, -np.log(np.maximum(e, 1e-12)) / np.sqrt(np.pi**2 + np.log(np.maximum(e, 1e-12)) ** 2), 1.0)
    zeta = np.maximum(zeta, env.cfg.randomization.restitution_min_damping_ratio)
    solref = env.solver.mjw_model.geom_solref.numpy()
    np.testing.assert_allclose(solref[:, :, 1], np.repeat(zeta[:, None], solref.shape[1], axis=1), rtol=1e-4)
    # hand-worked: robot e = 1.0 on a ground of e = 0 -> e_c = 0.5, ln e_c = -0.6931,
    # zeta = 0.6931 / sqrt(9.8696 + 0.4805) = 0.2155
    out = wp.array(np.array([[[0.02, 1.0]]], np.float32), dtype=wp.vec2)
    wp.launch(dr_k.restitution_kernel, dim=(1, 1), inputs=[wp.array([1.0], dtype=float), 0.0, 0.05], outputs=[out])
    assert out.numpy()[0, 0, 1] == pytest.approx(0.2155, abs=1e-4)
    assert out.numpy()[0, 0, 0] == pytest.approx(0.02)
    # the floor: e_c = 0.9 would give zeta = 0.0335 < 0.05
    wp.launch(dr_k.restitution_kernel, dim=(1, 1), inputs=[wp.array([0.8], dtype=float), 1.0, 0.05], outputs=[out])
    assert out.numpy()[0, 0, 1] == pytest.approx(0.05)


def test_actuation_samples_in_range_and_only_reset_envs_resample(env):
    r = env.cfg.randomization
    kp = env.pd_control.kp.numpy().copy()
    kd = env.pd_control.kd.numpy().copy()
    strength = env.pd_control.motor_strength.numpy().copy()
    delay = env.pd_control.delay.numpy().copy()
    assert covers(kp.ravel() / go2.KP, *r.kp_factor)
    assert covers(kd.ravel() / go2.KD, *r.kd_factor)
    assert covers(strength.ravel(), *r.motor_strength_factor)
    assert set(np.unique(delay)) == set(range(r.delay_steps[0], r.delay_steps[1] + 1))
    mask = np.zeros(N, bool)
    mask[::3] = True
    env.step(torch.full((N, 12), 0.5))  # targets away from the default pose
    env.reset(torch.as_tensor(mask))
    kp2, kd2, s2 = env.pd_control.kp.numpy(), env.pd_control.kd.numpy(), env.pd_control.motor_strength.numpy()
    np.testing.assert_array_equal(kp2[~mask], kp[~mask])
    np.testing.assert_array_equal(kd2[~mask], kd[~mask])
    np.testing.assert_array_equal(s2[~mask], strength[~mask])
    assert np.all(kp2[mask] != kp[mask])
    # the reset worlds' previous PD targets start at the default pose, the others keep theirs
    prev, default = env.pd_control.joint_targets_prev.numpy(), env.pd_control.default_joint_pos.numpy()
    np.testing.assert_allclose(prev[mask], np.tile(default, (mask.sum(), 1)), atol=1e-6)
    assert np.all(np.abs(prev[~mask] - default) > 0.01)


def test_configured_pd_gains_are_the_nominal_that_the_factors_scale():
    plain = build(num_envs=8, randomization=no_randomization(), kp=40.0, kd=1.0)
    np.testing.assert_array_equal(plain.pd_control.kp.numpy(), np.full((8, 12), 40.0, np.float32))
    np.testing.assert_array_equal(plain.pd_control.kd.numpy(), np.full((8, 12), 1.0, np.float32))
    drawn = build(kp=40.0, kd=1.0)
    r = drawn.cfg.randomization
    assert covers(drawn.pd_control.kp.numpy().ravel() / 40.0, *r.kp_factor)
    assert covers(drawn.pd_control.kd.numpy().ravel() / 1.0, *r.kd_factor)
    with pytest.raises(ValueError, match=r"kd \(N m s/rad\) must be > 0, got 0.0"):
        build(num_envs=2, kd=0.0)


def test_same_seed_same_draws_other_seed_other_draws():
    a, b, c = (build(num_envs=4, seed=s) for s in (9, 9, 10))
    for name in ("friction", "payload", "restitution"):
        x, y, z = (getattr(e.randomizer, name).numpy() for e in (a, b, c))
        np.testing.assert_array_equal(x, y)
        assert not np.allclose(x, z)
    np.testing.assert_array_equal(a.pd_control.kp.numpy(), b.pd_control.kp.numpy())
    assert not np.allclose(a.pd_control.kp.numpy(), c.pd_control.kp.numpy())


def test_heavier_payload_stands_lower():
    heights = {}
    for payload in (0.0, 3.0):
        r = dataclasses.replace(no_randomization(), payload=True, payload_mass=(payload, payload))
        env = build(num_envs=2, randomization=r, init_state=go2_eval_env(go2_env()).init_state,
                    observations=go2_eval_env(go2_env()).observations)
        env.reset()
        for _ in range(75):
            env.step(torch.zeros(2, 12))
        heights[payload] = env.base_pos.numpy()[:, 2].mean()
    assert heights[3.0] < heights[0.0] - 0.005


def perturb(step, push=1, force=1, counter=0, interval=5, n=64, substeps=2, force_interval=None, left=11,
            substeps_per_step=4):
    joint_qd = wp.zeros(n * 18, dtype=float)
    external = wp.array(np.full((n, 3), 99.0, np.float32), dtype=wp.vec3)
    left = wp.array(np.full(n, left, np.int32), dtype=wp.int32)
    wp.launch(dr_k.perturbation_kernel, dim=n,
              inputs=[wp.array(np.full(n, step, np.int32), dtype=wp.int32), 18, push, interval, 1.0, force,
                      interval if force_interval is None else force_interval,
                      wp.vec2(-30.0, 30.0), substeps, substeps_per_step, 3, wp.array([counter], dtype=int)],
              outputs=[joint_qd, external, left])
    return joint_qd.numpy().reshape(n, 18), external.numpy(), left.numpy()


def test_a_payload_lighter_than_the_trunk_leaves_a_tenth_of_its_mass():
    # two bodies: a 10 kg trunk and a 1 kg link; trunk factor 1, payload -20 kg -> clamped at 1 kg
    n, stride = 3, 2
    inertia0 = np.stack([np.diag([0.4, 0.8, 1.0]), np.diag([0.01, 0.02, 0.03])]).astype(np.float32)
    out = dict(mass=wp.zeros(n * stride), inv_mass=wp.zeros(n * stride), com=wp.zeros(n * stride, dtype=wp.vec3),
               inertia=wp.zeros(n * stride, dtype=wp.mat33), inv_inertia=wp.zeros(n * stride, dtype=wp.mat33),
               mu=wp.zeros(n), friction=wp.zeros(n), restitution=wp.zeros(n), payload=wp.zeros(n),
               offset=wp.zeros(n, dtype=wp.vec3))
    wp.launch(dr_k.randomize_model_kernel, dim=n, inputs=[
        wp.array([10.0, 1.0], dtype=float), wp.array(np.zeros((2, 3), np.float32), dtype=wp.vec3),
        wp.array(inertia0, dtype=wp.mat33), wp.array([0.8], dtype=float), stride, 1, 0, wp.vec4i(1, 0, 0, 1),
        wp.vec2(1.0, 1.0), wp.vec2(1.0, 1.0), wp.vec2(0.0, 0.0), wp.vec2(-20.0, -20.0),
        0, wp.vec2(1.0, 1.0), 1.0, 0, wp.vec2(0.0, 0.0), 7, 0,
    ], outputs=list(out.values()), device="cpu")
    mass = out["mass"].numpy().reshape(n, stride)
    np.testing.assert_allclose(mass, [[1.0, 1.0]] * n)  # max(1 * 10 - 20, 0.1 * 10); the link keeps 1 kg
    inertia = out["inertia"].numpy().reshape(n, stride, 3, 3)
    np.testing.assert_allclose(inertia[:, 0], np.broadcast_to(inertia0[0] * 0.1, (n, 3, 3)), rtol=1e-6)
    np.testing.assert_allclose(out["inv_mass"].numpy(), 1.0)
    np.testing.assert_allclose(out["payload"].numpy(), -20.0)
    np.testing.assert_allclose(out["mu"].numpy(), 0.8)  # friction off: the nominal coefficient


def test_pushes_and_forces_only_on_their_interval():
    qd, f, left = perturb(step=5)
    assert covers(qd[:, :2].ravel(), -1.0, 1.0, frac=0.2) and np.all(qd[:, 2:] == 0)
    assert covers(f.ravel(), -30.0, 30.0, frac=0.2) and np.all(left == 2)  # drawn: acts for 2 substeps
    qd, f, left = perturb(step=6)
    assert np.all(qd == 0) and np.all(f == 99.0) and np.all(left == 7)  # not due: 11 less the 4 substeps just run
    qd, f, left = perturb(step=0)
    assert np.all(qd == 0) and not np.any(f == 99.0) and np.all(left == 2)  # episode start: drawn, no push
    qd, f, left = perturb(step=5, push=0, force=0)
    assert np.all(qd == 0) and np.all(f == 0.0) and np.all(left == 0)
    # each disturbance keeps its own interval: pushes every 5 steps, forces every 3
    qd, f, left = perturb(step=10, force_interval=3)
    assert covers(qd[:, :2].ravel(), -1.0, 1.0, frac=0.2) and np.all(f == 99.0) and np.all(left == 7)
    _, _, left = perturb(step=6, left=3)
    assert np.all(left == 0)  # used up within the step just run
    qd, f, left = perturb(step=9, force_interval=3)
    assert np.all(qd == 0) and covers(f.ravel(), -30.0, 30.0, frac=0.2) and np.all(left == 2)


def test_env_applies_the_disturbance_for_one_physics_step_every_interval():
    # paper-default interval 0.16 s = 8 policy steps, duration one 5 ms physics step
    r = dataclasses.replace(no_randomization(), external_force=True)
    env = build(num_envs=4, randomization=r)
    env.reset()
    lefts, forces = [], []
    for _ in range(17):
        env.step(torch.zeros(4, 12))
        lefts.append(env.randomizer.external_force_left.numpy().copy())
        forces.append(env.randomizer.external_force.numpy().copy())
    steps = env.episodes.episode_step.numpy()
    assert np.all(steps == 17), "no env may have been reset in this test"
    lefts, forces = np.array(lefts), np.array(forces)
    # after step k (episode_step k + 1) a force is drawn when k + 1 is a multiple of 8
    drawn = [k for k in range(17) if (k + 1) % 8 == 0]
    assert drawn == [7, 15]
    for k in range(17):
        assert np.all(lefts[k] == (1 if k in drawn else 0)), k
    assert not np.allclose(forces[7], forces[15]) and np.all(np.abs(forces) <= 30.0)
    # the one substep after a draw uses it up
    assert np.all(lefts[8] == 0)


def test_evaluation_config_turns_everything_off_and_keeps_the_layout():
    train = go2_env()
    ev = go2_eval_env(train)
    flags = [f.name for f in dataclasses.fields(RandomizationConfig) if f.type in ("bool", bool)]
    assert flags and all(getattr(train.randomization, name) for name in flags)
    assert not any(getattr(ev.randomization, name) for name in flags)
    assert not ev.observations.add_noise and train.observations.add_noise
    assert ev.init_state.joint_pos_factor == (1.0, 1.0)
    no_trunk = dataclasses.replace(train, termination=dataclasses.replace(train.termination, base_contact=False))
    assert go2_eval_env(no_trunk).termination.base_contact  # in evaluation a trunk contact is a fall
    assert ev.init_state.base_lin_vel == 0.0 and ev.init_state.base_ang_vel == 0.0
    np.testing.assert_array_equal(observation_scales(train)[0], observation_scales(ev)[0])
    assert ev.observations.history_length == train.observations.history_length
    assert (ev.sim_dt, ev.decimation, ev.action_scale) == (train.sim_dt, train.decimation, train.action_scale)


def test_bad_randomization_ranges_are_rejected():
    bad = dataclasses.replace(go2_env(num_envs=2), randomization=dataclasses.replace(
        RandomizationConfig(), friction_range=(2.0, 1.0)))
    with pytest.raises(ValueError, match="friction_range"):
        Go2Env(bad, "cpu")
    bad = dataclasses.replace(go2_env(num_envs=2), randomization=dataclasses.replace(
        RandomizationConfig(), delay_steps=(0, 9)))
    with pytest.raises(ValueError, match="delay_steps"):
        Go2Env(bad, "cpu")
    bad = dataclasses.replace(go2_env(num_envs=2), randomization=dataclasses.replace(
        RandomizationConfig(), external_force_duration_s=0.5))  # longer than its 0.16 s interval
    with pytest.raises(ValueError, match="external_force_duration_s"):
        Go2Env(bad, "cpu")
