"""Foot-sphere surface contact: the kernel against NumPy and MuJoCo, and in the env against a plane."""

import dataclasses
import json

import mujoco
import numpy as np
import pytest
import torch
import warp as wp

from slr_warp.envs.config import go2_eval_env
from slr_warp.envs.factory import make_env
from slr_warp.kernels.foot_contact import (
    closest_point_on_triangle,
    sphere_hfield_contact,
    sphere_hfield_crease_contact,
)
from slr_warp.runners.config import train_config


@wp.kernel
def _closest_kernel(p: wp.array[wp.vec3], tri: wp.array2d[wp.vec3], out: wp.array[wp.vec3]):
    i = wp.tid()
    out[i] = closest_point_on_triangle(p[i], tri[i, 0], tri[i, 1], tri[i, 2])


@wp.kernel
def _sphere_kernel(q: wp.array[wp.vec3], radius: float, reach: float, data: wp.array[float], nrow: int, ncol: int,
                   size: wp.vec4, found: wp.array[int], dist: wp.array[float], normal: wp.array[wp.vec3]):
    i = wp.tid()
    f, d, n, _ = sphere_hfield_contact(q[i], radius, reach, data, 0, nrow, ncol, size)
    found[i] = int(f)
    dist[i] = d
    normal[i] = n


@wp.kernel
def _crease_kernel(q: wp.array[wp.vec3], radius: float, data: wp.array[float], nrow: int, ncol: int, size: wp.vec4,
                   found: wp.array2d[int], dist: wp.array2d[float], normal: wp.array2d[wp.vec3]):
    i = wp.tid()
    f, d, n, p = sphere_hfield_contact(q[i], radius, 0.0, data, 0, nrow, ncol, size)
    found[i, 0] = int(f)
    dist[i, 0] = d
    normal[i, 0] = n
    f2, d2, n2, _ = sphere_hfield_crease_contact(q[i], radius, 0.0, p, n, data, 0, nrow, ncol, size)
    found[i, 1] = int(f2)
    dist[i, 1] = d2
    normal[i, 1] = n2


def _segment_closest(p, a, b):
    t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
    return a + t * (b - a)


def _reference_closest(p, a, b, c):
    """Projection onto the plane if it falls inside, else the nearest of the three edges' points."""
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n)
    proj = p - np.dot(p - a, n) * n
    m = np.array([b - a, c - a]).T
    uv = np.linalg.lstsq(m, proj - a, rcond=None)[0]
    if uv[0] >= 0 and uv[1] >= 0 and uv.sum() <= 1:
        return proj
    cands = [_segment_closest(p, a, b), _segment_closest(p, b, c), _segment_closest(p, c, a)]
    return min(cands, key=lambda x: np.linalg.norm(p - x))


def test_closest_point_on_triangle_matches_projection_and_edges():
    rng = np.random.default_rng(0)
    n = 400
    tri = rng.normal(size=(n, 3, 3)).astype(np.float32)
    p = (rng.normal(size=(n, 3)) * 1.5).astype(np.float32)
    out = wp.zeros(n, dtype=wp.vec3)
    wp.launch(_closest_kernel, dim=n, inputs=[wp.array(p, dtype=wp.vec3), wp.array(tri, dtype=wp.vec3)], outputs=[out])
    expected = np.array([_reference_closest(p[i].astype(np.float64), *tri[i].astype(np.float64)) for i in range(n)])
    np.testing.assert_allclose(out.numpy(), expected, atol=2e-5)


def _grid(rng, nrow=7, ncol=9, half=(0.4, 0.3), top=0.2):
    data = rng.uniform(0.0, 1.0, (nrow, ncol)).astype(np.float32)
    size = np.array([half[0], half[1], top, 0.1], dtype=np.float32)
    return data, size


def _vertex(data, size, c, r):
    nrow, ncol = data.shape
    dx, dy = 2 * size[0] / (ncol - 1), 2 * size[1] / (nrow - 1)
    return np.array([dx * c - size[0], dy * r - size[1], data[r, c] * size[2]], dtype=np.float64)


def _triangles(data, size):
    """MuJoCo's split of every cell: (c, r+1), (c, r), (c+1, r+1) and (c, r), (c+1, r+1), (c+1, r)."""
    nrow, ncol = data.shape
    out = []
    for r in range(nrow - 1):
        for c in range(ncol - 1):
            v = lambda cc, rr: _vertex(data, size, cc, rr)  # noqa: E731
            out.append((v(c, r + 1), v(c, r), v(c + 1, r + 1)))
            out.append((v(c, r), v(c + 1, r + 1), v(c + 1, r)))
    return out


def _surface_height(data, size, x, y):
    """Height of the triangulated surface at (x, y), from the triangle whose xy footprint holds it."""
    for a, b, c in _triangles(data, size):
        m = np.array([b[:2] - a[:2], c[:2] - a[:2]]).T
        uv = np.linalg.solve(m, np.array([x, y]) - a[:2])
        if uv.min() >= -1e-9 and uv.sum() <= 1 + 1e-9:
            return a[2] + uv[0] * (b[2] - a[2]) + uv[1] * (c[2] - a[2])
    raise AssertionError("point outside the grid")


def _run_sphere(q, radius, reach, data, size):
    n = len(q)
    found, dist, normal = wp.zeros(n, dtype=int), wp.zeros(n, dtype=float), wp.zeros(n, dtype=wp.vec3)
    wp.launch(_sphere_kernel, dim=n,
              inputs=[wp.array(q.astype(np.float32), dtype=wp.vec3), radius, reach,
                      wp.array(data.ravel(), dtype=float), data.shape[0], data.shape[1], wp.vec4(*size)],
              outputs=[found, dist, normal])
    return found.numpy(), dist.numpy(), normal.numpy()


def test_sphere_above_the_surface_gets_the_nearest_surface_point():
    rng = np.random.default_rng(1)
    data, size = _grid(rng)
    radius, reach = 0.03, 0.01
    xy = rng.uniform([-0.35, -0.25], [0.35, 0.25], (300, 2))
    z = np.array([_surface_height(data, size, x, y) for x, y in xy]) + rng.uniform(0.0, 0.06, 300)
    q = np.column_stack([xy, z])
    found, dist, normal = _run_sphere(q, radius, reach, data, size)
    tris = _triangles(data, size)
    near = []
    for p in q:
        pts = [_reference_closest(p, *t) for t in tris]
        near.append(min(pts, key=lambda x: np.linalg.norm(p - x)))
    near = np.array(near)
    gap = np.linalg.norm(q - near, axis=1)
    assert found.all()
    in_reach = gap < radius + reach  # beyond the reach the search box may miss the nearest cell
    assert 100 < in_reach.sum() < 300
    np.testing.assert_allclose(dist[in_reach], gap[in_reach] - radius, atol=2e-5)
    expected_n = (q - near)[in_reach] / gap[in_reach, None]
    np.testing.assert_allclose(normal[in_reach], expected_n, atol=2e-3)
    assert (dist[~in_reach] >= reach - 2e-5).all()  # nothing reported in reach that is not


def test_sphere_centre_below_the_surface_gets_its_face():
    rng = np.random.default_rng(2)
    data, size = _grid(rng)
    radius = 0.02
    xy = rng.uniform([-0.35, -0.25], [0.35, 0.25], (100, 2))
    depth = rng.uniform(0.001, 0.05, 100)
    z = np.array([_surface_height(data, size, x, y) for x, y in xy]) - depth
    q = np.column_stack([xy, z])
    found, dist, normal = _run_sphere(q, radius, 0.0, data, size)
    assert found.all()
    for i, (x, y) in enumerate(xy):
        # the face under the centre: its upward normal from finite differences of the surface
        h = 1e-5
        hx = (_surface_height(data, size, x + h, y) - _surface_height(data, size, x - h, y)) / (2 * h)
        hy = (_surface_height(data, size, x, y + h) - _surface_height(data, size, x, y - h)) / (2 * h)
        n = np.array([-hx, -hy, 1.0]) / np.sqrt(hx * hx + hy * hy + 1.0)
        np.testing.assert_allclose(normal[i], n, atol=1e-3)  # (no sample of this seed lies within h of an edge)
        np.testing.assert_allclose(dist[i], -depth[i] * n[2] - radius, atol=2e-5)


def test_outside_the_field_there_is_no_contact():
    data, size = _grid(np.random.default_rng(3))
    found, _, _ = _run_sphere(np.array([[0.45, 0.0, 0.0], [0.0, -0.31, 0.1]]), 0.02, 0.01, data, size)
    assert not found.any()


HFIELD_XML = """
<mujoco>
  <asset><hfield name="h" nrow="{nrow}" ncol="{ncol}" size="{sx} {sy} {sz} {base}"/></asset>
  <worldbody>
    <geom type="hfield" hfield="h"/>
    <body pos="{x} {y} {z}"><freejoint/><geom type="sphere" size="{r}"/></body>
  </worldbody>
</mujoco>
"""


def test_inside_a_triangle_mujoco_gives_the_same_contact():
    """Away from every edge one prism alone touches the sphere: MuJoCo's GJK/EPA contact is the face contact."""
    rng = np.random.default_rng(4)
    data, size = _grid(rng, nrow=5, ncol=7, half=(0.6, 0.4), top=0.1)  # not square: rows and columns differ
    radius = 0.02
    checked = 0
    dx = 2 * size[0] / 6  # 0.2 m along x and y
    for _ in range(20):
        # near the centroid of a random triangle of a random cell (diagonal u == v)
        c, r = rng.integers(0, 6), rng.integers(0, 4)
        cu, cv = (1 / 3, 2 / 3) if rng.random() < 0.5 else (2 / 3, 1 / 3)
        x = (c + cu + rng.uniform(-0.03, 0.03)) * dx - size[0]
        y = (r + cv + rng.uniform(-0.03, 0.03)) * dx - size[1]
        u, v = (x + size[0]) / dx % 1.0, (y + size[1]) / dx % 1.0
        if min(u, v, 1 - u, 1 - v, abs(u - v) / np.sqrt(2)) * dx < 1.5 * radius:
            continue
        z = _surface_height(data, size, x, y) + rng.uniform(0.005, 0.015)
        xml = HFIELD_XML.format(nrow=5, ncol=7, sx=size[0], sy=size[1], sz=size[2], base=size[3], x=x, y=y, z=z, r=radius)
        m = mujoco.MjModel.from_xml_string(xml)
        m.hfield_data[:] = data.ravel()
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        assert d.ncon >= 1
        mj_dist, mj_normal = d.contact.dist[0], d.contact.frame[0, :3]
        found, dist, normal = _run_sphere(np.array([[x, y, z]]), radius, 0.0, data, size)
        assert found[0]
        assert dist[0] == pytest.approx(mj_dist, abs=2e-4)
        np.testing.assert_allclose(normal[0], mj_normal, atol=5e-3)
        checked += 1
    assert checked >= 15


def _crease(profile, q, radius=0.022):
    """First and crease contacts of spheres ``q`` (M, 3) on a field whose heights vary with the
    column only: z = profile(column) [m] (9 columns 0.1 m apart, x from -0.4 to 0.4; 5 rows)."""
    top = 0.2
    data = np.tile(np.array([profile(c) for c in range(9)], dtype=np.float32) / top, (5, 1))
    size = wp.vec4(0.4, 0.2, top, 0.1)
    m = len(q)
    found, dist, normal = wp.zeros((m, 2), dtype=int), wp.zeros((m, 2), dtype=float), wp.zeros((m, 2), dtype=wp.vec3)
    wp.launch(_crease_kernel, dim=m, inputs=[wp.array(np.asarray(q, np.float32), dtype=wp.vec3), radius,
                                              wp.array(data.ravel(), dtype=float), 5, 9, size],
              outputs=[found, dist, normal])
    return found.numpy(), dist.numpy(), normal.numpy()


def test_a_foot_in_a_concave_crease_gets_a_contact_on_each_face():
    # a 45-degree valley along y at x = 0: faces z = -x and z = x; the centre 3 mm right of the
    # valley line, 21.2 mm up, penetrates both planes (hand-worked: distances to the planes
    # (0.0212 -/+ 0.003) / sqrt 2, minus the 22 mm radius)
    found, dist, normal = _crease(lambda c: 0.1 * abs(c - 4), [(0.003, 0.01, 0.0212)])
    r2 = np.sqrt(2.0)
    assert found[0].tolist() == [1, 1]
    np.testing.assert_allclose(dist[0], [(0.0212 - 0.003) / r2 - 0.022, (0.0212 + 0.003) / r2 - 0.022], atol=1e-6)
    np.testing.assert_allclose(normal[0, 0], [-1 / r2, 0.0, 1 / r2], atol=1e-6)  # the nearer face first
    np.testing.assert_allclose(normal[0, 1], [1 / r2, 0.0, 1 / r2], atol=1e-6)


def test_on_a_plane_or_a_ridge_a_foot_keeps_one_contact():
    # level field, a slope and the top of a 45-degree ridge: no surface point lies in front of the
    # first contact's tangent plane, so there is no second contact
    cases = [(lambda c: 0.1, (0.013, 0.01, 0.115)), (lambda c: 0.05 * c, (0.013, 0.01, 0.215)),
             (lambda c: 0.4 - 0.1 * abs(c - 4), (0.003, 0.01, 0.415))]
    for profile, q in cases:
        found, dist, _ = _crease(profile, [q])
        assert found[0].tolist() == [1, 0] and dist[0, 0] < 0.0


def _standing_env(terrain: str, foot_contact: str):
    cfg = train_config("slr", num_envs=4, seed=5, terrain=terrain)
    env_cfg = go2_eval_env(cfg.env)
    cfg.env = dataclasses.replace(env_cfg, solver=dataclasses.replace(env_cfg.solver, foot_contact=foot_contact))
    env = make_env(cfg, "cpu")
    env.reset()
    return env


def _foot_contacts(env, field_names=("geom", "worldid", "dist", "frame")):
    """The named ``d.contact`` fields of the contacts in use whose second geom is a foot."""
    d = env.solver.mjw_data
    k = int(d.nacon.numpy()[0])
    geom = d.contact.geom.numpy()[:k]
    classes = env.contacts.geom_class.numpy()
    foot = (classes[geom[:, 1]] >= 0) & (classes[geom[:, 1]] < 4)
    return tuple(getattr(d.contact, name).numpy()[:k][foot] for name in field_names)


def test_on_a_flat_heightfield_the_surface_contact_stands_like_a_plane():
    plane, flat = _standing_env("plane", "surface"), _standing_env("flat", "surface")
    assert flat.foot_surface is not None and flat.foot_surface.removed_pairs == 4
    assert plane.foot_surface is None  # nothing to replace on a plane
    zeros = torch.zeros(4, 12)
    for _ in range(60):
        plane.step(zeros)
        flat.step(zeros)
    geom, world, dist, frame = _foot_contacts(flat)
    # one contact per touching foot, pointing straight up
    pairs = set(zip(world.tolist(), geom[:, 1].tolist()))
    assert len(pairs) == len(world) == 16
    np.testing.assert_allclose(frame[:, 0], np.tile([0.0, 0.0, 1.0], (16, 1)), atol=1e-6)
    # the standing robots move exactly as on the plane: base height above the ground, orientation,
    # joints (MuJoCo-Warp's prism contacts differ here by ~1 mm, 4e-3 and 2e-2 rad)
    qp = plane.state_0.joint_q.numpy().reshape(4, -1)
    qf = flat.state_0.joint_q.numpy().reshape(4, -1)
    ground = flat.terrain.terrain.heights.max()  # the flat cells are level with the border
    np.testing.assert_allclose(qf[:, 2] - ground, qp[:, 2], atol=1e-5)
    np.testing.assert_allclose(qf[:, 3:], qp[:, 3:], atol=1e-4)


def test_surface_contacts_replace_the_prism_ones_on_rough_terrain():
    prism, surface = _standing_env("rough", "prism"), _standing_env("rough", "surface")
    zeros = torch.zeros(4, 12)
    for _ in range(30):
        prism.step(zeros)
        surface.step(zeros)
    geom, world, dist, frame = _foot_contacts(surface)
    assert len(world) > 0
    per_foot = np.unique(np.stack([world, geom[:, 1]], axis=1), axis=0, return_counts=True)[1]
    assert per_foot.max() <= 2  # one, or two in a concave crease
    assert (frame[:, 0, 2] > 0.5).all()  # normals point out of the terrain
    assert np.isfinite(surface.state_0.joint_q.numpy()).all()
    # the other robot geoms still collide through MuJoCo-Warp: the pair list lost only the feet
    m_p, m_s = prism.solver.mjw_model, surface.solver.mjw_model
    assert m_s.nxn_geom_pair_filtered.shape[0] == m_p.nxn_geom_pair_filtered.shape[0] - 4
    # standing on the same cells the two contact models hold the bases at nearly the same height
    zp = prism.state_0.joint_q.numpy().reshape(4, -1)[:, 2]
    zs = surface.state_0.joint_q.numpy().reshape(4, -1)[:, 2]
    np.testing.assert_allclose(zs, zp, atol=0.02)


def test_a_bad_foot_contact_name_is_a_clear_error():
    cfg = train_config("slr", num_envs=2, seed=5, terrain="plane")
    cfg.env = dataclasses.replace(cfg.env, solver=dataclasses.replace(cfg.env.solver, foot_contact="mesh"))
    with pytest.raises(ValueError, match="foot_contact must be one of prism, surface"):
        make_env(cfg, "cpu")


def test_bench_sweep_takes_the_foot_contact_and_records_it(tmp_path, capsys):
    from slr_warp.tools.bench import main

    out = tmp_path / "sweep.json"
    assert main(["--device", "cpu", "--num-envs", "2", "--terrain", "flat", "--steps", "2", "--solver-sweep", "10,20",
                 "--foot-contact", "surface", "--json", str(out)]) == 0
    row = json.loads(out.read_text())["solver_sweep"][0]
    assert row["foot_contact"] == "surface"
    # two landed robots on a flat heightfield: exactly the eight feet touch, one contact each
    assert row["contacts_per_world"] == 4.0
    assert "Foot contact: surface" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["--device", "cpu", "--foot-contact", "mesh"])
    assert "invalid choice: 'mesh'" in capsys.readouterr().err


def test_collision_hooks_run_in_order_on_their_own_model_only():
    from slr_warp.envs.collision_hooks import HookChain, add_collision_hook

    env, plane = _standing_env("flat", "surface"), _standing_env("plane", "surface")
    chain = env.solver.mjw_model.callback.contactfilter
    assert isinstance(chain, HookChain)
    names = [hook.__qualname__ for _, hook in chain.hooks]
    assert names == ["FootSurfaceContact.apply", "ContactDepthLimit.apply"]  # contacts first, then the clamp
    assert [hook.__qualname__ for _, hook in plane.solver.mjw_model.callback.contactfilter.hooks] == [
        "ContactDepthLimit.apply"]
    plane.solver.mjw_model.callback.contactfilter = print  # a slot taken by something else is refused
    with pytest.raises(RuntimeError, match="already has a contact filter callback"):
        add_collision_hook(plane.solver.mjw_model, lambda m, d: None, 0)


def test_surface_contacts_carry_each_worlds_randomised_friction():
    cfg = train_config("slr", num_envs=4, seed=6, terrain="flat")  # training config: friction randomised per world
    cfg.env = dataclasses.replace(cfg.env, solver=dataclasses.replace(cfg.env.solver, foot_contact="surface"))
    env = make_env(cfg, "cpu")
    env.reset()
    for _ in range(30):  # landed
        env.step(torch.zeros(4, 12))
    geom, world, friction = _foot_contacts(env, ("geom", "worldid", "friction"))
    geom_friction = env.solver.mjw_model.geom_friction.numpy()  # (worlds or 1, ngeom, 3)
    rows = world % geom_friction.shape[0]
    # MuJoCo's rule for two geoms of equal priority: the larger sliding friction of the pair
    expected = np.maximum(geom_friction[rows, geom[:, 0], 0], geom_friction[rows, geom[:, 1], 0])
    np.testing.assert_allclose(friction[:, 0], expected, rtol=1e-6)
    assert len(np.unique(expected.round(6))) > 1  # the worlds really differ


def test_feet_that_are_not_spheres_or_do_not_touch_the_terrain_are_refused():
    from slr_warp.envs.foot_contact import FootSurfaceContact
    from slr_warp.envs.scene import geom_foot_ids

    env = _standing_env("flat", "surface")
    trunk = int(np.flatnonzero(env.contacts.geom_class.numpy() == 4)[0])
    with pytest.raises(ValueError, match=f"geoms \\[{trunk}\\] are not spheres"):
        FootSurfaceContact(env.solver, [trunk], "cpu")
    feet = geom_foot_ids(env.solver, env.layout)
    with pytest.raises(ValueError, match="do not collide with the heightfield"):  # their pairs are gone already
        FootSurfaceContact(env.solver, feet, "cpu")


def test_in_the_env_a_foot_in_a_crease_gets_two_contacts_with_turned_normals():
    cfg = train_config("slr", num_envs=16, seed=5, terrain="rough")
    env_cfg = go2_eval_env(cfg.env)
    cfg.env = dataclasses.replace(env_cfg, solver=dataclasses.replace(env_cfg.solver, foot_contact="surface"))
    env = make_env(cfg, "cpu")
    env.reset()
    g = torch.Generator().manual_seed(0)
    doubled = 0
    for _ in range(60):
        env.step(0.5 * torch.randn(16, 12, generator=g))
        geom, world, frame = _foot_contacts(env, ("geom", "worldid", "frame"))
        keys = world * 1000 + geom[:, 1]
        for key in np.unique(keys):
            normals = frame[keys == key, 0]
            assert len(normals) <= 2
            if len(normals) == 2:
                doubled += 1
                assert np.dot(normals[0], normals[1]) < 0.985  # a crease, not a duplicate
    assert doubled > 0
