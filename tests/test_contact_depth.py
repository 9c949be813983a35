"""Contact depth clamp: the kernel against NumPy, and an env whose robot is pushed into the ground."""

import dataclasses

import numpy as np
import pytest
import torch
import warp as wp

from slr_warp.envs.config import SolverConfig, go2_env, go2_eval_env
from slr_warp.envs.go2_env import Go2Env
from slr_warp.kernels.contact_depth import clamp_contact_depth_kernel


def test_clamp_kernel_matches_numpy():
    rng = np.random.default_rng(4)
    ngeom, ncon, used = 7, 40, 31
    max_depth = rng.uniform(0.02, 0.3, ngeom).astype(np.float32)
    max_depth[0] = 1.0e6  # the terrain sets no limit
    geom = np.stack([np.zeros(ncon, np.int32), rng.integers(1, ngeom, ncon).astype(np.int32)], axis=1)
    geom[::5] = geom[::5, ::-1]  # either side of the pair may be the terrain
    dist = rng.uniform(-1.0, 0.01, ncon).astype(np.float32)
    dist_wp = wp.array(dist, dtype=float)
    count = wp.array([3], dtype=int)  # accumulates onto what was there
    wp.launch(clamp_contact_depth_kernel, dim=ncon,
              inputs=[wp.array([used], dtype=int), wp.array(geom, dtype=wp.vec2i), wp.array(max_depth, dtype=float)],
              outputs=[dist_wp, count])
    limit = np.minimum(max_depth[geom[:, 0]], max_depth[geom[:, 1]])
    expected = dist.copy()
    deep = (dist < -limit) & (np.arange(ncon) < used)
    expected[deep] = -limit[deep]
    assert 0 < deep.sum() < used
    np.testing.assert_array_equal(dist_wp.numpy(), expected)
    assert count.numpy()[0] == 3 + deep.sum()


def _sunk_env(limit: float) -> Go2Env:
    """Two standing worlds; world 0's base is put 0.15 m above the ground, its feet ~0.13 m under it."""
    cfg = go2_eval_env(go2_env(num_envs=2, seed=3))
    cfg = dataclasses.replace(cfg, solver=dataclasses.replace(SolverConfig(), contact_depth_limit=limit))
    env = Go2Env(cfg, device="cpu")
    env.reset()
    q = env.state_0.joint_q.numpy().reshape(2, -1)
    q[0, 2] = 0.15
    wp.copy(env.state_0.joint_q, wp.array(q.ravel(), dtype=float))
    env.step(torch.zeros(2, 12))
    return env


def _contacts(env):
    d = env.solver.mjw_data
    k = int(d.nacon.numpy()[0])
    return d.contact.geom.numpy()[:k], d.contact.dist.numpy()[:k]


def test_deep_contacts_are_clamped_only_in_the_env_that_asks():
    factor = SolverConfig().contact_depth_limit
    limited, unlimited = _sunk_env(factor), _sunk_env(0.0)  # both in one process: the clamp is per model
    # reference limit: factor x the robot geom's bounding radius; the ground (world body) sets none
    mj = limited.solver.mj_model
    robot_limit = factor * np.where(np.asarray(mj.geom_bodyid) == 0, np.inf, np.asarray(mj.geom_rbound))
    is_foot = np.asarray(mj.geom_type) == 2  # the four foot spheres
    assert np.allclose(np.asarray(mj.geom_size)[is_foot, 0], 0.022)

    geom, dist = _contacts(unlimited)
    limit = np.minimum(robot_limit[geom[:, 0]], robot_limit[geom[:, 1]])
    assert (dist < -limit - 0.02).any(), "the sunk robot should make contacts deeper than the limit"
    assert unlimited.clamped_contacts() == 0

    geom, dist = _contacts(limited)
    limit = np.minimum(robot_limit[geom[:, 0]], robot_limit[geom[:, 1]])
    assert limited.clamped_contacts() > 0
    assert (dist >= -limit - 1e-6).all()
    feet = is_foot[geom[:, 0]] | is_foot[geom[:, 1]]
    np.testing.assert_allclose(dist[feet].min(), -factor * 0.022, atol=1e-6)  # the sunk feet sit at their limit
    # a clamped contact still pushes out: world 0 rises, at a bounded speed
    vz = limited.state_0.joint_qd.numpy().reshape(2, -1)[0, 2]
    assert 0.0 < vz < 2.0


def test_negative_limit_is_a_clear_error():
    cfg = dataclasses.replace(go2_env(num_envs=1), solver=dataclasses.replace(SolverConfig(), contact_depth_limit=-1.0))
    with pytest.raises(ValueError, match="contact_depth_limit"):
        Go2Env(cfg, device="cpu")
