"""Stress histograms: binning in the kernels' layout, and the tail exponent beta of
log P(v) ~ -a v^beta (docs/physics.md E3)."""
import math
import warnings

import numpy as np
from numba import njit
from scipy.optimize import OptimizeWarning, curve_fit

MIN_TAIL_COUNT = 10


@njit(cache=True)
def bin_counts(field, scale, lo, hi, nbins):
    """Per-realisation counts of v = field * scale in `nbins` equal bins on [lo, hi).

    Returns (nbins + 2, B): row 0 underflow, rows 1..nbins the bins, last row overflow."""
    L, B = field.shape
    out = np.zeros((nbins + 2, B))
    inv = nbins / (hi - lo)
    for i in range(L):
        for b in range(B):
            v = field[i, b] * scale
            if v < lo:
                out[0, b] += 1.0
            elif v >= hi:
                out[nbins + 1, b] += 1.0
            else:
                k = int((v - lo) * inv)
                if k >= nbins:
                    k = nbins - 1
                out[k + 1, b] += 1.0
    return out


@njit(cache=True)
def mean_square(field, scale):
    """Per realisation, the mean over sites of (field * scale)^2, summed in site order."""
    L, B = field.shape
    out = np.zeros(B)
    for i in range(L):
        for b in range(B):
            v = field[i, b] * scale
            out[b] += v * v
    for b in range(B):
        out[b] /= L
    return out


def _model(v, c, a, beta):
    return c - a * v**beta


def tail_fit(centres, counts, total, width, lo, hi, prefactor=0.0, p0=None):
    """Fit log(P(v) / v^prefactor) = c - a v^beta to the bins with centres in [lo, hi]
    holding at least MIN_TAIL_COUNT samples (P = counts / (total * width)), weighted by
    Poisson errors. A known power-law prefactor (v^1 in the q-model's 4 v e^-2v, E1)
    would otherwise bend the fit and bias beta. `p0` = (c, a, beta) starts the fit (the
    jackknife starts every replicate from the full sample's fit). Returns (c, a, beta),
    or None if fewer than 4 bins qualify or the fit fails."""
    centres = np.asarray(centres, dtype=np.float64)
    counts = np.asarray(counts, dtype=np.float64)
    sel = (centres >= lo) & (centres <= hi) & (counts >= MIN_TAIL_COUNT) & (centres > 0)
    if sel.sum() < 4 or total <= 0:
        return None
    v = centres[sel]
    y = np.log(counts[sel] / (total * width)) - prefactor * np.log(v)
    sigma = 1.0 / np.sqrt(counts[sel])
    if p0 is None:
        slope, icpt = np.polyfit(v, y, 1, w=1.0 / sigma)
        p0 = (icpt, max(-slope, 1e-3), 1.0)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OptimizeWarning)
            popt, _ = curve_fit(_model, v, y, p0=p0, sigma=sigma, absolute_sigma=True,
                                bounds=([-np.inf, 1e-8, 0.1], [np.inf, np.inf, 20.0]), maxfev=4000)
    except (RuntimeError, ValueError):
        return None
    return tuple(float(x) for x in popt)


def richardson(x1, x4, x16):
    """Richardson extrapolation of x(j) = x_inf + A j^-1/2 + B j^-1 + O(j^-3/2), known at
    depths j, 4j and 16j, with the estimate of what it leaves out.

    R(j, 4j) = 2 x(4j) - x(j) = x_inf - B/(2j) + O(j^-3/2) removes the j^-1/2 term, and
    R(4j, 16j) = x_inf - B/(8j) + O(j^-3/2), so (R(j, 4j) - R(4j, 16j))/3 = -B/(8j) estimates
    the residual R(4j, 16j) - x_inf. Returns (R(4j, 16j), residual)."""
    shallow = 2.0 * np.asarray(x4) - np.asarray(x1)
    deep = 2.0 * np.asarray(x16) - np.asarray(x4)
    return deep, (shallow - deep) / 3.0


# ---- the local exponent of the tail (docs/physics.md section 2.5)

MIN_LOCAL_COUNT = 100    # samples at or above the upper point of a local exponent (10% error on S)
LOCAL_DLOGV = 0.1        # the local exponent's grid: successive points at least this far apart in log v


def local_grid(edges, lo):
    """Indices of the bin edges the local exponent uses: from the first edge >= max(lo, > 0)
    on, each the first edge at least LOCAL_DLOGV past the previous one in log v."""
    idx = []
    for k, e in enumerate(np.asarray(edges, dtype=np.float64)):
        if e >= lo and e > 0 and (not idx or math.log(e / edges[idx[-1]]) >= LOCAL_DLOGV - 1e-12):
            idx.append(k)
    return np.array(idx, dtype=np.int64)


def local_exponent(counts, edges, grid):
    """beta_loc = d log(-log S(v)) / d log v of the survival function S(v) = P(V >= v), by
    differences between successive grid edges (indices `grid`), at their geometric means.

    counts: raw counts in the histogram's slots (underflow, the bins, overflow), so the number
    of samples at or above edge k is counts[k + 1:].sum() and S is exact at every edge (the
    overflow included; no binning error). For log S = -a v^beta + b log v + c, beta_loc ->
    beta as v -> inf. Refused (nan) where fewer than MIN_LOCAL_COUNT samples lie at or above
    the upper point, or none below the lower one. Returns (v, beta_loc)."""
    counts = np.asarray(counts, dtype=np.float64)
    edges = np.asarray(edges, dtype=np.float64)
    above = np.cumsum(counts[::-1])[::-1][1:]       # above[k]: samples with v >= edges[k], k = 0 .. nbins
    total = counts.sum()
    n = above[grid]
    v = edges[grid]
    ok = (n[1:] >= MIN_LOCAL_COUNT) & (n[:-1] < total)
    with np.errstate(divide="ignore", invalid="ignore"):
        y = np.log(-np.log(n / total)) if total > 0 else np.full(n.shape, np.nan)
        beta = np.where(ok, np.diff(y) / np.diff(np.log(v)), np.nan)
    return np.sqrt(v[1:] * v[:-1]), beta
