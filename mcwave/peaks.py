"""Peak positions and widths of averaged responses and correlation functions.

A peak is located at its maximum and measured by a Gaussian fitted to its top: a
quadratic least-squares fit of log g over the contiguous sites where g exceeds half
the maximum. For a Gaussian peak this is exact; because it uses only the top of the
peak (+-1.18 sigma), a smooth background such as the coda of back-scattered waves
between the rays, or the dispersive wake of the leapfrog at Courant number < 1,
hardly moves it. Peaks narrower than three sites (delta peaks of pure rays, peaks on
one sublattice) fall back to the centroid and rms width of the five sites around the
maximum.
"""
import math

import numpy as np


def local_peak(g, lo, hi):
    """Position and Gaussian width (in sites, as indices into g) of the highest peak of
    g[lo:hi]; (nan, nan) if g[lo:hi] has no positive maximum."""
    g = np.asarray(g, dtype=np.float64)
    seg = g[lo:hi]
    if seg.size < 3 or not np.isfinite(seg).all():
        return math.nan, math.nan
    m = int(np.argmax(seg))
    top = seg[m]
    if not top > 0:
        return math.nan, math.nan
    a, b = m, m
    while a > 0 and seg[a - 1] > 0.5 * top:
        a -= 1
    while b < seg.size - 1 and seg[b + 1] > 0.5 * top:
        b += 1
    if b - a >= 2:
        x = np.arange(a, b + 1, dtype=np.float64) - m
        c2, c1, _ = np.polyfit(x, np.log(seg[a:b + 1]), 2)
        if c2 < 0:
            mu = m - c1 / (2.0 * c2)
            if a - 1 <= mu <= b + 1:
                return lo + mu, math.sqrt(-1.0 / (2.0 * c2))
    i0, i1 = max(m - 2, 0), min(m + 3, seg.size)
    w = np.clip(seg[i0:i1], 0.0, None)
    x = np.arange(i0, i1, dtype=np.float64)
    mu = float((w * x).sum() / w.sum())
    return lo + mu, math.sqrt(max(float((w * (x - mu) ** 2).sum() / w.sum()), 0.0))


def two_peaks(g, centre):
    """Positions (relative to `centre`, in sites) and widths of the right and left peaks
    of a two-ray response g. Returns (x_right, x_left, w_right, w_left)."""
    xr, wr = local_peak(g, centre + 1, g.size)
    xl, wl = local_peak(g, 0, centre)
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
    """Least-squares slope of the half peak separation against depth (the ray speed).

    With a single depth, the ratio x/z."""
    z = np.asarray(z, dtype=np.float64)
    y = np.asarray(half_separation, dtype=np.float64)
    if z.size == 1:
        return float(y[0] / z[0])
    zc = z - z.mean()
    return float((zc * (y - y.mean())).sum() / (zc * zc).sum())
