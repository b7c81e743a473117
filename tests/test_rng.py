"""The counter-based generator: uniform, and no correlation between neighbouring counters,
streams, realisations or seeds (the kernels against their numpy twins: test_twins.py)."""
import numpy as np
import pytest
from scipy import stats

from mcwave import rng

N_SITES, N_RIDS = 256, 4096   # 2^20 draws per layer


def draws(seed=1, stream=0, layer=0, rid0=0, sites=N_SITES, rids=N_RIDS):
    return rng.uniform_block(rng.stream_key(seed, stream), layer, sites, rid0, rids)


def test_pure_function_of_counters():
    """A draw does not depend on which block of realisations it was computed in."""
    a = draws(rid0=0, rids=100)
    b = draws(rid0=37, rids=20)
    assert np.array_equal(a[:, 37:57], b)


def test_range_and_resolution():
    u = draws()
    assert u.min() >= 0.0 and u.max() < 1.0
    # 53-bit resolution: the values are not confined to a coarse grid
    assert np.unique(u).size == u.size


@pytest.mark.parametrize("layer", [0, 1, 999])
def test_uniform_ks(layer):
    u = draws(layer=layer).ravel()
    # p-value of the KS test against U[0,1]; a broken generator scores ~0
    assert stats.kstest(u, "uniform").pvalue > 1e-4


def test_uniform_chi2_fine_bins():
    u = draws(seed=99).ravel()
    counts = np.bincount((u * 1024).astype(int), minlength=1024)
    assert stats.chisquare(counts).pvalue > 1e-4


def _corr(a, b):
    return np.corrcoef(a.ravel(), b.ravel())[0, 1]


# 5 standard errors of a correlation coefficient between independent samples
def _bound(n):
    return 5.0 / np.sqrt(n)


def test_no_correlation_between_neighbouring_realisations():
    u = draws()
    for lag in (1, 2, 3, 64):
        assert abs(_corr(u[:, :-lag], u[:, lag:])) < _bound(u[:, lag:].size)


def test_no_correlation_between_neighbouring_sites():
    u = draws()
    for lag in (1, 2, 7):
        assert abs(_corr(u[:-lag], u[lag:])) < _bound(u[lag:].size)


def test_no_correlation_between_layers_streams_seeds():
    base = draws(seed=1, stream=0, layer=10)
    for other in (draws(seed=1, stream=0, layer=11), draws(seed=1, stream=1, layer=10),
                  draws(seed=2, stream=0, layer=10)):
        assert abs(_corr(base, other)) < _bound(base.size)
        assert not np.array_equal(base, other)


def test_pairs_fill_the_square():
    """Successive realisations' draws, as points in [0,1)^2, are uniform on a 16x16 grid."""
    u = draws(seed=7)
    x, y = u[:, :-1].ravel(), u[:, 1:].ravel()
    h, _, _ = np.histogram2d(x, y, bins=16, range=[[0, 1], [0, 1]])
    assert stats.chisquare(h.ravel()).pvalue > 1e-4


def test_high_and_low_bits_balanced():
    """Each of the 53 kept bits is set half the time (within 5 sigma)."""
    u = draws(seed=3).ravel()
    ints = (u * 2.0**53).astype(np.uint64)
    n = ints.size
    for bit in range(53):
        frac = ((ints >> np.uint64(bit)) & np.uint64(1)).mean()
        assert abs(frac - 0.5) < 5 * 0.5 / np.sqrt(n), bit
