"""Exact results (docs/physics.md E1-E12): the q-model's P(v), mean, beta, binomial response
and exact two-point recursion; the pure three-leg lattice; the leapfrog at Courant 1;
the correlation without disorder."""
import math

import numpy as np
from scipy import special

from ._util import _out

# ---- correlation


def side_peak_position(cR, H):
    """Separation D (cells) of the correlation side peaks, +-2 c_R H; cR in cells per layer."""
    return _out(2.0 * np.asarray(cR, float) * np.asarray(H, float))


def correlation_no_disorder(D, s2, c0, H):
    """E11 on the infinite line: delta weights of C(D) at separations D (cells): s2/2 at
    D = 0 and s2/4 at D = +-2 c0 H (coinciding weights add, e.g. at H = 0); 0 elsewhere."""
    D = np.asarray(D, dtype=float)
    side = 2.0 * c0 * H
    w = 0.5 * np.isclose(D, 0.0) + 0.25 * np.isclose(D, side) + 0.25 * np.isclose(D, -side)
    return _out(s2 * w)


# ---- q-model


def qmodel_P(v):
    """E1: deep-pile density of v = w/<w> for uniform q: 4 v e^{-2v} for v >= 0, else 0."""
    v = np.asarray(v, dtype=float)
    return _out(np.where(v >= 0, 4.0 * v * np.exp(-2.0 * np.clip(v, 0, None)), 0.0))


def qmodel_mean(j, w_g):
    """E2: mean weight (units of w_g) at layer j from w(., 0) = 0: j w_g."""
    return _out(np.asarray(j, float) * np.asarray(w_g, float))


def qmodel_beta(q_M):
    """E3: tail exponent log 2 / log(2 q_M) for q+ ~ U[1-q_M, q_M]; inf at 1/2, 1 at 1."""
    q = np.asarray(q_M, dtype=float)
    if np.any(q < 0.5) or np.any(q > 1):
        raise ValueError(f"q_M must lie in [1/2, 1], got {q_M!r}")
    safe = np.where(q > 0.5, q, 1.0)
    return _out(np.where(q > 0.5, math.log(2.0) / np.log(2.0 * safe), np.inf))


def qmodel_response(n, i):
    """E4: averaged response after n layers at offsets i (cells), any i.i.d. q with <q+> = 1/2:
    C(n, (n+i)/2) / 2^n where |i| <= n and n + i is even, else 0. Variance n."""
    i = np.asarray(i)
    ok = (np.abs(i) <= n) & ((n + i) % 2 == 0)
    k = np.where(ok, (n + i) // 2, 0)
    logw = special.gammaln(n + 1) - special.gammaln(k + 1) - special.gammaln(n - k + 1) - n * math.log(2.0)
    return _out(np.where(ok, np.exp(logw), 0.0))


# ---- three-leg lattice


def threeleg_c0(p_mean, tan_psi):
    """E5/E6 ray slope sqrt(1 - p) tan(psi), in units where x = i tan(psi) and a layer is 1.

    In cells per layer (what the lattice response shows) it is sqrt(1 - p): the recursion
    only involves Fx / tan(psi), so tan(psi) is the aspect ratio of a cell."""
    return _out(np.sqrt(1.0 - np.asarray(p_mean, float)) * np.asarray(tan_psi, float))


def threeleg_second_moment(p, n):
    """E5: sum_i i^2 G(i, n) = (1 - p) n^2 (cells^2) for a unit point load, any tan(psi)."""
    return _out((1.0 - np.asarray(p, float)) * np.asarray(n, float) ** 2)


def threeleg_pure_response(p, n, L, tan_psi=1.0, mu=0.0):
    """Ft (units of the load) at layer n of the pure lattice (fixed p), periodic width L,
    unit point load at site L//2 of layer 0, no gravity; seed eqs. (wemicro1, wemicro2), with
    the middle leg leaning by mu (docs/physics.md section 3.7: it takes p Ft - mu Fx/tan(psi),
    the diagonals the rest)."""
    left = lambda a: np.roll(a, 1)  # noqa: E731  a[i-1] at site i
    right = lambda a: np.roll(a, -1)  # noqa: E731  a[i+1] at site i
    Ft, Fx = np.zeros(L), np.zeros(L)
    Ft[L // 2] = 1.0
    for _ in range(n):
        Fx_new = (0.5 * (left(Fx) + right(Fx)) + 0.5 * (1 - p) * tan_psi * (left(Ft) - right(Ft))
                  + 0.5 * mu * (left(Fx) - right(Fx)))
        Ft = (p * Ft + 0.5 * (1 - p) * (left(Ft) + right(Ft)) + (left(Fx) - right(Fx)) / (2 * tan_psi)
              - mu * Fx / tan_psi + 0.5 * mu * (left(Fx) + right(Fx)) / tan_psi)
        Fx = Fx_new
    return Ft


def threeleg_osl_rays(p, mu):
    """(l+, l-, w+, w-): the rays of the mean three-leg lattice with a leaning middle leg
    (docs/physics.md section 3.7), slopes in cells per layer from the OSL closure
    l^2 - mu l - c0^2 = 0 with c0^2 = 1 - p, and their weights -l-/(l+ - l-), l+/(l+ - l-)
    (a point load's horizontal force is zero: w+ l+ + w- l- = 0)."""
    d = math.sqrt(mu * mu + 4.0 * (1.0 - p))
    lp, lm = 0.5 * (mu + d), 0.5 * (mu - d)
    return lp, lm, -lm / (lp - lm), lp / (lp - lm)


def threeleg_third_moment(p, mu, n):
    """sum_i i^3 G(i, n) (cells^3) of the pure lattice with a leaning middle leg, unit point
    load (section 3.7): mu (1 - p) (n - 1) n (2n - 1) / 2, exactly; the continuum's
    w+ l+^3 + w- l-^3 = mu c0^2 per n^3."""
    n = np.asarray(n, float)
    return _out(mu * (1.0 - p) * (n - 1.0) * n * (2.0 * n - 1.0) / 2.0)


def threeleg_dropped_response(p, n, L):
    """Mean Ft (units of the load) at layer n under model.rearrange = "drop_tensile", unit
    point load at site L//2 of layer 0, no gravity, periodic width L > 2n, <p> = p
    (docs/physics.md section 3.6): the central grain keeps p^n, and a grain |x| = j >= 1
    sites out holds what the centre sent on at layer n - j, (1 - p) p^(n-j) / 2. Exact for
    random p too (the p's of distinct central grains are independent)."""
    G = np.zeros(L)
    c = L // 2
    G[c] = p**n
    for j in range(1, n + 1):
        G[c + j] = G[c - j] = 0.5 * (1.0 - p) * p ** (n - j)
    return G


def threeleg_dropped_c2(p, a, b):
    """c_R^2 (cells per layer, squared) from second moments on the window (a, b] under
    drop_tensile with a unit point load (section 3.6): <J(n)> = n - sum_{m<n} p^(m+1), the
    central grain's middle leg being the only one left."""
    J = lambda n: n - sum(p ** (m + 1) for m in range(n))  # noqa: E731
    return _out((J(b) - J(a)) / (b - a))


# ---- wave equation


def wave_noiseless_r1(n, L):
    """E8: exact leapfrog response at Courant number 1 after n layers (units of the load),
    periodic width L, load at L//2 with zero initial shear: 1/2 at L//2 +- n (mod L)."""
    s = np.zeros(L)
    np.add.at(s, [(L // 2 + n) % L, (L // 2 - n) % L], 0.5)
    return s



# ---- q-model: exact second moment at finite depth (derived)


def qmodel_two_point(j_max, L, q_var=1.0 / 12.0, w_g=1.0, initial=None, mean0=0.0):
    """W_j(d) = <w(i, j) w(i+d, j)> (units of w_g^2) of the q-model under gravity on a periodic
    strip of L sites, for j = 0 .. j_max; shape (j_max + 1, L), d = 0 .. L-1. The top row
    w(., 0) has mean mean0 and two-point function `initial` (default 0: w(., 0) = 0).
    With w_g = 0 and a zero-mean i.i.d. overload of variance s2 (initial = s2 at d = 0),
    W_j is the exact mean of the correlation C(D) of the response (E12).

    Exact for i.i.d. q+ of mean 1/2 and variance q_var (uniform [0, 1]: 1/12; U[1-q_M, q_M]:
    (2 q_M - 1)^2/12). Derived: w'(i) = w_g + a_i w(i-1) + b_i w(i+1) with a_i = q+(i-1),
    b_i = 1 - q+(i+1), independent of the row they multiply; a and b of one row are
    correlated only through a common emitter, so
        W'(d) = w_g^2 + 2 w_g m + (1/2 + 2 q_var [d=0]) W(d)
                + (1/4 - q_var [d=-2]) W(d+2) + (1/4 - q_var [d=2]) W(d-2),
    m = mean0 + j w_g the mean (E2). The coefficients of every W(e) add up to 1 (conservation)."""
    if L < 5:
        raise ValueError("L must be at least 5 sites")
    W = np.zeros((j_max + 1, L))
    if initial is not None:
        W[0] = np.asarray(initial, dtype=float)
    d0 = np.zeros(L)
    d0[0] = 1.0
    dp2, dm2 = np.roll(d0, 2), np.roll(d0, -2)   # indicators of d = +2 and d = -2 (mod L)
    for j in range(j_max):
        w = W[j]
        m = mean0 + j * w_g
        W[j + 1] = (w_g * w_g + 2.0 * w_g * m + (0.5 + 2.0 * q_var * d0) * w
                    + (0.25 - q_var * dm2) * np.roll(w, -2) + (0.25 - q_var * dp2) * np.roll(w, 2))
    return W


def qmodel_v2(j, L, q_var=1.0 / 12.0):
    """<v^2> at depth j (dimensionless), v = w/<w>, from the exact two-point function; tends
    to 3/2 (E1) for uniform q as j -> inf, like j^(-1/2)."""
    j = int(j)
    if j < 1:
        raise ValueError("depth must be >= 1")
    return float(qmodel_two_point(j, L, q_var)[j, 0] / j**2)
