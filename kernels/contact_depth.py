"""Bound the penetration depth of MuJoCo-Warp's contacts, between collision and the constraints.

MuJoCo-Warp collides geoms with a heightfield by running GJK/EPA against every triangular prism
under the geom. Now and then (most often for the thigh boxes, also for foot spheres and calf
capsules) this returns a contact far deeper than the geom is large: -0.9 m to -6 m, with a
sideways normal, from a state that touched the ground by millimetres. The constraint solver then
pushes the robot out of a metre-deep "penetration" in one 5 ms substep: base speeds of 20-240 m/s,
joint speeds above 1000 rad/s, a diverged world (12 of 128 worlds within 300 steps of a trained
policy on rough terrain, without the clamp).

No real contact of a geom can be deeper than the geom's own extent, so each contact's depth is
clamped to a per-geom limit (``max_depth``, a multiple of the robot geom's bounding radius):
a genuine deep contact still pushes out (with a bounded depth) and a bogus one gives at most a
bounded push. Clamping, not dropping: a foot pressed truly deeper than its limit keeps its contact
and does not sink through the terrain.
"""

from __future__ import annotations

import warp as wp


@wp.kernel
def clamp_contact_depth_kernel(
    contact_count: wp.array[int],
    contact_geom: wp.array[wp.vec2i],
    max_depth: wp.array[float],
    # outputs
    contact_dist: wp.array[float],
    clamped_count: wp.array[int],
):
    """Raise ``contact_dist`` [m] (negative = penetration) to ``-min(max_depth[g0], max_depth[g1])``.

    ``contact_count`` (1): the contacts in use; ``contact_geom`` (naconmax, 2) geom ids; ``max_depth``
    (ngeom) [m], a large value for geoms that set no limit (the terrain). ``contact_dist`` is
    modified in place; ``clamped_count`` (1) accumulates the number of clamped contacts. Launch dim
    naconmax.
    """
    c = wp.tid()
    if c >= contact_count[0]:
        return
    g = contact_geom[c]
    limit = wp.min(max_depth[g[0]], max_depth[g[1]])
    if contact_dist[c] < -limit:
        contact_dist[c] = -limit
        wp.atomic_add(clamped_count, 0, 1)
