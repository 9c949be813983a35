"""Privileged quantities e_t for the baselines that may use them (never for SLR's policy).

Layout of ``privileged`` (``PRIVILEGED_DIM = 10``): friction coefficient (1), restitution (1),
foot heights above the terrain [m] (4, FL FR RL RR), foot contacts (4, 0 or 1).
"""

from __future__ import annotations

import warp as wp

from slr_warp.robots.go2 import FOOT_COUNT

from .terrain_height import terrain_height_at

PRIVILEGED_DIM = 2 + 2 * FOOT_COUNT


@wp.kernel
def privileged_kernel(
    heights: wp.array2d[wp.float32],
    origin_x: float,
    origin_y: float,
    inv_scale: float,
    foot_pos_w: wp.array2d[wp.vec3],
    foot_radius: float,
    foot_contact: wp.array2d[wp.int32],
    friction: wp.array[float],
    nominal_friction: float,
    restitution: wp.array[float],
    done: wp.array[wp.int32],
    only_done: int,
    # outputs
    foot_height: wp.array2d[float],
    privileged: wp.array2d[float],
):
    """Assemble e_t (N, 10) and the foot heights (N, 4) [m, sole above ground]; launch dim N.

    ``friction[env] < 0`` means not randomised: ``nominal_friction`` is reported instead.
    With ``only_done`` set, only envs with ``done[env] != 0`` (just reset, spawned in the air, their
    foot contacts cleared by the contact feature) are written.
    """
    env = wp.tid()
    fresh = done[env] != 0
    if only_done != 0 and not fresh:
        return
    mu = friction[env]
    if mu < 0.0:
        mu = nominal_friction
    privileged[env, 0] = mu
    privileged[env, 1] = restitution[env]
    for f in range(FOOT_COUNT):
        p = foot_pos_w[env, f]
        ground = terrain_height_at(heights, origin_x, origin_y, inv_scale, p[0], p[1])
        h = p[2] - foot_radius - ground
        contact = foot_contact[env, f]
        foot_height[env, f] = h
        privileged[env, 2 + f] = h
        privileged[env, 2 + FOOT_COUNT + f] = float(contact)
