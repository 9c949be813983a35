"""Checks of the Go2 MJCF (assets/go2/go2.xml) and its constants (slr_warp.robots.go2)."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from slr_warp.robots import go2

# Published joint ranges (rad), Unitree go2_description URDF (see shared reference go2.md).
PUBLISHED_RANGES = {
    "hip": (-1.0472, 1.0472),
    "front_thigh": (-1.5708, 3.4907),
    "rear_thigh": (-0.5236, 4.5379),
    "calf": (-2.7227, -0.83776),
}
PUBLISHED_TOTAL_MASS = 15.2  # kg
NUM_BODIES = 13  # base + 4 x (hip, thigh, calf); the foot is a geom on the calf
NUM_SHAPES = 18  # base box, head, 4 x (hip cylinder, thigh box, calf capsule, foot sphere)


def _published_range(joint_name: str) -> tuple[float, float]:
    leg, part, _ = joint_name.split("_")
    if part == "thigh":
        part = ("front_" if leg[0] == "F" else "rear_") + part
    return PUBLISHED_RANGES[part]


def _suffix(label: str) -> str:
    """Last path component of a Newton label (``go2/worldbody/base/FL_hip`` -> ``FL_hip``)."""
    return label.rsplit("/", 1)[-1]


@pytest.fixture(scope="module")
def mj_model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(go2.MJCF_PATH))


@pytest.fixture(scope="module")
def newton_model():
    newton = pytest.importorskip("newton")
    b = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(b)
    b.add_mjcf(str(go2.MJCF_PATH), floating=True)
    return b.finalize(device="cpu")


def _fk_feet(m: mujoco.MjModel, base_quat_wxyz=(1.0, 0.0, 0.0, 0.0)) -> np.ndarray:
    """World positions (4, 3) of the foot-sphere centres, base at the origin, default pose."""
    d = mujoco.MjData(m)
    d.qpos[:3] = 0.0
    d.qpos[3:7] = base_quat_wxyz
    d.qpos[7:] = go2.DEFAULT_JOINT_POS
    mujoco.mj_kinematics(m, d)
    return np.array([d.geom_xpos[m.geom(n).id] for n in go2.FOOT_NAMES])


# --------------------------------------------------------------------------- MuJoCo


def test_total_mass(mj_model):
    total = float(mj_model.body_mass.sum())
    assert total == pytest.approx(PUBLISHED_TOTAL_MASS, abs=0.1)
    assert total == pytest.approx(go2.TOTAL_MASS, abs=1e-6)
    assert float(mj_model.body(go2.BASE_NAME).mass[0]) == pytest.approx(go2.BASE_MASS, abs=1e-6)


def test_joints(mj_model):
    types = [int(mj_model.jnt_type[i]) for i in range(mj_model.njnt)]
    assert types.count(mujoco.mjtJoint.mjJNT_FREE) == 1
    assert types.count(mujoco.mjtJoint.mjJNT_HINGE) == 12
    assert mj_model.njnt == 13
    hinge_names = tuple(
        mj_model.joint(i).name for i in range(mj_model.njnt) if types[i] == mujoco.mjtJoint.mjJNT_HINGE
    )
    assert hinge_names == go2.JOINT_NAMES
    assert mj_model.nu == 0  # torque control through joint_f, no actuators


def test_joint_ranges(mj_model):
    for k, name in enumerate(go2.JOINT_NAMES):
        j = mj_model.joint(name)
        assert bool(mj_model.jnt_limited[j.id])
        lo, hi = j.range
        assert (lo, hi) == pytest.approx(_published_range(name), abs=1e-6)
        assert (go2.JOINT_LOWER[k], go2.JOINT_UPPER[k]) == pytest.approx((lo, hi), abs=1e-6)
        assert go2.JOINT_LOWER[k] < go2.DEFAULT_JOINT_POS[k] < go2.JOINT_UPPER[k]


def test_joint_axes(mj_model):
    for name in go2.JOINT_NAMES:
        expected = [1, 0, 0] if "_hip_" in name else [0, 1, 0]
        np.testing.assert_allclose(mj_model.joint(name).axis, expected)


def test_explicit_inertials(mj_model):
    root = ET.parse(go2.MJCF_PATH).getroot()
    bodies = root.findall(".//worldbody//body")
    assert len(bodies) == NUM_BODIES
    for body in bodies:
        inertial = body.find("inertial")
        assert inertial is not None, body.get("name")
        assert float(inertial.get("mass")) > 0.0
    for i in range(1, mj_model.nbody):  # skip the world body
        assert mj_model.body_mass[i] > 0.0
        inertia = mj_model.body_inertia[i]  # principal moments
        assert np.all(inertia > 0.0), mj_model.body(i).name
        a, b, c = inertia
        assert a + b >= c and b + c >= a and a + c >= b  # physically realisable


def test_mirrored_inertials(mj_model):
    for part in ("hip", "thigh", "calf"):
        fl = mj_model.body_ipos[mj_model.body(f"FL_{part}").id]
        fr = mj_model.body_ipos[mj_model.body(f"FR_{part}").id]
        rl = mj_model.body_ipos[mj_model.body(f"RL_{part}").id]
        np.testing.assert_allclose(fr, fl * [1, -1, 1], atol=1e-9)
        x_sign = -1 if part == "hip" else 1
        np.testing.assert_allclose(rl, fl * [x_sign, 1, 1], atol=1e-9)


def test_feet_and_friction(mj_model):
    for name in go2.FOOT_NAMES:
        g = mj_model.geom(name)
        assert int(g.type[0]) == mujoco.mjtGeom.mjGEOM_SPHERE
        assert g.size[0] == pytest.approx(go2.FOOT_RADIUS)
        np.testing.assert_allclose(g.pos, go2.FOOT_OFFSET, atol=1e-9)
        assert mj_model.body(int(g.bodyid[0])).name == name.replace("foot", "calf")
        assert g.friction[0] == pytest.approx(go2.FOOT_FRICTION)
    for i in range(mj_model.ngeom):
        if mj_model.geom(i).name not in go2.FOOT_NAMES:
            assert mj_model.geom_friction[i, 0] == pytest.approx(go2.BODY_FRICTION)


def test_no_self_collision(mj_model):
    """Robot geoms never pair with each other but pair with a default (1, 1) terrain geom."""
    ct, ca = mj_model.geom_contype, mj_model.geom_conaffinity
    for i in range(mj_model.ngeom):
        assert (ct[i] & 1) or (ca[i] & 1)  # collides with a default terrain geom
        for j in range(i + 1, mj_model.ngeom):
            assert not ((ct[i] & ca[j]) or (ct[j] & ca[i]))


def test_timestep(mj_model):
    assert mj_model.opt.timestep == pytest.approx(go2.SIM_DT)


def test_standing_height_level_base(mj_model):
    """Level base at the origin: height = base z - lowest foot-sphere bottom."""
    feet = _fk_feet(mj_model)
    bottoms = feet[:, 2] - go2.FOOT_RADIUS
    height = -float(bottoms.min())
    assert height == pytest.approx(0.32, abs=0.02)
    assert height == pytest.approx(go2.STANDING_HEIGHT, abs=0.01)
    # Left/right symmetric to 1 mm. Front and rear differ (~9.6 mm, thigh 0.8 vs 1.0 rad
    # with equal link lengths), so a level base cannot touch flat ground with all four feet.
    assert abs(bottoms[0] - bottoms[1]) < 1e-3
    assert abs(bottoms[2] - bottoms[3]) < 1e-3
    assert 0.0 < bottoms[2] - bottoms[0] < 0.012


def test_standing_height_on_flat_ground(mj_model):
    """With the small pitch that puts all four feet on flat ground, the feet are level to
    1 mm and the base sits at STANDING_HEIGHT."""
    feet = _fk_feet(mj_model)
    front, rear = feet[:2].mean(axis=0), feet[2:].mean(axis=0)
    # Rotation about +y by theta lowers points at +x; rear feet are higher, so tilt the
    # rear down: theta < 0 (nose up).
    theta = -np.arctan2(rear[2] - front[2], front[0] - rear[0])
    assert np.degrees(abs(theta)) < 2.0
    quat = (np.cos(theta / 2), 0.0, np.sin(theta / 2), 0.0)
    bottoms = _fk_feet(mj_model, quat)[:, 2] - go2.FOOT_RADIUS
    assert np.ptp(bottoms) < 1e-3
    height = -float(bottoms.mean())
    assert height == pytest.approx(go2.STANDING_HEIGHT, abs=0.005)
    assert go2.SPAWN_HEIGHT > height + 0.05


# --------------------------------------------------------------------------- constants


def test_constants_shapes():
    for arr in (go2.DEFAULT_JOINT_POS, go2.JOINT_LOWER, go2.JOINT_UPPER, go2.EFFORT_LIMIT,
                go2.VELOCITY_LIMIT, go2.ARMATURE, go2.JOINT_DAMPING):
        assert arr.shape == (12,)
        assert not arr.flags.writeable
    np.testing.assert_allclose(
        go2.DEFAULT_JOINT_POS, [0.1, 0.8, -1.5, -0.1, 0.8, -1.5, 0.1, 1.0, -1.5, -0.1, 1.0, -1.5]
    )
    np.testing.assert_allclose(go2.EFFORT_LIMIT, [23.7, 23.7, 45.43] * 4)
    assert (go2.KP, go2.KD, go2.ACTION_SCALE) == (20.0, 0.5, 0.25)
    assert go2.MJCF_PATH.is_file()


def test_sdk_maps():
    s2t, t2s = np.asarray(go2.SDK_FROM_TREE), np.asarray(go2.TREE_FROM_SDK)
    assert sorted(s2t.tolist()) == list(range(12))
    np.testing.assert_array_equal(s2t[t2s], np.arange(12))
    np.testing.assert_array_equal(t2s[s2t], np.arange(12))
    assert go2.SDK_JOINT_NAMES[0] == "FR_hip_joint"
    assert tuple(go2.JOINT_NAMES[i] for i in s2t) == go2.SDK_JOINT_NAMES
    assert tuple(go2.SDK_JOINT_NAMES[i] for i in t2s) == go2.JOINT_NAMES
    # A tree-order vector reordered for the SDK and back is unchanged.
    x = np.arange(12.0)
    np.testing.assert_array_equal(x[s2t][t2s], x)
    assert x[s2t][0] == go2.JOINT_NAMES.index("FR_hip_joint")


# --------------------------------------------------------------------------- Newton


def test_newton_counts(newton_model):
    m = newton_model
    assert m.joint_dof_count == 18
    assert m.joint_coord_count == 19
    assert m.body_count == NUM_BODIES
    assert m.joint_count == 13
    assert m.shape_count == NUM_SHAPES


def test_newton_names(newton_model):
    m = newton_model
    assert _suffix(m.body_label[0]) == go2.BASE_NAME
    body_names = [_suffix(lbl) for lbl in m.body_label]
    for leg in go2.LEGS:
        for part in ("hip", "thigh", "calf"):
            assert f"{leg}_{part}" in body_names
    joint_names = tuple(_suffix(lbl) for lbl in m.joint_label[1:])
    assert joint_names == go2.JOINT_NAMES
    # free joint first, then 12 hinges with one dof each, in tree order
    import newton

    jt = m.joint_type.numpy()
    assert jt[0] == int(newton.JointType.FREE)
    assert np.all(jt[1:] == int(newton.JointType.REVOLUTE))
    np.testing.assert_array_equal(m.joint_qd_start.numpy(), [0, *range(6, 19)])
    np.testing.assert_array_equal(m.joint_q_start.numpy(), [0, *range(7, 20)])


def test_newton_joint_properties(newton_model):
    m = newton_model
    np.testing.assert_allclose(m.joint_limit_lower.numpy()[6:], go2.JOINT_LOWER, atol=1e-6)
    np.testing.assert_allclose(m.joint_limit_upper.numpy()[6:], go2.JOINT_UPPER, atol=1e-6)
    np.testing.assert_allclose(m.joint_armature.numpy()[6:], go2.ARMATURE, atol=1e-7)
    np.testing.assert_allclose(m.joint_damping.numpy()[6:], go2.JOINT_DAMPING, atol=1e-7)
    np.testing.assert_allclose(m.joint_effort_limit.numpy()[6:], go2.EFFORT_LIMIT, rtol=1e-6)


def test_newton_mass(newton_model):
    mass = newton_model.body_mass.numpy()
    assert float(mass.sum()) == pytest.approx(PUBLISHED_TOTAL_MASS, abs=0.1)
    assert np.all(mass > 0.0)
    inertia = newton_model.body_inertia.numpy()
    for i in range(newton_model.body_count):
        assert np.all(np.linalg.eigvalsh(inertia[i]) > 0.0)


def test_newton_shapes(newton_model):
    m = newton_model
    labels = [_suffix(lbl) for lbl in m.shape_label]
    shape_body = m.shape_body.numpy()
    body_names = [_suffix(lbl) for lbl in m.body_label]
    mu = m.shape_material_mu.numpy()
    for foot, calf in zip(go2.FOOT_NAMES, go2.CALF_NAMES):
        s = labels.index(foot)
        assert body_names[shape_body[s]] == calf
        assert mu[s] == pytest.approx(go2.FOOT_FRICTION)
    base_box = labels.index(go2.BASE_COLLISION_NAME)
    assert body_names[shape_body[base_box]] == go2.BASE_NAME
    assert mu[base_box] == pytest.approx(go2.BODY_FRICTION)
    # Self-collisions off: every robot shape shares one negative collision group
    # (collides with everything except that group).
    groups = m.shape_collision_group.numpy()
    assert np.all(groups == groups[0]) and groups[0] < 0
