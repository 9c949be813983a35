"""Clamp implausibly deep contacts of one solver, inside MuJoCo-Warp's step.

See ``kernels/contact_depth.py`` for why. The clamp runs as a collision hook
(:mod:`slr_warp.envs.collision_hooks`), after every other hook that adds contacts: one kernel
launch per substep, captured with the env's graph.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from slr_warp.envs.collision_hooks import add_collision_hook
from slr_warp.kernels.contact_depth import clamp_contact_depth_kernel

NO_LIMIT = 1.0e6
"""``max_depth`` of geoms that set no limit (the terrain) [m]."""

CLAMP_ORDER = 100
"""Hook order of the clamp: after the hooks that add contacts."""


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
        add_collision_hook(solver.mjw_model, self.apply, CLAMP_ORDER)

    def apply(self, m, d) -> None:
        """Clamp the contacts in MuJoCo-Warp data ``d`` of model ``m`` (after its collision detection)."""
        wp.launch(
            clamp_contact_depth_kernel,
            dim=d.naconmax,
            inputs=[d.nacon, d.contact.geom, self.max_depth],
            outputs=[d.contact.dist, self.clamped_count],
            device=self.max_depth.device,
        )
