"""Peak positions and widths of averaged responses and correlation functions.

A peak is located by its maximum and measured by local moments: the centroid and rms
width of the profile inside a window of +-4 widths around it, iterated until the window
settles. The half-maximum bracket that seeds the width is read off a [1, 2, 1]/4
smoothed profile, so lattices whose response lives on one sublattice (q-model, leapfrog
at Courant number 1) are handled like the others. Truncating a Gaussian at +-4 sigma
lowers its variance by 0.1%, far below the statistical errors of interest.
"""
import math

import numpy as np

WINDOW_SIGMAS = 4.0
_FWHM_PER_SIGMA = 2.0 * math.sqrt(2.0 * math.log(2.0))


def local_peak(g, lo, hi):
    """Centroid and rms width (in sites) of the highest peak of g[lo:hi].

    Returns (position, width) as site indices into g; (nan, nan) if g[lo:hi] has no
    positive maximum."""
    g = np.asarray(g, dtype=np.float64)
    seg = g[lo:hi]
    if seg.size < 3 or not np.isfinite(seg).all():
        return math.nan, math.nan
    smooth = np.convolve(np.pad(seg, 1, mode="edge"), [0.25, 0.5, 0.25], mode="valid")
    m = int(np.argmax(smooth))
    top = smooth[m]
    if not top > 0:
        return math.nan, math.nan
    a = m
    while a > 0 and smooth[a - 1] > 0.5 * top:
        a -= 1
    b = m
    while b < seg.size - 1 and smooth[b + 1] > 0.5 * top:
        b += 1
    sigma = max(math.sqrt(max(((b - a + 1) / _FWHM_PER_SIGMA) ** 2 - 0.5, 0.0)), 0.5)
    mu = float(m)
    sites = np.arange(seg.size, dtype=np.float64)
    for _ in range(5):
        half = max(WINDOW_SIGMAS * sigma, 2.0)
        i0 = max(int(math.floor(mu - half)), 0)
        i1 = min(int(math.ceil(mu + half)) + 1, seg.size)
        w = seg[i0:i1]
        s = w.sum()
        if not s > 0:
            return math.nan, math.nan
        new_mu = float((w * sites[i0:i1]).sum() / s)
        var = float((w * (sites[i0:i1] - new_mu) ** 2).sum() / s)
        new_sigma = max(math.sqrt(max(var, 0.0)), 0.5)
        settled = abs(new_mu - mu) < 1e-9 and abs(new_sigma - sigma) < 1e-9
        mu, sigma = new_mu, new_sigma
        if settled:
            break
    return lo + mu, math.sqrt(max(var, 0.0))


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
