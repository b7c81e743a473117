"""Peak positions and widths of averaged responses and correlation functions.

A peak is located at its maximum and measured by a Gaussian fitted to its top: a
quadratic least-squares fit of log g over the contiguous sites where g exceeds half
the maximum. For a Gaussian peak this is exact; because it uses only the top of the
peak (+-1.18 sigma), a smooth background such as the coda of back-scattered waves
between the rays, or the dispersive wake of the leapfrog at Courant number < 1,
hardly moves it. Peaks narrower than three sites (delta peaks of pure rays, peaks on
one sublattice) fall back to the centroid and rms width of the sites around the top.

The fit window is found on the full ensemble's mean and then held fixed for every
jackknife replicate (`peak_window`, then `fit_peak`): a window that moved with each
replicate would make the estimator jump by whole sites and inflate its error bar.
"""
import math

import numpy as np


def peak_window(g, lo, hi):
    """(a, b): indices into g of the contiguous half-maximum region around the highest
    point of g[lo:hi], or None if g[lo:hi] has no positive maximum."""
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


def fit_peak(g, window):
    """Position and Gaussian width (in sites, indices into g) of the peak in
    window = (a, b): the log-quadratic fit when the window holds >= 3 positive sites and
    the fit is a maximum inside it, else the centroid and rms width of g[a-2 : b+3]."""
    if window is None:
        return math.nan, math.nan
    g = np.asarray(g, dtype=np.float64)
    a, b = window
    seg = g[a:b + 1]
    if b - a >= 2 and (seg > 0).all():
        x = np.arange(a, b + 1, dtype=np.float64) - 0.5 * (a + b)
        c2, c1, _ = np.polyfit(x, np.log(seg), 2)
        if c2 < 0:
            mu = 0.5 * (a + b) - c1 / (2.0 * c2)
            if a - 1 <= mu <= b + 1:
                return mu, math.sqrt(-1.0 / (2.0 * c2))
    i0, i1 = max(a - 2, 0), min(b + 3, g.size)
    w = np.clip(g[i0:i1], 0.0, None)
    if not w.sum() > 0:
        return math.nan, math.nan
    x = np.arange(i0, i1, dtype=np.float64)
    mu = float((w * x).sum() / w.sum())
    return mu, math.sqrt(max(float((w * (x - mu) ** 2).sum() / w.sum()), 0.0))


def two_peak_windows(g, centre):
    """Fit windows of the right and left peaks of a two-ray response."""
    return peak_window(g, centre + 1, len(g)), peak_window(g, 0, centre)


def two_peaks(g, centre, windows=None):
    """Positions (relative to `centre`, in sites) and widths of the right and left peaks
    of a two-ray response g. Returns (x_right, x_left, w_right, w_left)."""
    wr_win, wl_win = windows if windows is not None else two_peak_windows(g, centre)
    xr, wr = fit_peak(g, wr_win)
    xl, wl = fit_peak(g, wl_win)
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
