"""The counter-based generator's contract: a pure function of its counters, 32-bit uniforms
(x + 1/2) 2^-32 in (0, 1), one hash per site pair, kernel path and numpy form alike. Its
statistics are tests/test_rng_quality.py; the kernels against their numpy twins,
tests/test_twins.py."""
import numpy as np
from scipy import stats

from mcwave import rng

N_SITES, N_RIDS = 256, 4096   # 2^20 draws per layer
KEY = rng.stream_key(1, rng.STREAM_MEDIUM)


def draws(seed=1, stream=0, layer=0, rid0=0, sites=N_SITES, rids=N_RIDS):
    return rng.uniform_block(rng.stream_key(seed, stream), layer, sites, rid0, rids)


def test_pure_function_of_counters():
    """A draw does not depend on which block of realisations, or which run of sites, it was
    computed in (a run of sites may start at an odd site, cutting a pair)."""
    a = draws(rid0=0, rids=100)
    b = draws(rid0=37, rids=20)
    assert np.array_equal(a[:, 37:57], b)
    out = np.empty((9, 20))
    rng.fill(out, KEY, 5, 3, 37, *rng.affine(0.0, 1.0))
    whole = rng.uniform_block(KEY, 5, 12, 37, 20)
    assert np.array_equal(out, whole[3:12])


def test_kernel_path_equals_numpy_form():
    u = rng.uniform_block(KEY, 7, 33, 10**9, 17)
    want = rng.uniform01_np(KEY, 7, np.arange(33)[:, None], 10**9 + np.arange(17)[None, :])
    assert np.array_equal(u, want)
    kn = np.uint64(rng.layer_key(KEY, 7))
    pk = np.uint64(rng.pair_key(kn, 5))
    assert rng.uniform01(pk, 5, 10**9 + 3) == u[5, 3]
    assert rng.pair_key(kn, 4) == pk        # sites 4 and 5 are one pair


def test_one_hash_gives_a_pair_of_sites():
    """Sites 2m and 2m + 1 are the high and low halves of one 64-bit hash."""
    # (uint64 throughout: from Python a key below 2^63 would be typed int64, and numba turns
    # int64 + uint64 into a float64; inside the kernels every key is a uint64)
    h = rng.hash64(np.uint64(rng.pair_key(np.uint64(rng.layer_key(KEY, 3)), 10)), 12345)
    x = rng.bits_np(KEY, 3, np.array([10, 11]), 12345)
    assert int(x[0]) == int(h) >> 32 and int(x[1]) == int(h) & 0xFFFFFFFF


def test_range_resolution_and_symmetry():
    u = draws()
    assert u.min() > 0.0 and u.max() < 1.0
    x = u * 2.0**32 - 0.5                      # the 32-bit integer behind each draw, exactly
    assert np.array_equal(x, np.floor(x)) and x.min() >= 0 and x.max() <= 2**32 - 1
    assert rng.BITS == 32
    # 2^20 draws among 2^32 values: the number of repeated values is that of random birthdays
    repeats = u.size - np.unique(u).size
    expected = u.size**2 / 2.0**33
    assert abs(repeats - expected) < 5 * np.sqrt(expected)
    # the extreme values are symmetric about 1/2 (exactly: x -> 2^32 - 1 - x maps u to 1 - u)
    lo, hi = rng._TWO_M33, 1.0 - rng._TWO_M33
    assert lo + hi == 1.0 and lo == (0 + 0.5) / 2**32 and hi == (2**32 - 1 + 0.5) / 2**32


def test_affine_draws():
    """lo + w u drawn as a + b x: within one rounding of lo + w u, and inside [lo, lo + w]."""
    lo, w = 0.2, 0.5
    a, b = rng.affine(lo, w)
    out = np.empty((N_SITES, 64))
    rng.fill(out, KEY, 0, 0, 0, a, b)
    u = rng.uniform_block(KEY, 0, N_SITES, 0, 64)
    np.testing.assert_allclose(out, lo + w * u, rtol=5e-16, atol=0)
    assert out.min() > lo and out.max() < lo + w


def test_uniform_ks():
    for layer in (0, 1, 999):
        assert stats.kstest(draws(layer=layer).ravel(), "uniform").pvalue > 1e-4


def test_streams_seeds_layers_differ():
    base = draws(seed=1, stream=0, layer=10)
    for other in (draws(seed=1, stream=0, layer=11), draws(seed=1, stream=1, layer=10),
                  draws(seed=2, stream=0, layer=10)):
        assert abs(np.corrcoef(base.ravel(), other.ravel())[0, 1]) < 5.0 / np.sqrt(base.size)
        assert not np.array_equal(base, other)
