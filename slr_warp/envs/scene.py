"""Builds the Newton model: N Go2 worlds replicated around one global terrain shape."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

import newton
from slr_warp.kernels.contacts import TRUNK_CLASS
from slr_warp.robots import go2


CONTACT_GAP = 0.01
"""Contact detection gap [m] for robot and terrain shapes."""


@dataclass
class RobotLayout:
    """Where one robot's entries sit inside each world's slice of the model arrays.

    Per world ``w``: coordinates ``[w * coord_stride, (w + 1) * coord_stride)`` of ``joint_q``,
    dofs ``[w * dof_stride, ...)`` of ``joint_qd``/``joint_f``, bodies ``[w * body_stride, ...)``.
    """

    coord_stride: int
    dof_stride: int
    body_stride: int
    shape_stride: int
    base_body: int
    foot_bodies: tuple[int, ...]
    foot_shapes: tuple[int, ...]
    trunk_shapes: tuple[int, ...]


def _leaf(label: str) -> str:
    """Last component of a Newton label such as ``go2/worldbody/base/FL_hip``."""
    return label.rsplit("/", 1)[-1]


def build_robot_builder(spawn_height: float = go2.SPAWN_HEIGHT, non_colliding=()) -> tuple[newton.ModelBuilder, RobotLayout]:
    """One Go2 (our MJCF) in a builder, at the default pose ``spawn_height`` above the origin,
    and its layout (which checks the joint order the pose relies on).

    ``non_colliding`` names leg geoms (see :func:`slr_warp.robots.go2.leg_geoms`) that collide with nothing: they
    stay in the Newton model (drawn, same masses: the MJCF's inertials do not come from geoms)
    but are not exported to MuJoCo, so no narrowphase pair is tested for them.
    """
    robot = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(robot)
    # Newton's default contact gap (0.1 m) makes MuJoCo-Warp list every geom within 10 cm of the
    # ground as a contact (~32 per standing robot); 1 cm keeps it to the real ones.
    robot.rigid_gap = CONTACT_GAP
    robot.add_mjcf(str(go2.MJCF_PATH), floating=True)
    excluded = set(go2.leg_geoms(non_colliding))
    for i, label in enumerate(robot.shape_label):
        if _leaf(label) in excluded:
            robot.shape_flags[i] &= ~int(newton.ShapeFlags.COLLIDE_SHAPES)
    layout = robot_layout(robot)
    # The free joint comes first; the 12 hinges follow in tree order.
    robot.joint_q[:3] = [0.0, 0.0, spawn_height]
    robot.joint_q[3:7] = [0.0, 0.0, 0.0, 1.0]
    robot.joint_q[7 : 7 + go2.JOINT_COUNT] = [float(v) for v in go2.DEFAULT_JOINT_POS]
    return robot, layout


def robot_layout(robot: newton.ModelBuilder) -> RobotLayout:
    """Strides and the indices (within one world) of the base, feet and trunk shapes."""
    body_names = [_leaf(label) for label in robot.body_label]
    shape_names = [_leaf(label) for label in robot.shape_label]
    joint_names = [_leaf(label) for label in robot.joint_label]
    hinge_names = [n for n in joint_names if n in go2.JOINT_NAMES]
    if tuple(hinge_names) != go2.JOINT_NAMES:
        raise RuntimeError(f"joint order {hinge_names} differs from go2.JOINT_NAMES {go2.JOINT_NAMES}")
    base = body_names.index(go2.BASE_NAME)
    feet = tuple(body_names.index(n) for n in go2.CALF_NAMES)
    foot_shapes = tuple(shape_names.index(n) for n in go2.FOOT_NAMES)
    trunk = tuple(i for i, b in enumerate(robot.shape_body) if b == base)
    return RobotLayout(
        coord_stride=robot.joint_coord_count,
        dof_stride=robot.joint_dof_count,
        body_stride=robot.body_count,
        shape_stride=robot.shape_count,
        base_body=base,
        foot_bodies=feet,
        foot_shapes=foot_shapes,
        trunk_shapes=trunk,
    )


def build_scene(num_envs: int, device: str, terrain=None, spawn_height: float = go2.SPAWN_HEIGHT,
                non_colliding=()):
    """Finalize a model with ``num_envs`` Go2 worlds and one global terrain shape.

    ``terrain`` is None for a ground plane, or an object with ``add_to_builder(builder)`` that adds
    its global shape(s); ``non_colliding`` as in :func:`build_robot_builder`. Returns
    (model, RobotLayout).
    """
    robot, layout = build_robot_builder(spawn_height, non_colliding)
    scene = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(scene)
    scene.rigid_gap = CONTACT_GAP
    scene.replicate(robot, num_envs)
    if terrain is None:
        scene.add_ground_plane()
    else:
        terrain.add_to_builder(scene)
    model = scene.finalize(device=device)
    return model, layout


def _geom_class_map(solver: newton.solvers.SolverMuJoCo, layout: RobotLayout) -> np.ndarray:
    """int32 class per MuJoCo geom id (world 0 template): foot index 0..3, TRUNK_CLASS, or -1;
    raises RuntimeError unless every foot and trunk shape has exactly one geom."""
    geom_to_shape = solver.mjc_geom_to_newton_shape.numpy()[0]
    classes = {shape: i for i, shape in enumerate(layout.foot_shapes)}
    classes.update({shape: TRUNK_CLASS for shape in layout.trunk_shapes})
    mapping = np.array([classes.get(int(s), -1) for s in geom_to_shape], dtype=np.int32)
    if sorted(mapping[(mapping >= 0) & (mapping < TRUNK_CLASS)]) != list(range(len(layout.foot_shapes))):
        raise RuntimeError("could not find one MuJoCo geom per foot shape")
    if (mapping == TRUNK_CLASS).sum() != len(layout.trunk_shapes):
        raise RuntimeError(f"found {(mapping == TRUNK_CLASS).sum()} MuJoCo geoms for {len(layout.trunk_shapes)} trunk shapes")
    return mapping


def geom_classes(solver: newton.solvers.SolverMuJoCo, layout: RobotLayout, device: str) -> wp.array:
    """int32 class per MuJoCo geom id (world 0 template): foot index 0..3, TRUNK_CLASS, or -1."""
    return wp.array(_geom_class_map(solver, layout), dtype=wp.int32, device=device)


def geom_foot_ids(solver: newton.solvers.SolverMuJoCo, layout: RobotLayout) -> list[int]:
    """MuJoCo geom ids (world 0 template) of the foot shapes, in ``layout.foot_shapes`` order."""
    mapping = _geom_class_map(solver, layout)
    return [int(np.flatnonzero(mapping == k)[0]) for k in range(len(layout.foot_shapes))]
