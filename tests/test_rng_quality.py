"""Statistical quality of the counter-based generator (mcwave/rng.py), along each of its
counter axes: realisations (the kernels' innermost axis), sites (two neighbouring sites
share one 64-bit hash: its high and low halves) and layers.

Every statistic is a p-value of a standard test: chi^2 of each of the 32 bits and of each
byte, serial and lagged correlations, the joint distribution of neighbours on a 16 x 16
grid, how often the bits of neighbours agree, and Marsaglia's birthday spacings. Each runs
on 2^18 to 2^20 draws (seeded, so a run is reproducible) and must give p > 1e-4 for
mcwave's generator; and each must reject (p < 1e-6) a generator with the flaw it is there
to catch, so that none of them passes whatever it is given (test_each_test_has_power)."""
import numpy as np
import pytest
from scipy import stats

from mcwave import rng

KEY = rng.stream_key(20240607, rng.STREAM_MEDIUM)
P_OK = 1e-4        # the generator passes when p > P_OK ...
P_BAD = 1e-6       # ... and a flawed one must score below this
N = 2**20


def mcwave_bits(layers, sites, rids):
    """x (32 bits) of mcwave's generator for broadcastable counters."""
    return rng.bits_np(KEY, layers, sites, rids)


def along(bits, axis, n=N, start=(3, 2, 1000)):
    """n consecutive values of x along one counter axis ('rid', 'site', 'layer'), the other
    two counters fixed (at their start), as uint64."""
    layer, site, rid = start
    c = np.arange(n, dtype=np.uint64)
    if axis == "rid":
        return bits(layer, site, rid + c)
    if axis == "site":
        return bits(layer, site + c, rid)
    return bits(layer + c, site, rid)


def grid(bits, shape=(16, 256, 256)):
    """x on a block of (layers, sites, realisations): the kernels' layout."""
    nl, ns, nr = shape
    return bits(np.arange(nl)[:, None, None], np.arange(ns)[None, :, None], 10**6 + np.arange(nr)[None, None, :])


def uniform(x):
    return (x.astype(np.float64) + 0.5) * 2.0**-32


# ---------------------------------------------------------------- the statistics (p-values)


def p_bits(x):
    """chi^2 (32 dof) of the count of ones in each of the 32 bits."""
    n = x.size
    ones = np.array([((x >> np.uint64(j)) & np.uint64(1)).sum() for j in range(32)], dtype=np.float64)
    return stats.chi2.sf(((2.0 * ones - n) ** 2 / n).sum(), 32)


def p_bytes(x):
    """chi^2 (4 x 255 dof) of the 256 values of each of the four bytes."""
    chi2 = 0.0
    for j in range(4):
        counts = np.bincount(((x.ravel() >> np.uint64(8 * j)) & np.uint64(255)).astype(np.int64), minlength=256)
        e = x.size / 256.0
        chi2 += ((counts - e) ** 2 / e).sum()
    return stats.chi2.sf(chi2, 4 * 255)


def p_corr(a, b):
    """Two-sided p of Pearson's r between uniforms a and b (r sqrt(n) ~ N(0, 1))."""
    r = np.corrcoef(uniform(a).ravel(), uniform(b).ravel())[0, 1]
    return 2.0 * stats.norm.sf(abs(r) * np.sqrt(a.size))


def p_square(a, b, cells=16):
    """chi^2 (cells^2 - 1 dof) of the pairs (a, b) on a cells x cells grid of the unit square."""
    k = int(np.log2(cells))
    ia = (a >> np.uint64(32 - k)).astype(np.int64)
    ib = (b >> np.uint64(32 - k)).astype(np.int64)
    counts = np.bincount((ia * cells + ib).ravel(), minlength=cells * cells)
    e = a.size / cells**2
    return stats.chi2.sf(((counts - e) ** 2 / e).sum(), cells * cells - 1)


def p_agree(a, b):
    """chi^2 (32 dof) of how often bit j of a equals bit j of b (half the time, for each j)."""
    n = a.size
    same = ~(a ^ b)
    agree = np.array([((same >> np.uint64(j)) & np.uint64(1)).sum() for j in range(32)], dtype=np.float64)
    return stats.chi2.sf(((2.0 * agree - n) ** 2 / n).sum(), 32)


def p_birthday(x, m=4096):
    """Marsaglia's birthday spacings: m birthdays in a year of 2^32 days, sorted; the number of
    repeated spacings is Poisson with mean m^3 / (4 * 2^32) = 4 per sample. Two-sided p of the
    total over x.size // m samples."""
    samples = x.size // m
    days = np.sort(x[:samples * m].reshape(samples, m).astype(np.int64), axis=1)
    spacings = np.sort(np.diff(days, axis=1, prepend=0), axis=1)
    repeats = (np.diff(spacings, axis=1) == 0).sum()
    mean = samples * m**3 / (4.0 * 2.0**32)
    return 2.0 * min(stats.poisson.cdf(repeats, mean), stats.poisson.sf(repeats - 1, mean))


# ---------------------------------------------------------------- mcwave's generator


AXES = ("rid", "site", "layer")


@pytest.mark.parametrize("axis", AXES)
def test_bits_and_bytes_uniform(axis):
    x = along(mcwave_bits, axis)
    assert p_bits(x) > P_OK
    assert p_bytes(x) > P_OK


def test_bits_and_bytes_uniform_on_the_kernels_block():
    x = grid(mcwave_bits)
    assert p_bits(x) > P_OK and p_bytes(x) > P_OK


@pytest.mark.parametrize("axis", AXES)
@pytest.mark.parametrize("lag", [1, 2, 3, 8, 64])
def test_serial_and_lagged_correlation(axis, lag):
    x = along(mcwave_bits, axis)
    assert p_corr(x[:-lag], x[lag:]) > P_OK


def test_sites_of_one_pair_and_of_neighbouring_pairs_uncorrelated():
    """Sites 2m and 2m + 1 (the two halves of one hash) and sites 2m + 1 and 2m + 2 (two
    hashes), on the kernels' block, in every statistic of pairs."""
    x = grid(mcwave_bits)
    for a, b in ((x[:, 0::2], x[:, 1::2]), (x[:, 1:-1:2], x[:, 2::2])):
        assert p_corr(a, b) > P_OK
        assert p_square(a, b) > P_OK
        assert p_agree(a, b) > P_OK


@pytest.mark.parametrize("axis", [1, 2, 0])    # sites, realisations, layers of the block
def test_neighbours_fill_the_square_and_agree_half_the_time(axis):
    x = grid(mcwave_bits)
    a = np.take(x, np.arange(x.shape[axis] - 1), axis=axis)
    b = np.take(x, np.arange(1, x.shape[axis]), axis=axis)
    assert p_square(a, b) > P_OK
    assert p_agree(a, b) > P_OK


@pytest.mark.parametrize("axis", AXES)
def test_birthday_spacings(axis):
    assert p_birthday(along(mcwave_bits, axis)) > P_OK


def test_distinct_stream_keys_uncorrelated():
    """The same counters under the medium and the overload streams, and under two seeds."""
    x = grid(mcwave_bits)
    for key in (rng.stream_key(20240607, rng.STREAM_OVERLOAD), rng.stream_key(20240608, rng.STREAM_MEDIUM)):
        y = grid(lambda layer, site, rid, key=key: rng.bits_np(key, layer, site, rid))
        assert p_corr(x, y) > P_OK and p_agree(x, y) > P_OK


# ---------------------------------------------------------------- the tests' power


def _u64(a):
    return np.atleast_1d(np.asarray(a, dtype=np.uint64))      # 1-d: no scalar overflow warnings


def _mix(z):
    return rng._mix_np(_u64(z))


def _halves(h, sites):
    s = np.asarray(sites, dtype=np.uint64)
    return (h >> (np.uint64(32) * (np.uint64(1) - (s & np.uint64(1))))) & np.uint64(0xFFFFFFFF)


def unmixed(layers, sites, rids):
    """The counters' Weyl sequence without the final mix (a lattice generator)."""
    kn = _mix(_u64(KEY) ^ (_u64(layers) * rng.GAMMA))
    km = _mix(kn + (_u64(sites) >> np.uint64(1)))
    return _halves(km + _u64(rids) * rng.GAMMA, sites)


def one_multiply(layers, sites, rids):
    """A final mix of one multiply, xorshift-multiply (too weak for counters)."""
    kn = _mix(_u64(KEY) ^ (_u64(layers) * rng.GAMMA))
    km = _mix(kn + (_u64(sites) >> np.uint64(1)))
    z = km + _u64(rids)
    return _halves((z ^ (z >> np.uint64(32))) * rng._M1, sites)


def pair_shares_a_half(layers, sites, rids):
    """Both sites of a pair get the high half (the pair's sites equal)."""
    s = np.asarray(sites, dtype=np.uint64) & ~np.uint64(1)
    return mcwave_bits(layers, s, rids)


def rid_pairs_share(layers, sites, rids):
    """Neighbouring realisations 2j, 2j + 1 share a hash and take its halves, each uniform
    only to 31 bits: x of rid 2j + 1 is x of rid 2j with its top bit flipped."""
    r = np.asarray(rids, dtype=np.uint64)
    x = mcwave_bits(layers, sites, r & ~np.uint64(1))
    return x ^ ((r & np.uint64(1)) << np.uint64(31))


def layers_ignored(layers, sites, rids):
    """Every layer the same."""
    return mcwave_bits(np.zeros_like(np.asarray(layers)), sites, rids)


def low_resolution(layers, sites, rids):
    """Only 20 random bits (the rest zero)."""
    return mcwave_bits(layers, sites, rids) & np.uint64(0xFFFFF000)


def biased_bit(layers, sites, rids):
    """Bit 7 set 55% of the time."""
    x = mcwave_bits(layers, sites, rids)
    extra = (mcwave_bits(layers, sites, np.asarray(rids, dtype=np.uint64) + np.uint64(2**40)) % 10) == 0
    return x | (extra.astype(np.uint64) << np.uint64(7))


POWER = [  # (flawed generator, the statistic that must reject it)
    ("unmixed, birthday spacings along realisations", unmixed, lambda g: p_birthday(along(g, "rid"))),
    ("unmixed, bits of neighbouring realisations", unmixed,
     lambda g: p_agree(along(g, "rid")[:-1], along(g, "rid")[1:])),
    ("one multiply, neighbouring realisations on the square", one_multiply,
     lambda g: p_square(along(g, "rid")[:-1], along(g, "rid")[1:])),
    ("a pair's sites equal, correlation of neighbouring sites", pair_shares_a_half,
     lambda g: p_corr(along(g, "site")[:-1], along(g, "site")[1:])),
    ("neighbouring realisations share a hash, their bits agree", rid_pairs_share,
     lambda g: p_agree(grid(g)[:, :, 0::2], grid(g)[:, :, 1::2])),
    ("layers equal, correlation of neighbouring layers", layers_ignored,
     lambda g: p_corr(grid(g)[:-1], grid(g)[1:])),
    ("20 bits, birthday spacings", low_resolution, lambda g: p_birthday(along(g, "site"))),
    ("20 bits, bit counts", low_resolution, lambda g: p_bits(along(g, "rid"))),
    ("one biased bit, bit counts", biased_bit, lambda g: p_bits(along(g, "rid"))),
]


@pytest.mark.parametrize("name,flawed,statistic", POWER, ids=[p[0] for p in POWER])
def test_each_test_has_power(name, flawed, statistic):
    assert statistic(flawed) < P_BAD
    assert statistic(mcwave_bits) > P_OK
