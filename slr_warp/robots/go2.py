"""Unitree Go2 constants: names, default pose, limits, PD gains and SDK index maps.

Units are SI (m, kg, rad, rad/s, N m). Joint-indexed arrays are in *tree order*
(FL, FR, RL, RR; each hip, thigh, calf), the order Newton imports the MJCF in and the
order of ``joint_q[7:]`` / ``joint_qd[6:]`` per world. Figures come from the public Go2
descriptions (Unitree go2_description URDF, MuJoCo Menagerie unitree_go2,
unitree_rl_gym / legged_gym Go2 configs; all BSD-3-Clause) unless noted.
"""

from __future__ import annotations

import numpy as np

from slr_warp.paths import GO2_MJCF

__all__ = [
    "MJCF_PATH", "LEGS", "JOINT_NAMES", "HIP_NAMES", "THIGH_NAMES", "CALF_NAMES",
    "FOOT_NAMES", "LEG_GEOM_GROUPS", "leg_geoms", "BASE_NAME", "BASE_COLLISION_NAME", "JOINT_COUNT", "FOOT_COUNT",
    "DEFAULT_JOINT_POS",
    "JOINT_LOWER", "JOINT_UPPER", "EFFORT_LIMIT", "VELOCITY_LIMIT", "ARMATURE",
    "JOINT_DAMPING", "KP", "KD", "ACTION_SCALE", "STANDING_HEIGHT", "SPAWN_HEIGHT",
    "TOTAL_MASS", "BASE_MASS", "FOOT_RADIUS", "FOOT_OFFSET", "FOOT_FRICTION", "BODY_FRICTION",
    "SIM_DT", "DECIMATION", "SDK_JOINT_NAMES", "SDK_FROM_TREE", "TREE_FROM_SDK",
]


def _frozen(values, dtype=np.float32) -> np.ndarray:
    """Return a read-only numpy array (constants must not be edited in place)."""
    arr = np.array(values, dtype=dtype)
    arr.setflags(write=False)
    return arr


# ---------------------------------------------------------------------------
# Model file and names (must match assets/go2/go2.xml)
# ---------------------------------------------------------------------------
MJCF_PATH = GO2_MJCF
"""Primitive-geometry MJCF written for this project (assets/go2/go2.xml)."""

LEGS: tuple[str, ...] = ("FL", "FR", "RL", "RR")
"""Leg order in the kinematic tree (front-left, front-right, rear-left, rear-right)."""

JOINT_NAMES: tuple[str, ...] = tuple(
    f"{leg}_{part}_joint" for leg in LEGS for part in ("hip", "thigh", "calf")
)
"""The 12 actuated hinge joints in tree order. Newton prefixes its labels with the body
path (e.g. ``go2/worldbody/base/FL_hip/FL_hip_joint``): match on the last ``/`` part."""

JOINT_COUNT = len(JOINT_NAMES)
"""12: the actuated joints, also the size of an action."""

BASE_NAME = "base"
"""Floating base body (Newton body 0 of each robot; Newton names its free joint
``floating_base``)."""

BASE_COLLISION_NAME = "base_box"
"""Trunk collision box geom, for base-contact termination."""

HIP_NAMES: tuple[str, ...] = tuple(f"{leg}_hip" for leg in LEGS)
THIGH_NAMES: tuple[str, ...] = tuple(f"{leg}_thigh" for leg in LEGS)
CALF_NAMES: tuple[str, ...] = tuple(f"{leg}_calf" for leg in LEGS)
"""Body names per leg, tree order. The foot sphere lives on the calf body."""

FOOT_NAMES: tuple[str, ...] = tuple(f"{leg}_foot" for leg in LEGS)
"""Foot sphere *geom* names (shapes on the calf bodies; there is no foot body)."""

FOOT_COUNT = len(FOOT_NAMES)
"""4: the feet, in leg order."""

LEG_GEOM_GROUPS: dict[str, tuple[str, ...]] = {
    "hips": tuple(f"{leg}_hip_cyl" for leg in LEGS),
    "thighs": tuple(f"{leg}_thigh_box" for leg in LEGS),
    "calves": tuple(f"{leg}_calf_cap" for leg in LEGS),
}
"""The leg collision geoms other than the feet, by group: hip cylinders, thigh boxes, calf
capsules (one per leg, tree order). Names of geoms in assets/go2/go2.xml."""


def leg_geoms(names) -> tuple[str, ...]:
    """The leg geom names that ``names`` stands for: geom names of assets/go2/go2.xml or the
    groups of ``LEG_GEOM_GROUPS`` ("hips", "thighs", "calves"), in the order given.

    Raises ValueError for anything else, the feet and the trunk geoms included: the feet carry
    the contact observations and rewards, the trunk geoms the fall termination.
    """
    if isinstance(names, str):
        names = (names,)
    allowed = [geom for group in LEG_GEOM_GROUPS.values() for geom in group]
    out: list[str] = []
    for name in names:
        geoms = LEG_GEOM_GROUPS.get(name, (name,) if name in allowed else None)
        if geoms is None:
            raise ValueError(
                f"{name!r} is not a leg geom that can stop colliding; use the groups "
                f"{sorted(LEG_GEOM_GROUPS)} or geom names {allowed} (feet and trunk geoms always collide)"
            )
        out += [g for g in geoms if g not in out]
    return tuple(out)


# ---------------------------------------------------------------------------
# Default pose (legged_gym / unitree_rl_gym Go2 config)
# ---------------------------------------------------------------------------
DEFAULT_JOINT_POS = _frozen([
    0.1, 0.8, -1.5,   # FL
    -0.1, 0.8, -1.5,  # FR
    0.1, 1.0, -1.5,   # RL
    -0.1, 1.0, -1.5,  # RR
])
"""Nominal joint angles (rad), tree order: hip +0.1 left / -0.1 right, thigh 0.8 front /
1.0 rear, calf -1.5."""

# ---------------------------------------------------------------------------
# Limits (Unitree go2_description URDF)
# ---------------------------------------------------------------------------
_HIP_RANGE = (-1.0472, 1.0472)
_FRONT_THIGH_RANGE = (-1.5708, 3.4907)
_REAR_THIGH_RANGE = (-0.5236, 4.5379)
_CALF_RANGE = (-2.7227, -0.83776)
_RANGES = [
    r for front in (True, True, False, False)
    for r in (_HIP_RANGE, _FRONT_THIGH_RANGE if front else _REAR_THIGH_RANGE, _CALF_RANGE)
]

JOINT_LOWER = _frozen([r[0] for r in _RANGES])
"""Lower joint position limits (rad), tree order (URDF)."""
JOINT_UPPER = _frozen([r[1] for r in _RANGES])
"""Upper joint position limits (rad), tree order (URDF)."""

EFFORT_LIMIT = _frozen([23.7, 23.7, 45.43] * 4)
"""Motor torque limits (N m): 23.7 hip/thigh, 45.43 calf (current URDF; older 35.55).
Also written as ``actuatorfrcrange`` in the MJCF (Newton ``joint_effort_limit``); Newton
does not clamp ``control.joint_f``, so the PD kernel must clip with these."""

VELOCITY_LIMIT = _frozen([30.1, 30.1, 15.7] * 4)
"""Joint speed limits (rad/s): 30.1 hip/thigh, 15.7 calf (current URDF; older calf
20.07). For reference only: MuJoCo has no joint velocity limit, so it is not in the MJCF, and
neither the PD kernel nor the paper's rewards use it, so a joint can exceed it in simulation
(the torque limits bound how fast)."""

ARMATURE = _frozen([0.01] * 12)
"""Joint armature (kg m^2), as in the MJCF (Menagerie value)."""

JOINT_DAMPING = _frozen([0.1] * 12)
"""Passive viscous joint damping (N m s/rad), as in the MJCF (small, project choice)."""

# ---------------------------------------------------------------------------
# Control (legged_gym-style Go2 trainers; SLR paper)
# ---------------------------------------------------------------------------
KP = 20.0
"""PD stiffness (N m/rad)."""
KD = 0.5
"""PD damping (N m s/rad)."""
ACTION_SCALE = 0.25
"""Joint target = DEFAULT_JOINT_POS + ACTION_SCALE * action (rad)."""
SIM_DT = 0.005
"""Physics step (s), also the MJCF ``timestep``."""
DECIMATION = 4
"""Physics steps per policy step (50 Hz policy)."""

# ---------------------------------------------------------------------------
# Geometry / mass (from the MJCF; checked in tests/test_go2_model.py)
# ---------------------------------------------------------------------------
STANDING_HEIGHT = 0.32
"""Base height (m) over flat ground in the default pose. Forward kinematics with a level
base gives 0.3235 (front feet) and 0.3139 (rear feet) from base origin to sphere bottom;
on flat ground the base pitches ~1.2 deg nose-up and sits at ~0.32. Also the SLR
base-height reward target."""

SPAWN_HEIGHT = 0.42
"""Initial base height (m) at reset: ~0.1 m drop onto flat ground."""

TOTAL_MASS = 15.205
"""Sum of body masses (kg): base 6.921 + 4 x (hip 0.678 + thigh 1.152 + calf 0.241)."""

BASE_MASS = 6.921
"""Mass of the base (trunk) body (kg), which the payload randomisation adds to."""

FOOT_RADIUS = 0.022
"""Foot sphere radius (m)."""

FOOT_OFFSET = _frozen([-0.002, 0.0, -0.213])
"""Foot sphere centre in the calf body frame (m)."""

FOOT_FRICTION = 0.8
"""Foot sliding friction coefficient (MJCF ``friction`` / Newton ``shape_material_mu``)."""
BODY_FRICTION = 0.6
"""Sliding friction of all other robot geoms."""

# ---------------------------------------------------------------------------
# Unitree SDK order (FR, FL, RR, RL)
# ---------------------------------------------------------------------------
SDK_LEGS: tuple[str, ...] = ("FR", "FL", "RR", "RL")
SDK_JOINT_NAMES: tuple[str, ...] = tuple(
    f"{leg}_{part}_joint" for leg in SDK_LEGS for part in ("hip", "thigh", "calf")
)
"""Joint names in Unitree SDK / motor order (LowCmd/LowState ``motor_cmd[i]``)."""

SDK_FROM_TREE = _frozen([JOINT_NAMES.index(n) for n in SDK_JOINT_NAMES], dtype=np.int64)
"""Gather index from tree order to SDK order: ``x_sdk = x_tree[..., SDK_FROM_TREE]``.
Entry ``i`` is the tree index of SDK joint ``i`` (so ``SDK_FROM_TREE[0]`` is the tree
index of ``FR_hip_joint``)."""

TREE_FROM_SDK = _frozen([SDK_JOINT_NAMES.index(n) for n in JOINT_NAMES], dtype=np.int64)
"""Gather index from SDK order to tree order: ``x_tree = x_sdk[..., TREE_FROM_SDK]``.
Inverse permutation of ``SDK_FROM_TREE`` (here the two coincide: the swap is a left/right
exchange)."""
