"""What theory predicts for the ray speed a run measures: c_R/c0 of the wave equation on
the layer window of the second-moment estimator (observables/response.py), each
prediction with its validity condition stated and tested.

Every function here takes the noise of the scene (its law, ell, tau, Courant number r) and
the window (a, b] of recorded depths; the law is eps for v ~ U[-eps, eps] or, for a tabled
noise (gaussian, bimodal, discrete: docs/physics.md 9.5), its schema.Dist, whose sampled
moments enter (noise_moments); the estimator averages c^2(m)/c0^2 over the layers
m = a .. b-1 (layer 0, if included, with weight 1/2: the first half step).
"""
import functools
import math

import numpy as np

from .continuum import cR_homogenised, vbar2_uniform
from .grid import e10_shift_lattice, e10_shift_stationary

TRUNCATION_FRACTION = 0.5  # a truncated theory is in range while its next term <= this x se


def noise_moments(law):
    """(<v^2>, homogenised c/c0 = <(1 + v)^-1>^(-1/2)) of the noise law: eps (the uniform
    formulas, as they always were) or a tabled Dist (the moments of its table)."""
    if hasattr(law, "moment"):
        return law.moment(2), 1.0 / math.sqrt(law.inverse_moment())
    return vbar2_uniform(law), cR_homogenised(law)


def moment_window(per_layer, a, b):
    """Mean of a per-layer quantity over the layers a .. b-1 that the second-moment
    estimator on the window (a, b] averages (layer 0 with weight 1/2)."""
    x = np.asarray(per_layer, dtype=np.float64)
    if not 0 <= a < b <= len(x):
        raise ValueError(f"window ({a}, {b}] outside 0 .. {len(x)}")
    w = np.ones(b - a)
    if a == 0:
        w[0] = 0.5
    return float((w * x[a:b]).sum() / w.sum())


def ray_transient(law, r, ell, tau):
    """Layers before the layer shift of the ray speed settles: four crossings of a noise
    cell for frozen noise (4 ell / r), four memory times min(ell / r, tau) for block
    noise, none for white noise (tau = 1, E9) or none at all."""
    if noise_moments(law)[0] == 0 or tau == 1:
        return 0
    memory = ell / r if tau == 0 else min(ell / r, tau)
    return int(math.ceil(4.0 * memory))


def block_truncation(law, r, ell, tau):
    """Estimated next-order term of the second-order block shift 1 - c^2/c0^2: the exact
    frozen one (homogenised - vbar2) times the square of the block-to-frozen ratio at
    second order (assumed; it bounds the measured fourth order by a factor ~2 at tau = 4
    and 16)."""
    vb, hom = noise_moments(law)
    if vb == 0:
        return 0.0
    ratio = e10_shift_stationary(vb, r, ell, tau) / vb
    return abs(1.0 - hom**2 - vb) * ratio**2


@functools.lru_cache(maxsize=64)
def second_order_window(law, r, ell, tau, a, b):
    """c_R/c0 of second order on the grid, averaged like the estimator on (a, b] (cached:
    the quadrature costs O(b^2) and a run asks at every checkpoint)."""
    shift = e10_shift_lattice(noise_moments(law)[0], r, ell, tau, b)
    return math.sqrt(1.0 - moment_window(shift, a, b))


def wave_ray_speed(law, r, ell, tau, a, b, se):
    """Predictions of c_R/c0 on the window (a, b], measured with standard error `se` (of
    c_R/c0): a list of (name, value, exact, valid, reason).

    exact: the prediction is the estimator's expectation (no noise; white noise, E9).
    Frozen noise: homogenisation (exact as k -> 0, valid past the transient) and second
    order on the grid (valid while the exact next term, homogenised - second, is at most
    TRUNCATION_FRACTION x se). Block noise: second order on the grid, valid while the
    estimated next term (block_truncation) is."""
    vb, hom = noise_moments(law)
    if vb == 0:
        return [("no noise: c0 exactly", 1.0, True, True, "")]
    if tau == 1:
        return [("E9, white noise: c0 exactly", 1.0, True, True, "")]
    second = second_order_window(law, r, ell, tau, a, b)
    out = []
    if tau == 0:
        t = ray_transient(law, r, ell, tau)
        out.append(("homogenised 1/<(1+v)^-1>^1/2 (exact as k -> 0)", hom, False, a >= t,
                    "" if a >= t else f"the window starts before the transient, 4 ell/c0 = {t} layers"))
        next_term = abs(hom - second)
    else:
        next_term = 0.5 * block_truncation(law, r, ell, tau) / second
    ok = next_term <= TRUNCATION_FRACTION * se
    out.append(("second order on the grid", second, False, ok,
                "" if ok else f"next order ~{next_term:.2g} exceeds half the standard error"))
    return out
