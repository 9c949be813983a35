"""One pass over MuJoCo-Warp's contacts: which worlds touch the terrain with the trunk or a foot.

Every MuJoCo geom id has a class (``geom_class``, ngeom, int32): 0..3 for the feet (FL FR RL RR),
``TRUNK_CLASS`` for the trunk geoms (base box, head), -1 for the others.
"""

from __future__ import annotations

import warp as wp

from slr_warp.robots.go2 import FOOT_COUNT

TRUNK_CLASS = FOOT_COUNT
"""The class after the feet' 0 .. FOOT_COUNT - 1."""


@wp.kernel
def contact_flags_kernel(
    contact_count: wp.array[int],
    contact_geom: wp.array[wp.vec2i],
    contact_world: wp.array[int],
    contact_dist: wp.array[float],
    geom_class: wp.array[wp.int32],
    # outputs
    trunk_contact: wp.array[wp.int32],
    foot_contact: wp.array2d[wp.int32],
):
    """Flag the touching (distance <= 0) contacts of trunk and foot geoms; launch dim naconmax.

    ``trunk_contact`` (N) and ``foot_contact`` (N, 4) must be zeroed before the launch.
    """
    c = wp.tid()
    if c >= contact_count[0] or contact_dist[c] > 0.0:
        return
    w = contact_world[c]
    if w < 0 or w >= trunk_contact.shape[0]:
        return
    g = contact_geom[c]
    for side in range(2):
        if g[side] >= 0:
            k = geom_class[g[side]]
            if k == TRUNK_CLASS:
                trunk_contact[w] = 1
            elif k >= 0:
                foot_contact[w, k] = 1


@wp.kernel
def forget_contacts_kernel(
    done: wp.array[wp.int32],
    # outputs
    trunk_contact: wp.array[wp.int32],
    foot_contact: wp.array2d[wp.int32],
):
    """Clear the flags of the worlds with ``done != 0`` (just reset: the solver's contacts still
    describe their previous episode); launch dim N."""
    w = wp.tid()
    if done[w] == 0:
        return
    trunk_contact[w] = 0
    for f in range(foot_contact.shape[1]):
        foot_contact[w, f] = 0
