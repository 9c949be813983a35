"""Foot-terrain contacts from this project's kernel instead of MuJoCo-Warp's prism collision.

See ``kernels/foot_contact.py`` for the contact. :class:`FootSurfaceContact` takes the
(heightfield, foot) geom pairs out of MuJoCo-Warp's broadphase list, so its narrowphase never
runs GJK/EPA for a foot on the heightfield, and adds one contact per foot (two in a concave
crease) as a collision hook (:mod:`slr_warp.envs.collision_hooks`), before the depth clamp. The
other robot geoms still collide through MuJoCo-Warp.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from mujoco_warp._src.math import upper_tri_index
from mujoco_warp._src.types import EnableBit, GeomType
from slr_warp.envs.collision_hooks import add_collision_hook
from slr_warp.kernels.foot_contact import foot_hfield_contact_kernel

FOOT_CONTACT_ORDER = 10
"""Hook order: before the depth clamp (``contact_depth.CLAMP_ORDER``)."""


def _remove_pairs(mjw_model, hfield_geom: int, foot_geoms: list[int], device: str) -> None:
    """Drop the (hfield_geom, foot) pairs from MuJoCo-Warp's broadphase pair lists.

    Raises ValueError when a foot has no such pair (it does not collide with the terrain) or the
    pair is an explicit ``<pair>`` or feeds a collision sensor, which the kernel does not serve."""
    feet = set(foot_geoms)
    pairs = mjw_model.nxn_geom_pair_filtered.numpy()
    pairids = mjw_model.nxn_pairid_filtered.numpy()
    drop = np.array([(a == hfield_geom and b in feet) or (b == hfield_geom and a in feet)
                     for a, b in pairs.tolist()], dtype=bool)
    found = {int(g) for g in pairs[drop].ravel()} - {hfield_geom}
    if found != feet:
        raise ValueError(f"foot geoms {sorted(feet - found)} do not collide with the heightfield in MuJoCo-Warp's "
                         "model, so there is no contact to replace (use foot_contact = 'prism')")
    if (pairids[drop, 0] >= 0).any() or (pairids[drop, 1] >= 0).any():
        raise ValueError("a heightfield-foot pair is an explicit MuJoCo <pair> or feeds a collision sensor; "
                         "the surface foot contact serves neither (use foot_contact = 'prism')")
    mjw_model.nxn_geom_pair_filtered = wp.array(pairs[~drop], dtype=wp.vec2i, device=device)
    mjw_model.nxn_pairid_filtered = wp.array(pairids[~drop], dtype=wp.vec2i, device=device)
    # the sweep-and-prune broadphase reads the full table: mark the pairs excluded (-2) there too
    full = mjw_model.nxn_pairid.numpy()
    for g in feet:
        full[upper_tri_index(int(mjw_model.ngeom), min(g, hfield_geom), max(g, hfield_geom))] = (-2, -1)
    mjw_model.nxn_pairid = wp.array(full, dtype=wp.vec2i, device=device)


class FootSurfaceContact:
    """Collide the foot spheres ``foot_geoms`` (MuJoCo geom ids) of ``solver`` (a
    ``newton.solvers.SolverMuJoCo``) with its heightfield as a surface, one contact per foot (two
    in a concave crease).

    Raises ValueError when the model has no heightfield geom, more than one, a foot that is not
    a sphere or does not collide with the heightfield, or MuJoCo's sleeping is on (its second,
    incremental collision pass would add the contacts twice). ``removed_pairs`` is the number of
    broadphase pairs taken from MuJoCo-Warp (one per foot).
    """

    def __init__(self, solver, foot_geoms, device: str):
        m = solver.mjw_model
        geom_type = m.geom_type.numpy()
        hfields = np.flatnonzero(geom_type == int(GeomType.HFIELD))
        if len(hfields) != 1:
            raise ValueError(f"the foot surface contact needs exactly one heightfield geom, the model has {len(hfields)}")
        foot_geoms = [int(g) for g in foot_geoms]
        not_spheres = [g for g in foot_geoms if geom_type[g] != int(GeomType.SPHERE)]
        if not_spheres:
            raise ValueError(f"the foot surface contact needs sphere feet; geoms {not_spheres} are not spheres")
        if int(m.opt.enableflags) & int(EnableBit.SLEEP):
            raise ValueError("the foot surface contact does not support MuJoCo's sleeping (opt.enableflags SLEEP)")
        self.hfield_geom = int(hfields[0])
        self.foot_geoms = wp.array(foot_geoms, dtype=int, device=device)
        self.device = device
        _remove_pairs(m, self.hfield_geom, foot_geoms, device)
        self.removed_pairs = len(foot_geoms)
        add_collision_hook(m, self.apply, FOOT_CONTACT_ORDER)

    def apply(self, m, d) -> None:
        """Append the foot contacts to MuJoCo-Warp data ``d`` of model ``m`` (after its collision detection)."""
        c = d.contact
        wp.launch(
            foot_hfield_contact_kernel,
            dim=(d.nworld, self.foot_geoms.shape[0]),
            inputs=[
                self.hfield_geom, self.foot_geoms, m.geom_dataid, m.geom_size, m.hfield_size, m.hfield_nrow,
                m.hfield_ncol, m.hfield_adr, m.hfield_data, m.geom_condim, m.geom_priority, m.geom_solmix,
                m.geom_solref, m.geom_solimp, m.geom_friction, m.geom_margin, m.geom_gap, m.geom_adhesion,
                m.pair_dim, m.pair_solref, m.pair_solreffriction, m.pair_solimp, m.pair_margin, m.pair_gap,
                m.pair_adhesion, m.pair_friction, d.geom_xpos, d.geom_xmat, d.naconmax,
            ],
            outputs=[
                c.dist, c.pos, c.frame, c.includemargin, c.friction, c.solref, c.solreffriction, c.solimp,
                c.dim, c.geom, c.efc_address, c.worldid, c.type, c.geomcollisionid, c.adhesion, d.nacon,
            ],
            device=self.device,
        )
