"""The contact pass: trunk and foot flags from MuJoCo-Warp-shaped contact arrays."""

import numpy as np
import warp as wp

from slr_warp.kernels.contacts import TRUNK_CLASS, contact_flags_kernel


def test_contact_flags():
    # geom classes: 1, 2 trunk; 6, 10, 14, 18 feet FL FR RL RR; the rest (0 = ground) none
    geom_class = -np.ones(19, np.int32)
    geom_class[[1, 2]] = TRUNK_CLASS
    geom_class[[6, 10, 14, 18]] = [0, 1, 2, 3]
    contacts = [  # (geom pair, world, distance)
        ((0, 1), 0, -0.001),   # trunk of world 0 touches
        ((0, 6), 0, -0.002),   # FL foot of world 0
        ((10, 0), 1, 0.0),     # FR foot of world 1, just touching (distance 0 counts)
        ((0, 3), 1, -0.01),    # a leg geom: neither
        ((2, 0), 2, 0.002),    # trunk of world 2 but separated
        ((0, 1), -1, -0.01),   # the global world (-1, e.g. ground-ground): no env to flag
        ((6, 0), 3, -0.01),    # a world index past the envs: ignored, not written out of bounds
        ((0, 18), 2, -0.01),   # beyond the contact count: ignored
    ]
    geoms = np.array([c[0] for c in contacts], np.int32)
    worlds = np.array([c[1] for c in contacts], np.int32)
    dist = np.array([c[2] for c in contacts], np.float32)
    # the outputs are views into one more row on each side, so that a write for world -1 or 3 shows
    trunk_rows, feet_rows = wp.zeros(5, dtype=wp.int32), wp.zeros((5, 4), dtype=wp.int32)
    trunk, feet = trunk_rows[1:4], feet_rows[1:4]
    wp.launch(contact_flags_kernel, dim=len(contacts),
              inputs=[wp.array([7], dtype=int), wp.array(geoms, dtype=wp.vec2i), wp.array(worlds, dtype=int),
                      wp.array(dist), wp.array(geom_class, dtype=wp.int32)],
              outputs=[trunk, feet])
    np.testing.assert_array_equal(trunk.numpy(), [1, 0, 0])
    np.testing.assert_array_equal(feet.numpy(), [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 0]])
    np.testing.assert_array_equal(trunk_rows.numpy()[[0, 4]], 0)
    np.testing.assert_array_equal(feet_rows.numpy()[[0, 4]], 0)
