"""What a user would write instead of mcwave: each model's update in plain numpy over a
(sites, realisations) array, the disorder drawn with numpy's own generator
(`numpy.random.default_rng().random((L, B))` per layer), `np.roll` for the periodic
neighbours. The bench's honest baseline (section 1): mcwave/reference's twins draw with a
numpy transcription of mcwave's counter hash, slower than numpy's generator, so a ratio
against them flatters mcwave.

Each `advance(F, ..., gen, layers)` runs `layers` layers of one load channel under gravity
g in place and returns nothing; with the disorder fixed it is the same update as the kernel
(tests/test_bench.py compares it with mcwave/reference to round-off).
"""
import numpy as np


def wave(P, S, gen, layers, eps, r2, g=1.0):
    """Staggered leapfrog of the stochastic wave equation, noise redrawn every layer on
    every site: v ~ U[-eps, eps], u = (1 + v) P."""
    L, B = P.shape
    for _ in range(layers):
        v = eps * (2.0 * gen.random((L, B)) - 1.0) if eps > 0 else 0.0
        u = (1.0 + v) * P
        S -= r2 * (np.roll(u, -1, axis=0) - u)
        P += g - (S - np.roll(S, 1, axis=0))


def threeleg(F, X, gen, layers, p_lo, p_hi, g=1.0):
    """Random three-leg lattice, p ~ U[p_lo, p_hi] per grain and layer (fixed p_lo if
    p_hi <= p_lo)."""
    L, B = F.shape
    for _ in range(layers):
        p = p_lo + (p_hi - p_lo) * gen.random((L, B)) if p_hi > p_lo else p_lo
        a = (1.0 - p) * F
        R = 0.5 * (a + X)
        Lg = 0.5 * (a - X)
        right, left = np.roll(R, 1, axis=0), np.roll(Lg, -1, axis=0)
        F[...] = g + p * F + right + left
        X[...] = right - left


def qmodel(W, gen, layers, q_lo, q_hi, g=1.0):
    """Scalar q-model, q+ ~ U[q_lo, q_hi] per grain and layer (fixed q_lo if q_hi <= q_lo)."""
    L, B = W.shape
    for _ in range(layers):
        q = q_lo + (q_hi - q_lo) * gen.random((L, B)) if q_hi > q_lo else q_lo
        right = q * W
        W[...] = g + np.roll(right, 1, axis=0) + np.roll(W - right, -1, axis=0)


def timer(case, width, batch, layers):
    """fn() -> seconds of `layers` layers of the user-written update of a bench case (the
    wave cases at Courant number 0.5, noise eps = 0.3 on every site), from the same top."""
    gen = np.random.default_rng(12345)
    top = 1.0 + np.random.default_rng(1).random((width, batch))
    a, b = np.empty((width, batch)), np.empty((width, batch))
    if case.startswith("wave"):
        eps = 0.3 if case == "wave_noise" else 0.0
        run = lambda: wave(a, b, gen, layers, eps, 0.25)
    elif case.startswith("threeleg"):
        lo, hi = (0.0, 1.0) if case == "threeleg" else (0.5, 0.5)
        run = lambda: threeleg(a, b, gen, layers, lo, hi)
    else:
        lo, hi = (0.0, 1.0) if case == "qmodel" else (0.5, 0.5)
        run = lambda: qmodel(a, gen, layers, lo, hi)

    def once():
        import time

        a[...] = top
        b.fill(0.0)
        t = time.perf_counter()
        run()
        return time.perf_counter() - t
    return once
