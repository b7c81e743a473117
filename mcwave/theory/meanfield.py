"""The q-model on its mean-field tree (docs/physics.md section 2.5): the exact second moment at
finite depth and width, and its deep limit (derived for mcwave)."""
import numpy as np


def mean_field_share2(q_mean, q_var):
    """<s^2> of the share s one half-edge carries per unit weight: q+ or 1 - q+ with
    probability 1/2 each, so <s^2> = (<q+^2> + <(1 - q+)^2>) / 2 = q_var + (q_mean - 1/2)^2 + 1/4."""
    return q_var + (q_mean - 0.5) ** 2 + 0.25


def mean_field_v2(depths, L, q_mean=0.5, q_var=1.0 / 12.0, w_g=1.0, mean0=0.0, var0=0.0):
    """X_n = <w^2> per grain of the q-model on the mean-field tree of L grains per layer, exact
    for i.i.d. q+ (mean q_mean, variance q_var), gravity w_g on every layer n >= 1 and a top row
    of i.i.d. weights (mean mean0, variance var0); returned as <v^2> = X_n / m_n^2, m_n = mean0
    + n w_g, at each of `depths` (nan where m_n = 0).

    Grain r of layer n + 1 receives w_g and the shares of two half-edges taken from the 2L of
    layer n by a uniform random permutation. With probability p = 1/(2L - 1) they are the two
    halves of one grain and add up to its weight; otherwise they come from two grains i != j,
    and
        X_{n+1} = w_g^2 + 2 w_g m_n + p X_n + (1 - p) (2 <s^2> X_n + Y_n / 2),
    Y_n = <w_i w_j> = (T_n - L X_n) / (L (L - 1)), T_n = <(sum_i w_i)^2> = L var0 + (L m_n)^2
    (the sum is conserved, E7, and the grains of a layer are exchangeable). The shares' mean is
    1/2 whatever q_mean, so the mean is m_n = mean0 + n w_g (E2)."""
    depths = [int(n) for n in depths]
    s2 = mean_field_share2(q_mean, q_var)
    p = 1.0 / (2 * L - 1)
    X, m = mean0 * mean0 + var0, mean0
    out, want = {}, set(depths)
    for n in range(max(depths, default=0) + 1):
        if n in want:
            out[n] = X / (m * m) if m != 0 else np.nan
        Y = (L * var0 + (L * m) ** 2 - L * X) / (L * (L - 1.0)) if L > 1 else 0.0
        X = w_g * w_g + 2.0 * w_g * m + p * X + (1.0 - p) * (2.0 * s2 * X + 0.5 * Y)
        m += w_g
    return np.array([out[n] for n in depths])


def mean_field_v2_limit(q_mean=0.5, q_var=1.0 / 12.0):
    """The deep limit of <v^2> on the infinite tree under gravity: 1 / (2 (1 - 2 <s^2>)), i.e.
    1 / (1 - 4 q_var) at q_mean = 1/2 (3/2 for uniform q, as E1); inf where 2 <s^2> >= 1."""
    a = 2.0 * mean_field_share2(q_mean, q_var)
    return 0.5 / (1.0 - a) if a < 1.0 else np.inf
