"""Plain vectorised numpy versions of every kernel: the independent reference the tests
compare the numba kernels against, and the baseline `mcwave bench` measures.

Each function transcribes the update rule of docs/physics.md literally (np.roll for the
periodic neighbours), on arrays of shape (L, B), and draws its random numbers with the
numpy twin of the counter-based generator, so it sees the same medium as the kernel.
"""
import numpy as np

from .rng import uniform01_np


def _left(a):
    """a[i-1] at site i (periodic)."""
    return np.roll(a, 1, axis=0)


def _right(a):
    """a[i+1] at site i (periodic)."""
    return np.roll(a, -1, axis=0)


def uniform_layer(key, n, L, rid0, B):
    """Uniforms for layer n, shape (L, B), realisations rid0 .. rid0+B-1."""
    return uniform01_np(key, n, np.arange(L)[:, None], rid0 + np.arange(B)[None, :])


def threeleg(Ft, Fx, gravity, key, rid0, n_from, n_to, p_lo, p_hi, tan_psi):
    """Seed eqs. (wemicro1, wemicro2) with the emitting grain's p ~ U[p_lo, p_hi].

    Returns the new (Ft, Fx); Fx here is the true horizontal force (not divided by tan psi)."""
    Ft, Fx = Ft.copy(), Fx.copy()
    L, B = Ft.shape
    for n in range(n_from, n_to):
        p = p_lo + (p_hi - p_lo) * uniform_layer(key, n, L, rid0, B) if p_hi > p_lo else np.full((L, B), p_lo)
        a = (1.0 - p) * Ft
        Fx_new = 0.5 * (_left(Fx) + _right(Fx)) + 0.5 * tan_psi * (_left(a) - _right(a))
        Ft_new = gravity + p * Ft + 0.5 * (_left(a) + _right(a)) + (_left(Fx) - _right(Fx)) / (2.0 * tan_psi)
        Ft, Fx = Ft_new, Fx_new
    return Ft, Fx


def threeleg_legs(Ft, Fx, p, tan_psi):
    """Vertical components (fR, fL) sent down the right and left legs (docs/physics.md
    section 3.2)."""
    return 0.5 * ((1.0 - p) * Ft + Fx / tan_psi), 0.5 * ((1.0 - p) * Ft - Fx / tan_psi)


def qmodel(w, gravity, key, rid0, n_from, n_to, q_lo, q_hi):
    """Seed eq. (liudiscret): q+ of the emitting grain ~ U[q_lo, q_hi]. Returns the new w."""
    w = w.copy()
    L, B = w.shape
    for n in range(n_from, n_to):
        q = q_lo + (q_hi - q_lo) * uniform_layer(key, n, L, rid0, B) if q_hi > q_lo else np.full((L, B), q_lo)
        w = gravity + _left(q * w) + _right((1.0 - q) * w)
    return w


def wave_noise(key, layer, n_cells, rid0, B, eps):
    """1 + v on the noise cells of one noise layer, shape (n_cells, B)."""
    return 1.0 + eps * (2.0 * uniform_layer(key, layer, n_cells, rid0, B) - 1.0)


def wave(s0, gravity, key, rid0, n_to, r, eps, ell, tau, history=False):
    """Leapfrog for d_tt s = d_xx[c0^2 (1+v) s] from s[0] = s0 with zero shear
    (docs/physics.md section 4.2).

    v is constant over cells of ell sites and tau layers (tau = 0: frozen). Returns
    s[n_to], or the list of (s[n], 1 + v[n]) for n = 0 .. n_to with history=True."""
    L, B = s0.shape
    prev, cur = None, s0.copy()
    out = []
    for n in range(n_to + 1):
        if eps > 0:
            layer = n // tau if tau > 0 else 0
            onev = np.repeat(wave_noise(key, layer, L // ell, rid0, B, eps), ell, axis=0)
        else:
            onev = np.ones((L, B))
        if history:
            out.append((cur, onev))
        if n == n_to:
            break
        u = onev * cur
        d2u = _right(u) - 2.0 * u + _left(u)
        nxt = cur + gravity + 0.5 * r * r * d2u if n == 0 else 2.0 * cur - prev + r * r * d2u
        prev, cur = cur, nxt
    return out if history else cur
