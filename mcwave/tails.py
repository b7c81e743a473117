"""Stress histograms: binning in the kernels' layout, and the tail exponent beta of
log P(v) ~ -a v^beta (PHYSICS.md E3)."""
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


def _model(v, c, a, beta):
    return c - a * v**beta


def tail_exponent(centres, counts, total, width, lo, hi, prefactor=0.0):
    """Fit log(P(v) / v^prefactor) = c - a v^beta to the bins with centres in [lo, hi]
    holding at least MIN_TAIL_COUNT samples (P = counts / (total * width)), weighted by
    Poisson errors. A known power-law prefactor (v^1 in the q-model's 4 v e^-2v, E1)
    would otherwise bend the fit and bias beta. Returns beta (nan if fewer than 4 bins
    qualify or the fit fails)."""
    centres = np.asarray(centres, dtype=np.float64)
    counts = np.asarray(counts, dtype=np.float64)
    sel = (centres >= lo) & (centres <= hi) & (counts >= MIN_TAIL_COUNT) & (centres > 0)
    if sel.sum() < 4 or total <= 0:
        return math.nan
    v = centres[sel]
    y = np.log(counts[sel] / (total * width)) - prefactor * np.log(v)
    sigma = 1.0 / np.sqrt(counts[sel])
    slope, icpt = np.polyfit(v, y, 1, w=1.0 / sigma)
    p0 = (icpt, max(-slope, 1e-3), 1.0)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OptimizeWarning)
            popt, _ = curve_fit(_model, v, y, p0=p0, sigma=sigma, absolute_sigma=True,
                                bounds=([-np.inf, 1e-8, 0.1], [np.inf, np.inf, 20.0]), maxfev=4000)
    except (RuntimeError, ValueError):
        return math.nan
    return float(popt[2])
