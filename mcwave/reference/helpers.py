"""numpy twins of the helper kernels: the counter-based generator (mcwave/rng.py), the site
sums and negative-stress counts (models/base.py, observables/diagnostics.py,
observables/profile.py), the histogram sums (tails.py), the random overload (plan.py) and
Welford's update (stats.py).

Every function has the name (without a leading underscore) and the call signature of the
numba function it mirrors. Sums over sites are taken in site order (np.add.accumulate, which
is sequential; np.sum's pairwise summation is not), as the kernels promise, so these twins
give the kernels' numbers to the bit. `welford` alone is a different formula: the batch
update of Chan et al. instead of the recurrence, equal to round-off.
"""
import numpy as np

from .. import rng
from ..models.base import NEGATIVE_RTOL

_U64 = np.uint64


# ---------------------------------------------------------------- rng.py


def mix(z):
    """splitmix64 finaliser, elementwise on uint64 arrays."""
    return rng._mix_np(z)


def layer_key(stream_key_, layer):
    """Key of each layer within a stream."""
    return rng._mix_np(np.asarray(stream_key_, dtype=_U64) ^ (np.asarray(layer, dtype=_U64) * rng.GAMMA))


def pair_key(layer_key_, site):
    """Key of the site pair (2m, 2m + 1) holding each site, within a layer."""
    return rng._mix_np(np.asarray(layer_key_, dtype=_U64) + (np.asarray(site, dtype=_U64) >> _U64(1)))


def hash64(pair_key_, rid):
    """The 64-bit hash of realisations `rid` at site pairs (even site high, odd site low)."""
    return rng._mix_np(np.asarray(pair_key_, dtype=_U64) + np.asarray(rid, dtype=_U64) * rng.GAMMA)


def _half(h, site):
    """x of each site from its pair's hash: the high half for an even site, the low for an odd one."""
    site = np.asarray(site, dtype=_U64)
    return ((h >> (rng._S32 * (_U64(1) - (site & _U64(1))))) & rng._LOW32).astype(np.float64)


def affine(lo, w):
    """(a, b) with a + b x = lo + w u, u = (x + 1/2) 2^-32 (up to one rounding)."""
    return rng.affine_np(lo, w)


def uniform01(pair_key_, site, rid):
    """Uniforms (x + 1/2) 2^-32 in (0, 1) of realisations `rid` at sites with pair keys given."""
    return rng._TWO_M33 + rng._TWO_M32 * _half(hash64(pair_key_, rid), site)


def draw(pair_key_, site, rid, a, b):
    """a + b x of realisations `rid` at sites with pair keys given."""
    return np.float64(a) + np.float64(b) * _half(hash64(pair_key_, rid), site)


def fill(out, key, layer, first, rid0, a, b):
    """out[c, j] = a + b x of site first + c, realisation rid0 + j, at `layer`."""
    C, B = out.shape
    out[...] = rng.draw_np(key, layer, first + np.arange(C)[:, None], rid0 + np.arange(B)[None, :], a, b)


def fill_dist(out, key, layer, first, rid0, lo, hi, kind, cut, val):
    """out[c, j] = the draw of site first + c, realisation rid0 + j: U[lo, hi], or Q(x) of the
    quantile table (kind, cut, val) (rng.quantile_np)."""
    C, B = out.shape
    out[...] = rng.draw_dist_np(key, layer, first + np.arange(C)[:, None], rid0 + np.arange(B)[None, :],
                                lo, hi, kind, cut, val)


def uniform_block(key, layer, n_sites, rid0, n_rids):
    """Uniforms of shape (n_sites, n_rids) for one layer, realisations rid0 .. rid0+n_rids-1."""
    return rng.uniform01_np(key, layer, np.arange(n_sites)[:, None], rid0 + np.arange(n_rids)[None, :])


# ---------------------------------------------------------------- sums over sites


def _site_sum(a, axis=0):
    """Sum over the site axis in site order (zeros if there are no sites)."""
    a = np.asarray(a, dtype=np.float64)
    if a.shape[axis] == 0:
        return np.zeros(a.shape[:axis] + a.shape[axis + 1:])
    return np.take(np.add.accumulate(a, axis=axis), -1, axis=axis)


def site_sums(s):
    """(sum_i s[k, i, b], sum_i |s[k, i, b]|), each (K, B) (observables/diagnostics.py)."""
    return _site_sum(s, axis=1), _site_sum(np.abs(s), axis=1)


def weighted_site_sums(field, w):
    """sum_i w[i] field[i, b] for each b (models/base.py)."""
    return _site_sum(w[:, None] * field)


# ---------------------------------------------------------------- negative stresses


def tension_floor(field, i0, i1):
    """Per realisation, NEGATIVE_RTOL times the mean |field| over sites [i0, i1)."""
    return _site_sum(np.abs(field[i0:i1])) * (NEGATIVE_RTOL / (i1 - i0))


def _count_below(values, floor, cuts):
    """(1 + len(cuts), B) counts over the sites (axis 0) of every array in `values`: row 0
    below -floor (per realisation), row j below -cuts[j-1]. Not a kernel: what
    models/base.py's count_tension adds up, for one region at once."""
    out = np.zeros((len(cuts) + 1, floor.shape[0]))
    for v in values:
        out[0] += (v < -floor).sum(axis=0)
        out[1:] += (v[None] < -np.asarray(cuts)[:, None, None]).sum(axis=1)
    return out


def negative_levels(field, i0, i1, cuts):
    """Fractions of sites i0 <= i < i1 per realisation, shape (1 + len(cuts), B): row 0 below
    -NEGATIVE_RTOL times the region's mean |field|, row j below -cuts[j-1] (models/base.py)."""
    return _count_below([field[i0:i1]], tension_floor(field, i0, i1), cuts) / (i1 - i0)


def negative_cells(field, i0, i1):
    """1.0 where field[i, b] < -NEGATIVE_RTOL * mean_{i0 <= i < i1} |field[., b]|, for sites
    i0 <= i < i1, 0.0 elsewhere: shape (L, B) (observables/profile.py)."""
    scale = _site_sum(np.abs(field[i0:i1])) * (NEGATIVE_RTOL / max(i1 - i0, 1))
    out = np.zeros(field.shape)
    out[i0:i1] = field[i0:i1] < -scale
    return out


# ---------------------------------------------------------------- tails.py


def bin_counts(field, scale, lo, hi, nbins):
    """Per-realisation counts of v = field * scale in `nbins` equal bins on [lo, hi), shape
    (nbins + 2, B): row 0 underflow, rows 1..nbins the bins, last row overflow."""
    L, B = field.shape
    v = field * scale
    inside = (v >= lo) & (v < hi)
    k = np.floor(np.where(inside, (v - lo) * (nbins / (hi - lo)), 0.0)).astype(np.int64)
    row = np.where(v < lo, 0, np.where(inside, np.minimum(k, nbins - 1) + 1, nbins + 1))
    flat = (row * B + np.arange(B)[None, :]).ravel()
    return np.bincount(flat, minlength=(nbins + 2) * B).reshape(nbins + 2, B).astype(np.float64)


def mean_square(field, scale):
    """Per realisation, the mean over sites of (field * scale)^2."""
    v = field * scale
    return _site_sum(v * v) / field.shape[0]


# ---------------------------------------------------------------- plan.py


def overload_rows(key, rid0, L, B, code, a, b, shift):
    """Random overload on the top row, shape (L, B), minus `shift`: fixed a (code 0), uniform
    on [a, b] (1), exponential of mean a (2, by inversion); one draw per (site, realisation)
    from layer 0 of the overload stream."""
    if code == 0:
        return np.full((L, B), a) - shift
    u = uniform_block(key, 0, L, rid0, B)
    v = a + (b - a) * u if code == 1 else -a * np.log1p(-u)
    return v - shift


# ---------------------------------------------------------------- stats.py


def welford(mean, m2, n0, x):
    """Add the columns of x (P, B) to (mean, m2) of P quantities holding n0 samples each, in
    place: Chan's merge of the batch's own mean and squared deviations (the kernel runs
    Welford's recurrence column by column; the two agree to round-off)."""
    B = x.shape[1]
    if B == 0:
        return
    n = n0 + B
    xm = x.mean(axis=1)
    d = xm - mean
    m2 += ((x - xm[:, None]) ** 2).sum(axis=1) + d * d * (n0 * B / n)
    mean += d * (B / n)
