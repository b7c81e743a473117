"""Peak positions and widths of averaged responses and correlation functions.

A peak is located at its maximum and measured by a Gaussian fitted to its top: a weighted
least-squares fit of log g by a parabola over the contiguous sites where g exceeds half the
maximum. For a Gaussian peak this is exact; because it uses only the top of the peak
(+-1.18 sigma), a smooth background such as the coda of back-scattered waves between the
rays, or the dispersive wake of the leapfrog at Courant number < 1, hardly moves it.

The fit is redone on every tally it is given (each jackknife replicate included), so the
choice of sites is part of the estimator and its error bar. To make that choice smooth, a
site's weight g^2 (g/top - 1/2)^2 vanishes continuously at the half-maximum edge: a site
that enters or leaves the region carries no weight at that moment, and the estimate moves
continuously with the data (the jackknife needs a smooth estimator). Peaks with fewer than
three sites above half the maximum (delta peaks of exact rays) fall back to the centroid
and rms width of the sites around the top.
"""
import math

import numpy as np


def peak_region(g, lo, hi):
    """(a, b): indices into g of the contiguous region above half the maximum of g[lo:hi]
    around that maximum (inclusive), or None if g[lo:hi] has no positive finite maximum."""
    g = np.asarray(g, dtype=np.float64)
    seg = g[lo:hi]
    if seg.size < 3 or not np.isfinite(seg).all():
        return None
    m = int(np.argmax(seg))
    top = seg[m]
    if not top > 0:
        return None
    a, b = m, m
    while a > 0 and seg[a - 1] > 0.5 * top:
        a -= 1
    while b < seg.size - 1 and seg[b + 1] > 0.5 * top:
        b += 1
    return lo + a, lo + b


def fit_peak(g, lo, hi):
    """Position and Gaussian width (sites, indices into g) of the highest peak of g[lo:hi]
    (module docstring); (nan, nan) if there is no peak or the fit is not a maximum inside
    its region."""
    region = peak_region(g, lo, hi)
    if region is None:
        return math.nan, math.nan
    g = np.asarray(g, dtype=np.float64)
    a, b = region
    seg = g[a:b + 1]
    if b - a >= 2:
        top = seg.max()
        w = seg * (seg / top - 0.5)          # sqrt of the weight g^2 (g/top - 1/2)^2
        x = np.arange(a, b + 1, dtype=np.float64) - 0.5 * (a + b)
        if (w > 0).sum() < 3:
            return math.nan, math.nan
        c2, c1, _ = np.polyfit(x, np.log(seg), 2, w=w)
        if not c2 < 0:
            return math.nan, math.nan
        mu = 0.5 * (a + b) - c1 / (2.0 * c2)
        if not a - 1 <= mu <= b + 1:
            return math.nan, math.nan
        return mu, math.sqrt(-1.0 / (2.0 * c2))
    i0, i1 = max(a - 2, 0), min(b + 3, g.size)
    w = np.clip(g[i0:i1], 0.0, None)
    x = np.arange(i0, i1, dtype=np.float64)
    mu = float((w * x).sum() / w.sum())
    return mu, math.sqrt(max(float((w * (x - mu) ** 2).sum() / w.sum()), 0.0))


def two_peaks(g, centre):
    """Positions (relative to `centre`, in sites) and widths of the right and left peaks
    of a two-ray response g. Returns (x_right, x_left, w_right, w_left)."""
    xr, wr = fit_peak(g, centre + 1, len(g))
    xl, wl = fit_peak(g, 0, centre)
    return xr - centre, xl - centre, wr, wl


def central_peak(g, centre):
    """Centroid (relative to `centre`) and rms width of a single-peak response, from the
    moments of the whole profile (the scalar model spreads diffusively, E4)."""
    g = np.asarray(g, dtype=np.float64)
    s = g.sum()
    x = np.arange(g.size) - centre
    mu = (g * x).sum() / s
    return mu, math.sqrt(max((g * (x - mu) ** 2).sum() / s, 0.0))


def ray_speed(z, half_separation):
    """Least-squares slope of the half peak separation against depth (nan with fewer
    than two depths: a slope needs two)."""
    z = np.asarray(z, dtype=np.float64)
    y = np.asarray(half_separation, dtype=np.float64)
    if z.size < 2:
        return math.nan
    zc = z - z.mean()
    return float((zc * (y - y.mean())).sum() / (zc * zc).sum())
