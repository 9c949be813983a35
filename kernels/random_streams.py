"""Counter-based random streams for the kernels.

A draw site (commands, observation noise, ...) seeds ``wp.rand_init`` with a 32-bit hash of the
run's seed, a call counter (the env's step counter, or how often the model was resampled) and the
site, and uses the env (and element) index as the offset. Same seed -> same draws; no two calls or
sites share a stream, and no offset arithmetic can overflow however long the run.
"""

from __future__ import annotations

import warp as wp

SITE_COMMANDS = wp.constant(1)
SITE_OBS_NOISE = wp.constant(2)
SITE_RESET = wp.constant(3)
SITE_MODEL = wp.constant(4)
SITE_ACTUATION = wp.constant(5)
SITE_PUSH = wp.constant(6)
SITE_FORCE = wp.constant(7)


@wp.func
def stream_seed(seed: int, counter: int, site: int) -> int:
    """32-bit seed of draw ``site`` at call ``counter`` (multiply-xorshift hash, wrapping uint32)."""
    h = wp.uint32(seed) * wp.uint32(2654435761)
    h = h ^ (wp.uint32(counter) * wp.uint32(2246822519))
    h = h ^ (wp.uint32(site) * wp.uint32(3266489917))
    h = h ^ (h >> wp.uint32(15))
    h = h * wp.uint32(2246822519)
    h = h ^ (h >> wp.uint32(13))
    return wp.int32(h)
