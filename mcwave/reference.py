"""Plain vectorised numpy versions of every kernel: the independent reference the tests
compare the numba kernels against, and the baseline `mcwave bench` measures.

Each function transcribes the update rule of PHYSICS.md literally (np.roll for the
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
    """Vertical components (fR, fL) sent down the right and left legs (PHYSICS.md 1.2)."""
    return 0.5 * ((1.0 - p) * Ft + Fx / tan_psi), 0.5 * ((1.0 - p) * Ft - Fx / tan_psi)
