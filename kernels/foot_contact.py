"""Foot-sphere contacts with the terrain heightfield as a surface, one or two contacts per foot.

MuJoCo-Warp collides a geom with a heightfield by running GJK/EPA against each triangular prism
under the geom and keeps up to four of the prisms' contacts. A foot sphere (2.2 cm) near a cell
edge overlaps two or three prisms, so it costs ~3 GJK/EPA runs per substep (92-94% of the
heightfield GJK runs of a walking Go2) and gets one contact per prism, some with normals tilted
10-25 degrees where the sphere pokes through a prism's vertical side wall.

Here the heightfield is the surface it samples, two triangles per cell split along the same
diagonal as MuJoCo's prisms (from sample (c, r) to (c + 1, r + 1)), and a foot gets one contact,
two in a concave crease:

- centre above the surface: the closest point ``p`` of the surface to the centre ``q``; distance
  |q - p| - radius, normal (q - p) / |q - p| (from the terrain to the foot);
- centre below the surface (a penetration deeper than the radius): the face of the triangle under
  the centre; distance (q - a) . n - radius < -radius, normal the face normal n;
- a concave crease (the foot of a stair riser, a valley): with the centre above the surface, the
  nearest point ``p2`` of the triangles whose closest point lies in front of the first contact's
  tangent plane ((p2 - p) . n > 0) and whose normal turns more than ``CREASE_COS`` from it gives a
  second contact the same way. On a plane or a convex ridge no such point exists (the other
  triangles' closest points lie in or behind the tangent plane), so there the foot keeps one.

A centre outside the field's xy extent gets no contact (MuJoCo-Warp's edge prisms would still
touch a sphere overhanging the border by up to its radius); the terrain's flat border keeps
robots away from the edge.

The contact is written like MuJoCo-Warp's own (``write_contact``, material and margins mixed by
``contact_margin_gap`` / ``contact_material_params`` for the (heightfield, foot) geom pair), so
the constraint solver, the contact flags and the depth clamp see it as any other contact.
"""

from __future__ import annotations

import warp as wp
from mujoco_warp._src.collision_core import contact_margin_gap, contact_material_params, write_contact
from mujoco_warp._src.math import make_frame
from mujoco_warp._src.types import vec5

MIN_NORM = 1.0e-9
"""Below this |q - p| [m] the centre lies on the surface and the face normal is used."""
CREASE_COS = 0.985
"""A second contact's normal turns from the first's by more than ~10 degrees (cos < this)."""
IN_FRONT = 1.0e-6
"""A second contact's surface point lies this far [m] in front of the first's tangent plane."""


@wp.func
def closest_point_on_triangle(p: wp.vec3, a: wp.vec3, b: wp.vec3, c: wp.vec3) -> wp.vec3:
    """The point of triangle (a, b, c) nearest to ``p``: the vertex, edge or face region that
    holds p's projection, decided from barycentric dot products (no division unless on an edge or
    the face)."""
    ab = b - a
    ac = c - a
    ap = p - a
    d1 = wp.dot(ab, ap)
    d2 = wp.dot(ac, ap)
    if d1 <= 0.0 and d2 <= 0.0:
        return a
    bp = p - b
    d3 = wp.dot(ab, bp)
    d4 = wp.dot(ac, bp)
    if d3 >= 0.0 and d4 <= d3:
        return b
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        return a + ab * (d1 / (d1 - d3))
    cp = p - c
    d5 = wp.dot(ab, cp)
    d6 = wp.dot(ac, cp)
    if d6 >= 0.0 and d5 <= d6:
        return c
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        return a + ac * (d2 / (d2 - d6))
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)))
    inv = 1.0 / (va + vb + vc)
    return a + ab * (vb * inv) + ac * (vc * inv)


@wp.func
def hfield_vertex(data: wp.array[float], adr: int, ncol: int, c: int, r: int, dx: float, dy: float,
                  size: wp.vec4) -> wp.vec3:
    """Sample (column c, row r) of a MuJoCo heightfield in its geom frame [m]."""
    return wp.vec3(dx * float(c) - size[0], dy * float(r) - size[1], data[adr + r * ncol + c] * size[2])


@wp.func
def _keep_nearer(q: wp.vec3, p: wp.vec3, best: float, best_p: wp.vec3, crease: bool, first: wp.vec3,
                 first_normal: wp.vec3):
    """(|q - p|^2, p) if surface point ``p`` is nearer to ``q`` than ``best`` (and, with ``crease``,
    lies in front of the first contact's tangent plane with a normal turned more than
    ``CREASE_COS`` from ``first_normal``), else (best, best_p)."""
    d = wp.length_sq(q - p)
    if d >= best:
        return best, best_p
    if crease:
        if wp.dot(p - first, first_normal) <= IN_FRONT:
            return best, best_p
        if d <= MIN_NORM * MIN_NORM or wp.dot(q - p, first_normal) >= CREASE_COS * wp.sqrt(d):
            return best, best_p
    return d, p


@wp.func
def _nearest_surface_point(q: wp.vec3, r_reach: float, crease: bool, first: wp.vec3, first_normal: wp.vec3,
                           data: wp.array[float], adr: int, nrow: int, ncol: int, dx: float, dy: float,
                           size: wp.vec4):
    """(|q - p|^2, p) for the nearest closest point p of the triangles of the cells within
    ``r_reach`` [m] of ``q`` in xy (heightfield frame), filtered as :func:`_keep_nearer`;
    (1e30, q) when none qualifies."""
    c0 = wp.max(0, int(wp.floor((q[0] - r_reach + size[0]) / dx)))
    c1 = wp.min(ncol - 2, int(wp.floor((q[0] + r_reach + size[0]) / dx)))
    r0 = wp.max(0, int(wp.floor((q[1] - r_reach + size[1]) / dy)))
    r1 = wp.min(nrow - 2, int(wp.floor((q[1] + r_reach + size[1]) / dy)))
    best = float(1.0e30)
    best_p = q
    for r in range(r0, r1 + 1):
        for c in range(c0, c1 + 1):
            v00 = hfield_vertex(data, adr, ncol, c, r, dx, dy, size)
            v11 = hfield_vertex(data, adr, ncol, c + 1, r + 1, dx, dy, size)
            v01 = hfield_vertex(data, adr, ncol, c, r + 1, dx, dy, size)
            v10 = hfield_vertex(data, adr, ncol, c + 1, r, dx, dy, size)
            best, best_p = _keep_nearer(q, closest_point_on_triangle(q, v01, v00, v11), best, best_p, crease,
                                        first, first_normal)
            best, best_p = _keep_nearer(q, closest_point_on_triangle(q, v00, v11, v10), best, best_p, crease,
                                        first, first_normal)
    return best, best_p


@wp.func
def sphere_hfield_contact(q: wp.vec3, radius: float, reach: float, data: wp.array[float], adr: int,
                          nrow: int, ncol: int, size: wp.vec4):
    """Contact of a sphere (centre ``q`` in the heightfield's frame [m], ``radius`` [m]) with the
    heightfield surface, searched over the cells within ``radius + reach`` [m] of the centre.

    Returns (found, distance [m], normal, surface point) in the heightfield frame; found is False
    when the centre lies outside the field or no cell is in reach.
    """
    dx = 2.0 * size[0] / float(ncol - 1)
    dy = 2.0 * size[1] / float(nrow - 1)
    u = (q[0] + size[0]) / dx
    v = (q[1] + size[1]) / dy
    no = wp.vec3(0.0, 0.0, 1.0)
    if u < 0.0 or v < 0.0 or u > float(ncol - 1) or v > float(nrow - 1):
        return False, 0.0, no, q
    # the cell under the centre, and whether the centre lies below its triangle
    cu = wp.min(int(wp.floor(u)), ncol - 2)
    rv = wp.min(int(wp.floor(v)), nrow - 2)
    a = hfield_vertex(data, adr, ncol, cu, rv, dx, dy, size)
    d = hfield_vertex(data, adr, ncol, cu + 1, rv + 1, dx, dy, size)
    if v - float(rv) > u - float(cu):
        e = hfield_vertex(data, adr, ncol, cu, rv + 1, dx, dy, size)
        face = wp.cross(a - e, d - e)  # triangle (c, r+1), (c, r), (c+1, r+1)
    else:
        e = hfield_vertex(data, adr, ncol, cu + 1, rv, dx, dy, size)
        face = wp.cross(d - a, e - a)  # triangle (c, r), (c+1, r+1), (c+1, r)
    face = wp.normalize(face)
    if face[2] < 0.0:
        face = -face
    below = wp.dot(q - a, face)
    if below < 0.0:
        return True, below - radius, face, q - face * below
    # centre above the surface: nearest point over the triangles in reach
    best, best_p = _nearest_surface_point(q, radius + reach, False, q, no, data, adr, nrow, ncol, dx, dy, size)
    gap = wp.sqrt(best)
    normal = face
    if gap > MIN_NORM:
        normal = (q - best_p) / gap
    return True, gap - radius, normal, best_p


@wp.func
def sphere_hfield_crease_contact(q: wp.vec3, radius: float, reach: float, first: wp.vec3, first_normal: wp.vec3,
                                 data: wp.array[float], adr: int, nrow: int, ncol: int, size: wp.vec4):
    """The second contact of a sphere (centre ``q`` above the surface, heightfield frame [m]) in a
    concave crease, given the first contact's surface point ``first`` and normal: the nearest
    closest point of the triangles within ``radius + reach`` that lies in front of the first
    contact's tangent plane with a normal turned more than ``CREASE_COS`` from it.

    Returns (found, distance [m], normal, surface point) as :func:`sphere_hfield_contact`.
    """
    dx = 2.0 * size[0] / float(ncol - 1)
    dy = 2.0 * size[1] / float(nrow - 1)
    best, best_p = _nearest_surface_point(q, radius + reach, True, first, first_normal, data, adr, nrow, ncol,
                                          dx, dy, size)
    if best >= 1.0e30:
        return False, 0.0, first_normal, q
    gap = wp.sqrt(best)
    return True, gap - radius, (q - best_p) / gap, best_p


@wp.kernel
def foot_hfield_contact_kernel(
    hfield_geom: int,
    foot_geom: wp.array[int],
    geom_dataid: wp.array2d[int],
    geom_size: wp.array2d[wp.vec3],
    hfield_size: wp.array[wp.vec4],
    hfield_nrow: wp.array[int],
    hfield_ncol: wp.array[int],
    hfield_adr: wp.array[int],
    hfield_data: wp.array[float],
    geom_condim: wp.array[int],
    geom_priority: wp.array[int],
    geom_solmix: wp.array2d[float],
    geom_solref: wp.array2d[wp.vec2],
    geom_solimp: wp.array2d[vec5],
    geom_friction: wp.array2d[wp.vec3],
    geom_margin: wp.array2d[float],
    geom_gap: wp.array2d[float],
    geom_adhesion: wp.array2d[float],
    pair_dim: wp.array[int],
    pair_solref: wp.array2d[wp.vec2],
    pair_solreffriction: wp.array2d[wp.vec2],
    pair_solimp: wp.array2d[vec5],
    pair_margin: wp.array2d[float],
    pair_gap: wp.array2d[float],
    pair_adhesion: wp.array2d[float],
    pair_friction: wp.array2d[vec5],
    geom_xpos: wp.array2d[wp.vec3],
    geom_xmat: wp.array2d[wp.mat33],
    naconmax: int,
    # outputs
    contact_dist: wp.array[float],
    contact_pos: wp.array[wp.vec3],
    contact_frame: wp.array[wp.mat33],
    contact_includemargin: wp.array[float],
    contact_friction: wp.array[vec5],
    contact_solref: wp.array[wp.vec2],
    contact_solreffriction: wp.array[wp.vec2],
    contact_solimp: wp.array[vec5],
    contact_dim: wp.array[int],
    contact_geom: wp.array[wp.vec2i],
    contact_efc_address: wp.array2d[int],
    contact_worldid: wp.array[int],
    contact_type: wp.array[int],
    contact_geomcollisionid: wp.array[int],
    contact_adhesion: wp.array[float],
    nacon: wp.array[int],
):
    """Append the contact of foot sphere ``foot_geom[k]`` of world ``w`` with heightfield geom
    ``hfield_geom`` (and its second contact in a concave crease) to MuJoCo-Warp's contact arrays
    (launch dim (nworld, len(foot_geom))).

    Model arrays are MuJoCo-Warp's (``m.geom_*``, ``m.hfield_*``, ``m.pair_*``), ``geom_xpos`` (nworld,
    ngeom) [m] and ``geom_xmat`` (nworld, ngeom) are ``d.geom_xpos`` / ``d.geom_xmat`` after the
    kinematics; the outputs are ``d.contact.*`` and ``d.nacon``. A contact is written when its
    distance is below the pair's margin + gap, as MuJoCo-Warp does.
    """
    w, k = wp.tid()
    g = foot_geom[k]
    geoms = wp.vec2i(hfield_geom, g)
    margin, gap = contact_margin_gap(geom_margin, geom_gap, pair_margin, pair_gap, geoms, -1, w)
    hf = geom_dataid[w % geom_dataid.shape[0], hfield_geom]
    radius = geom_size[w % geom_size.shape[0], g][0]
    hf_pos = geom_xpos[w, hfield_geom]
    hf_mat = geom_xmat[w, hfield_geom]
    q = wp.transpose(hf_mat) @ (geom_xpos[w, g] - hf_pos)
    found, dist, normal, surface = sphere_hfield_contact(
        q, radius, margin + gap, hfield_data, hfield_adr[hf], hfield_nrow[hf], hfield_ncol[hf], hfield_size[hf]
    )
    if not found or dist >= margin + gap:
        return
    condim, friction, solref, solreffriction, solimp, adhesion = contact_material_params(
        geom_condim, geom_priority, geom_solmix, geom_solref, geom_solimp, geom_friction, geom_adhesion,
        pair_dim, pair_solref, pair_solreffriction, pair_solimp, pair_adhesion, pair_friction, geoms, -1, w,
    )
    for i in range(2):
        if i == 1:
            if dist <= -radius:  # the centre lies below the surface: the face contact alone
                return
            found, dist, normal, surface = sphere_hfield_crease_contact(
                q, radius, margin + gap, surface, normal, hfield_data, hfield_adr[hf], hfield_nrow[hf],
                hfield_ncol[hf], hfield_size[hf],
            )
            if not found or dist >= margin + gap:
                return
        normal_world = hf_mat @ normal
        # midway between the surface point and the sphere's deepest point, as MuJoCo places contacts
        pos_local = 0.5 * (surface + q - normal * radius)
        write_contact(
            naconmax, 0, dist, hf_mat @ pos_local + hf_pos, make_frame(normal_world), margin, gap, condim,
            friction, solref, solreffriction, solimp, adhesion, geoms, wp.vec2i(-1, -1), w,
            contact_dist, contact_pos, contact_frame, contact_includemargin, contact_friction, contact_solref,
            contact_solreffriction, contact_solimp, contact_dim, contact_geom, contact_efc_address,
            contact_worldid, contact_type, contact_geomcollisionid, contact_adhesion, nacon,
        )
