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


def mean_field_log_moments(k_max, q_lo, q_hi):
    """log E[V^k], k = 0 .. k_max, of the deep limit law of v = w/<w> on the infinite tree under
    gravity, for q+ ~ U[q_lo, q_hi] with q_lo + q_hi = 1 (so each share s, q+ or 1 - q+, is
    U[q_lo, q_hi] too). Gravity and the top load drop out of the limit, which is the fixed point
    of V = s1 V1 + s2 V2 (V1, V2, s1, s2 independent, E[V] = 1), so
        m_k (1 - 2 E[s^k]) = sum_{j=1}^{k-1} C(k, j) E[s^j] E[s^(k-j)] m_j m_(k-j),
    summed in logs (the moments grow like k^(k/beta))."""
    from scipy.special import gammaln, logsumexp

    if abs(q_lo + q_hi - 1.0) > 1e-12 or not 0.0 <= q_lo < q_hi <= 1.0:
        raise ValueError(f"needs q+ ~ U[1 - q_M, q_M], got U[{q_lo!r}, {q_hi!r}]")
    j = np.arange(k_max + 1, dtype=np.float64)
    log_es = (np.log(q_hi) * (j + 1) + np.log1p(-(q_lo / q_hi) ** (j + 1)) if q_lo > 0 else np.log(q_hi) * (j + 1)) \
        - np.log((j + 1) * (q_hi - q_lo))
    lm = np.zeros(k_max + 1)
    for k in range(2, k_max + 1):
        i = np.arange(1, k)
        terms = gammaln(k + 1) - gammaln(i + 1) - gammaln(k - i + 1) + log_es[i] + log_es[k - i] + lm[i] + lm[k - i]
        lm[k] = logsumexp(terms) - np.log1p(-2.0 * np.exp(log_es[k]))
    return lm


def moment_beta(log_m, k):
    """The tail exponent beta implied by the growth of the moments around order k: a fit of
    log m_j = (j / beta) log j + c j + d log j + e over j = k - 20 .. k + 20 (log P ~ -a v^beta
    makes log m_j = (j / beta) log j + O(j))."""
    js = np.arange(k - 20, k + 21, dtype=np.float64)
    A = np.stack([js * np.log(js), js, np.log(js), np.ones_like(js)], axis=1)
    return 1.0 / np.linalg.lstsq(A, log_m[k - 20:k + 21], rcond=None)[0][0]


def mean_field_limit_density(q_lo, q_hi, h=0.004, v_max=14.0, iterations=80, nodes=200):
    """The density of the tree's deep limit law on the grid v = 0, h, 2h, .. <= v_max, by
    iterating V <- s1 V1 + s2 V2 from E1's 4 v e^-2v: the density of s V (s ~ U[q_lo, q_hi],
    the share of q+ ~ U[q_lo, q_hi] with q_lo + q_hi = 1) by Gauss-Legendre quadrature over s
    with log-linear interpolation, then its self-convolution summed directly (positive terms,
    so the far tail keeps its relative accuracy). The map contracts every mode but the scale
    (E[s1 + s2] = 1), so the result is rescaled to mean 1 at the end. Discretisation errors are
    O(h^2) (theory.mean_field_log_moments gives the exact moments to compare). Needs q_lo >= 0.05:
    nearer 0 the quadrature of f(v/s)/s over s is poor (at q_lo = 0 the law is E1's). Returns (v, f)."""
    from numpy.polynomial.legendre import leggauss

    if abs(q_lo + q_hi - 1.0) > 1e-12 or not 0.05 <= q_lo < q_hi <= 0.95:
        raise ValueError(f"needs q+ ~ U[1 - q_M, q_M] with 0.05 <= 1 - q_M, got U[{q_lo!r}, {q_hi!r}]")
    v = np.arange(int(round(v_max / h)) + 1) * h
    f = 4.0 * v * np.exp(-2.0 * v)
    x, w = leggauss(nodes)
    s, w = 0.5 * (q_hi - q_lo) * x + 0.5 * (q_lo + q_hi), 0.5 * w
    for _ in range(iterations):
        logf = np.log(np.maximum(f, 1e-300))
        g = np.zeros_like(v)
        for sj, wj in zip(s, w):
            g += wj * np.exp(np.interp(v / sj, v, logf, right=-690.0)) / sj
        f = np.convolve(g, g)[:v.size] * h
        f /= f.sum() * h
    mean = (f * v).sum() * h
    return v, np.exp(np.interp(v * mean, v, np.log(np.maximum(f, 1e-300)), right=-690.0)) * mean


def mean_field_limit_survival(points, q_lo, q_hi, **kw):
    """S(v) = P(V >= v) of the tree's deep limit law at `points` (mean_field_limit_density)."""
    v, f = mean_field_limit_density(q_lo, q_hi, **kw)
    h = v[1] - v[0]
    S = np.cumsum((f * h)[::-1])[::-1] - 0.5 * f * h           # trapezoid from v to the grid's end
    return np.exp(np.interp(points, v, np.log(np.maximum(S, 1e-300))))
