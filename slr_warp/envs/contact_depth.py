"""Clamp implausibly deep contacts of one solver, inside MuJoCo-Warp's step.

See ``kernels/contact_depth.py`` for why. MuJoCo-Warp has no hook between collision detection
and constraint construction, so the clamp is installed by wrapping its collision function
(``mujoco_warp._src.collision_driver.collision``, which ``forward.fwd_position`` calls through the
module) once per process. The wrapper acts only on the MuJoCo-Warp models registered here (one
per env), so other models in the same process (an unlimited env, a sim-to-sim check) are
untouched. The clamp is one kernel launch per substep and is captured with the env's graph.
"""

from __future__ import annotations

import weakref

import numpy as np
import warp as wp

from mujoco_warp._src import collision_driver
from slr_warp.kernels.contact_depth import clamp_contact_depth_kernel

NO_LIMIT = 1.0e6
"""``max_depth`` of geoms that set no limit (the terrain) [m]."""

_limits: dict[int, "ContactDepthLimit"] = {}
_original_collision = None


def _collision_with_depth_limit(m, d, *args, **kwargs):
    _original_collision(m, d, *args, **kwargs)
    limit = _limits.get(id(m))
    if limit is not None:
        limit.apply(d)


def _install() -> None:
    global _original_collision
    if _original_collision is None:
        _original_collision = collision_driver.collision
        collision_driver.collision = _collision_with_depth_limit


class ContactDepthLimit:
    """Clamp contact depths of ``solver`` (a ``newton.solvers.SolverMuJoCo``) to ``factor`` x the
    bounding radius of the robot geom in the pair.

    ``factor`` > 0. Geoms of the world body (the terrain: heightfield or plane) set no limit.
    ``clamped_count`` (1, int) counts the clamped contacts since the env was built.
    """

    def __init__(self, solver, factor: float, device: str):
        if not factor > 0.0:
            raise ValueError(f"the contact depth limit factor must be positive, got {factor}")
        mj_model = solver.mj_model
        max_depth = np.asarray(mj_model.geom_rbound, dtype=np.float32) * np.float32(factor)
        max_depth[np.asarray(mj_model.geom_bodyid) == 0] = NO_LIMIT
        self.max_depth = wp.array(max_depth, dtype=float, device=device)
        self.clamped_count = wp.zeros(1, dtype=int, device=device)
        _install()
        # the entry leaves with its model, before the model's id can be reused
        _limits[id(solver.mjw_model)] = self
        weakref.finalize(solver.mjw_model, _limits.pop, id(solver.mjw_model), None)

    def apply(self, d) -> None:
        """Clamp the contacts in MuJoCo-Warp data ``d`` (after its collision detection)."""
        wp.launch(
            clamp_contact_depth_kernel,
            dim=d.naconmax,
            inputs=[d.nacon, d.contact.geom, self.max_depth],
            outputs=[d.contact.dist, self.clamped_count],
            device=self.max_depth.device,
        )
