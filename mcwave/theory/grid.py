"""Second-order theory on the leapfrog grid itself (derived; docs/physics.md section 9.2):
the E10 shift with the engine's fixed cells and redraw layers, and the Bourret mean
response of the scheme."""
import math

import numpy as np

from ._util import _check_vbar2

# ---- the leapfrog on the grid: exact second order and the Bourret mean response (derived)
#
# The engine integrates s[n+1] = 2 s[n] - s[n-1] + r^2 D2((1 + v[n]) s[n]) (first step
# s[1] = s[0] + r^2/2 D2 u[0]), with v constant on cells [c ell, (c+1) ell) and redrawn at
# the layers n = 0, tau, 2 tau, ... (the same layers in every realisation). The formulas of
# docs/physics.md section 6 are for the continuum in space and time with stationary noise; the
# functions below are the same second-order theory done on the grid, in discrete time, with
# the engine's redraw layers. Space is made stationary by a random cell offset: the cell
# correlation is then vbar2 (1 - |d|/ell)+ on the integers (spectrum_lattice_cells).
#
# Derivation. First order: s1[n] = r^2 sum_{m<n} w_m Q_{n-m} * (v[m] s0[m]), where Q_t is
# the response at t layers of the homogeneous leapfrog to a kick D2 delta (Q_1 = D2 delta)
# and w_0 = 1/2 (the half first step), w_m = 1 otherwise. E10 with sum_j s0[m, j] = F:
#     1 - c^2(n)/c0^2 = -<sum_i v[n,i] s[n,i]>/F
#                     = -r^2 sum_{t=1}^{n} w_{n-t} g(n, n-t) sum_d C(d) Q_t(d) + O(v^4),
# g(n, m) = 1 when v[n] and v[m] are the same draw. For frozen noise the sum over t tends
# to vbar2 exactly (sum_t sin(w t)/sin w = 1/(r^2 lambda), Abel), whatever r and ell.
# Its continuum limit, r -> 0 and ell -> inf at fixed B = r tau / ell, is cR_cells_block.
# At r -> 0 alone it becomes the continuum-time theory on the lattice, whose waves obey
# omega = 2 c0 sin(q/2); cR_bourret(spectrum_lattice_cells) uses omega = c0 q instead,
# and is off by ~5% in the shift at ell = 4 (the check's reference rows show it).


def cells_correlation(vbar2, ell):
    """C(d) = vbar2 (1 - d/ell) for d = 0 .. ell-1 (v^2 units): cells of ell sites with a
    random offset, on the integers."""
    ell = int(ell)
    if ell < 1:
        raise ValueError(f"ell must be a positive integer (sites), got {ell!r}")
    return float(_check_vbar2(vbar2)) * (1.0 - np.arange(ell) / ell)


def leapfrog_kick_response(r, t_max, d_max):
    """Q[t, d], t = 0 .. t_max, d = 0 .. d_max (dimensionless): the noiseless leapfrog at
    Courant number r, from zero, kicked at layer 1 by D2 delta (Q[1, 0] = -2, Q[1, 1] = 1);
    Q[t] = 2 Q[t-1] - Q[t-2] + r^2 D2 Q[t-1]. Even in d; computed without wrap-around."""
    if not 0 < r <= 1:
        raise ValueError(f"Courant number must lie in (0, 1], got {r!r}")
    half = t_max + d_max + 2
    L = 2 * half + 1
    prev, cur = np.zeros(L), np.zeros(L)
    cur[half - 1: half + 2] = (1.0, -2.0, 1.0)
    out = np.zeros((t_max + 1, d_max + 1))
    if t_max >= 1:
        out[1] = cur[half: half + d_max + 1]
    r2 = r * r
    for t in range(2, t_max + 1):
        lap = np.zeros(L)
        lap[1:-1] = cur[:-2] - 2.0 * cur[1:-1] + cur[2:]
        prev, cur = cur, 2.0 * cur - prev + r2 * lap
        out[t] = cur[half: half + d_max + 1]
    return out


def _tau_layers(tau):
    """The engine's tau as an int: 0 frozen (also inf), >= 1 redraw every tau layers."""
    if tau is None or (isinstance(tau, float) and math.isinf(tau)):
        return 0
    t = int(tau)
    if t != tau or t < 0:
        raise ValueError(f"tau must be 0 / inf (frozen) or a positive integer (layers), got {tau!r}")
    return t


def _same_draw(n, m, tau):
    """Whether layers n and m (arrays) use the same noise draw."""
    return np.ones(np.broadcast(n, m).shape, bool) if tau == 0 else (np.asarray(n) // tau == np.asarray(m) // tau)


def _memory_weights(n, tau):
    """w_m g(n, m) for m = n-1 .. 0, i.e. for t = n - m = 1 .. n."""
    t = np.arange(1, n + 1)
    m = n - t
    return np.where(m == 0, 0.5, 1.0) * _same_draw(n, m, tau)


def e10_shift_lattice(vbar2, r, ell, tau, n_max):
    """1 - c^2(n)/c0^2 = -<sum_i v[n,i] s[n,i]>/F (dimensionless) for n = 0 .. n_max: the
    E10 ray-speed shift layer by layer, second order, exact on the grid (derived, see the
    block comment above). tau: 0 or inf frozen, else the engine's redraw period in layers
    (tau = 1 is white: 0 exactly, E9)."""
    tau = _tau_layers(tau)
    C = cells_correlation(vbar2, ell)
    Q = leapfrog_kick_response(r, n_max, len(C) - 1)
    wd = np.where(np.arange(len(C)) == 0, 1.0, 2.0) * C   # both signs of d
    q = Q @ wd                                             # sum_d C(d) Q_t(d), t = 0 .. n_max
    out = np.zeros(n_max + 1)
    for n in range(1, n_max + 1):
        out[n] = -r * r * np.dot(_memory_weights(n, tau), q[1:n + 1])
    return out


def e10_window(shift, n0, n1):
    """Mean of a per-layer quantity over layers n0+1 .. n1: what the E10 estimator from the
    first differences of M2 at layers n0 and n1 measures."""
    if not 0 <= n0 < n1 < len(shift):
        raise ValueError(f"window ({n0}, {n1}] outside 0 .. {len(shift) - 1}")
    return float(np.mean(np.asarray(shift)[n0 + 1:n1 + 1]))


def e10_shift_stationary(vbar2, r, ell, tau, t_max=4096):
    """Long-time layer-averaged 1 - c^2/c0^2 of the grid theory: r^2 sum_{t>=1} (1 - t/tau)
    sum_d C(d) (-Q_t(d)) for block noise, vbar2 for frozen, 0 for white (tau = 1)."""
    tau = _tau_layers(tau)
    if tau == 0:
        return float(_check_vbar2(vbar2))
    C = cells_correlation(vbar2, ell)
    Q = leapfrog_kick_response(r, tau, len(C) - 1)
    q = Q @ (np.where(np.arange(len(C)) == 0, 1.0, 2.0) * C)
    t = np.arange(1, tau)
    return float(-r * r * np.dot(1.0 - t / tau, q[1:tau]))


def bourret_mean_response(r, load, depths, vbar2=0.0, ell=1, tau=0, cells="random"):
    """<s>(i, n) of the engine's leapfrog on a periodic grid, second order resummed
    (Bourret / first-order smoothing), at the layers `depths`; shape (len(depths), L).

    load: s[0] on the L sites (zero initial shear). With vbar2 = 0 this is the noiseless
    scheme itself. Derived: per wavenumber k, with lambda = 4 sin^2(k/2),
        s_k[n+1] = 2 s_k[n] - s_k[n-1] - r^2 lambda (s_k[n] + S_k[n]),
        S_k[n]   = r^2 sum_{t=1}^{n} w_{n-t} g(n, n-t) Mh_k(t) s_k[n-t],
        Mh_k(t)  = sum_d C(d) Q_t(d) e^{-ikd},
    (first step halved), the noise cells stationary (random offset), the redraw layers the
    engine's. Exact to second order in v at fixed depth, resummed like Bourret's equation.

    cells = "fixed": the engine's own cells, sites [c ell, (c+1) ell) of the array (the
    load's centre L//2 is then a cell edge when ell divides L//2). The same equation in
    real space with <v(i) v(j)> = vbar2 [i//ell == j//ell]:
        S[n](i) = r^2 sum_t w g sum_{|d|<ell} [i//ell == (i-d)//ell] Q_t(d) s[n-t](i-d).
    A load narrower than the cells feels where the cell edges are; for loads much wider
    than ell the two agree."""
    if cells == "fixed" and vbar2 > 0 and ell > 1:
        return _bourret_fixed_cells(r, load, depths, vbar2, ell, tau)
    if cells not in ("random", "fixed"):
        raise ValueError(f"cells must be 'random' or 'fixed', got {cells!r}")
    load = np.asarray(load, dtype=float)
    L = load.size
    depths = [int(d) for d in depths]
    n_max = max(depths) if depths else 0
    tau = _tau_layers(tau)
    k = 2.0 * math.pi * np.fft.rfftfreq(L)
    lam = 4.0 * np.sin(0.5 * k) ** 2
    r2 = r * r
    S = np.zeros((n_max + 1, k.size), dtype=complex)
    S[0] = np.fft.rfft(load)
    noisy = vbar2 > 0
    if noisy:
        C = cells_correlation(vbar2, ell)
        Q = leapfrog_kick_response(r, n_max, len(C) - 1)
        d = np.arange(len(C))
        wd = np.where(d == 0, 1.0, 2.0) * C
        Mh = (Q * wd) @ np.cos(np.outer(d, k))   # (t, k)
    for n in range(n_max):
        sig = 0.0
        if noisy and n > 0:
            w = _memory_weights(n, tau)
            nz = np.flatnonzero(w)
            if nz.size:
                t = nz + 1
                sig = r2 * np.einsum("t,tk,tk->k", w[nz], Mh[t], S[n - t])
        rhs = -r2 * lam * (S[n] + sig)
        S[n + 1] = S[n] + 0.5 * rhs if n == 0 else 2.0 * S[n] - S[n - 1] + rhs
    return np.stack([np.fft.irfft(S[n], n=L) for n in depths]) if depths else np.zeros((0, L))


def _bourret_fixed_cells(r, load, depths, vbar2, ell, tau):
    """bourret_mean_response with the engine's fixed cells, in real space (periodic)."""
    load = np.asarray(load, dtype=float)
    L = load.size
    depths = [int(d) for d in depths]
    n_max = max(depths) if depths else 0
    tau = _tau_layers(tau)
    r2 = r * r
    Q = leapfrog_kick_response(r, n_max, ell - 1)
    i = np.arange(L)
    ds = np.arange(-(ell - 1), ell)
    same = np.stack([(i // ell) == (((i - d) % L) // ell) for d in ds]).astype(float) * vbar2  # (d, i)
    Qd = Q[:, np.abs(ds)]                                                                     # (t, d)
    s = np.zeros((n_max + 1, L))
    s[0] = load
    for n in range(n_max):
        sig = np.zeros(L)
        if n > 0:
            w = _memory_weights(n, tau)
            nz = np.flatnonzero(w)
            if nz.size:
                t = nz + 1
                hist = s[n - t]                                    # (t, i)
                for k, d in enumerate(ds):
                    sig += same[k] * np.roll((w[nz] * Qd[t, k]) @ hist, d)
                sig *= r2
        u = s[n] + sig
        lap = np.roll(u, 1) - 2.0 * u + np.roll(u, -1)
        s[n + 1] = s[n] + 0.5 * r2 * lap if n == 0 else 2.0 * s[n] - s[n - 1] + r2 * lap
    return np.stack([s[n] for n in depths]) if depths else np.zeros((0, L))
