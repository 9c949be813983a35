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
SITE_EPISODE_START = wp.constant(8)

# hash multipliers, typed uint32 so the generated code does not narrow them through int32
_MUL_SEED = wp.constant(wp.uint32(2654435761))
_MUL_COUNTER = wp.constant(wp.uint32(2246822519))
_MUL_SITE = wp.constant(wp.uint32(3266489917))


@wp.func
def stream_seed(seed: int, counter: int, site: int) -> int:
    """32-bit seed of draw ``site`` at call ``counter`` (multiply-xorshift hash, wrapping uint32)."""
    h = wp.uint32(seed) * _MUL_SEED
    h = h ^ (wp.uint32(counter) * _MUL_COUNTER)
    h = h ^ (wp.uint32(site) * _MUL_SITE)
    h = h ^ (h >> wp.uint32(15))
    h = h * _MUL_COUNTER
    h = h ^ (h >> wp.uint32(13))
    return wp.int32(h)


@wp.kernel
def advance_counter_kernel(
    # outputs
    counter: wp.array[int],
):
    """Increment the device-side call counter of the streams (captured in the step graph)."""
    counter[0] = counter[0] + 1
