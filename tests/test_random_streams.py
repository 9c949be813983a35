"""Random streams: reproducible, distinct per site and call, well spread."""

import numpy as np
import warp as wp

from slr_warp.kernels.random_streams import stream_seed


@wp.kernel
def seeds_kernel(seed: int, counters: wp.array[int], sites: wp.array[int], out: wp.array[int]):
    i = wp.tid()
    out[i] = stream_seed(seed, counters[i], sites[i])


@wp.kernel
def draws_kernel(seeds: wp.array[int], out: wp.array[float]):
    i = wp.tid()
    rng = wp.rand_init(seeds[i], 0)
    out[i] = wp.randf(rng)


def seeds(seed, counters, sites):
    out = wp.zeros(len(counters), dtype=int)
    wp.launch(seeds_kernel, dim=len(counters),
              inputs=[seed, wp.array(np.asarray(counters, np.int32), dtype=int),
                      wp.array(np.asarray(sites, np.int32), dtype=int)], outputs=[out])
    return out.numpy().copy()


def numpy_stream_seed(seed, counters, sites):
    """The hash re-computed in NumPy uint32 arithmetic (wrapping), read back as int32."""
    with np.errstate(over="ignore"):
        h = np.array([seed], np.int32).view(np.uint32) * np.uint32(2654435761)
        h = h ^ (np.asarray(counters, np.int32).view(np.uint32) * np.uint32(2246822519))
        h = h ^ (np.asarray(sites, np.int32).view(np.uint32) * np.uint32(3266489917))
        h = h ^ (h >> np.uint32(15))
        h = h * np.uint32(2246822519)
        h = h ^ (h >> np.uint32(13))
    return h.astype(np.uint32).view(np.int32)


def test_stream_seed_matches_a_numpy_uint32_hash():
    counters = np.array([0, 1, 7, 123456, 2**31 - 1, 5, 5])
    sites = np.array([1, 2, 3, 4, 5, 6, 7])
    for seed in (0, 5, 2**31 - 1, -3):
        np.testing.assert_array_equal(seeds(seed, counters, sites), numpy_stream_seed(seed, counters, sites))


def test_streams_are_reproducible_and_distinct():
    counters = np.repeat(np.arange(2000), 7)
    sites = np.tile(np.arange(1, 8), 2000)
    a = seeds(5, counters, sites)
    np.testing.assert_array_equal(a, seeds(5, counters, sites))
    assert len(np.unique(a)) == len(a), "every (call, site) gets its own stream"
    assert not np.any(a == seeds(6, counters, sites))
    # counters far beyond where an offset product would overflow 32 bits still give distinct seeds
    big = seeds(5, [2**30, 2**30 + 1, 2**31 - 1], [1, 1, 1])
    assert len(np.unique(big)) == 3


def test_first_draws_of_consecutive_calls_look_uniform():
    s = seeds(1, np.arange(4000), np.full(4000, 2))
    out = wp.zeros(len(s), dtype=float)
    wp.launch(draws_kernel, dim=len(s), inputs=[wp.array(s, dtype=int)], outputs=[out])
    u = out.numpy()
    hist, _ = np.histogram(u, bins=10, range=(0, 1))
    assert hist.min() > 300 and hist.max() < 500  # 400 expected per bin
    assert abs(np.corrcoef(u[:-1], u[1:])[0, 1]) < 0.05
