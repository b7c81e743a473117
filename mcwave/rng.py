"""Counter-based random numbers: every draw is a pure function of
(seed, stream, realisation id, layer, site).

No generator state exists anywhere, so a realisation gives the same numbers on any
rank, in any batch and after a resume. The hash is the splitmix64 finaliser `mix`, and
one 64-bit hash gives the uniforms of two neighbouring sites (a site pair 2m, 2m + 1):

    stream key  k_s   = mix(mix(seed) ^ (stream * GAMMA))        (once per run)
    layer key   k_n   = mix(k_s ^ (layer * GAMMA))                (once per layer)
    pair key    k_nm  = mix(k_n + m),  m = site >> 1              (once per site pair, per layer)
    hash        h     = mix(k_nm + realisation * GAMMA)           (once per realisation and pair)
    x           = h >> 32 for the even site 2m, h & (2^32 - 1) for the odd site 2m + 1
    uniform     u     = (x + 1/2) 2^-32

The hash over the realisation axis is exactly splitmix64's output sequence started at
`k_nm` (which passes BigCrush), and the kernels loop over realisations innermost and
contiguously, so each hash fills one element of two rows with plain vector stores. The
uniforms have 32 bits of resolution: 2^32 equally spaced values in (0, 1), symmetric
about 1/2 (mean exactly 1/2; never 0 or 1, so log(u) and log(1 - u) are finite). Per
(stream, layer, site pair) the realisation counter runs through 2^64 values before it
repeats. tests/test_rng_quality.py checks the statistics.

Kernels draw `lo + w u` for u ~ U(0, 1) as `a + b x` with (a, b) = affine(lo, w), one
multiply and one add per draw; a + b x is lo + w u up to one rounding.

The `_np` functions are their numpy forms, which the twins in mcwave/reference use.
"""
import numpy as np
from numba import float64, njit, uint64

GAMMA = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S32 = np.uint64(32)
_ONE = np.uint64(1)
_LOW32 = np.uint64(0xFFFFFFFF)
_TWO_M32 = 1.0 / 4294967296.0
_TWO_M33 = 0.5 / 4294967296.0
BITS = 32      # resolution of one uniform

# Streams: one per independent source of randomness in a scene.
STREAM_MEDIUM = 0      # p of the three-leg lattice, q of the q-model, v of the wave equation
STREAM_OVERLOAD = 1    # random overload at the top
STREAM_TREE = 2        # the q-model's mean-field tree: which grain each half-edge feeds


@njit(inline="always")
def mix(z):
    """splitmix64 finaliser of a uint64."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(inline="always")
def layer_key(stream_key_, layer):
    """Key of one layer (a uint64) within a stream."""
    return mix(stream_key_ ^ (uint64(layer) * GAMMA))


@njit(inline="always")
def pair_key(layer_key_, site):
    """Key of the site pair (2m, 2m + 1) holding `site`, within a layer."""
    return mix(layer_key_ + (uint64(site) >> _ONE))


@njit(inline="always")
def hash64(pair_key_, rid):
    """The 64-bit hash of realisation `rid` at a site pair: x of the even site in its high
    half, of the odd site in its low half."""
    return mix(pair_key_ + uint64(rid) * GAMMA)


@njit(inline="always")
def high(h):
    """x of the even site of a pair, as a float64 (0 <= x < 2^32)."""
    return float64(h >> _S32)


@njit(inline="always")
def low(h):
    """x of the odd site of a pair, as a float64."""
    return float64(h & _LOW32)


@njit(inline="always")
def half(h, site):
    """x of `site` (high half if even, low half if odd) from its pair's hash."""
    return float64((h >> (_S32 * (_ONE - (uint64(site) & _ONE)))) & _LOW32)


@njit(inline="always")
def affine(lo, w):
    """(a, b) with a + b x = lo + w u for u = (x + 1/2) 2^-32, up to one rounding."""
    return lo + w * _TWO_M33, w * _TWO_M32


@njit(inline="always")
def uniform01(pair_key_, site, rid):
    """Uniform draw in (0, 1) of realisation `rid` at `site`, whose pair key is given
    (exactly (x + 1/2) 2^-32: a = 2^-33, b = 2^-32 in a + b x)."""
    return _TWO_M33 + _TWO_M32 * half(hash64(pair_key_, rid), site)


@njit(inline="always")
def draw(pair_key_, site, rid, a, b):
    """a + b x of realisation `rid` at `site` (see affine)."""
    return a + b * half(hash64(pair_key_, rid), site)


@njit(inline="always")
def fill_pair(r0, r1, pk, rid0, a, b):
    """Rows r0 (even site) and r1 (odd site) of one site pair with key pk: a + b x for
    realisations rid0, rid0 + 1, ...: one hash per element of the two rows."""
    z = pk + uint64(rid0) * GAMMA
    for j in range(r0.shape[0]):
        h = mix(z)
        r0[j] = a + b * high(h)
        r1[j] = a + b * low(h)
        z += GAMMA


@njit(inline="always")
def fill_one(r, pk, site, rid0, a, b):
    """One row: a + b x of `site` (pair key pk) for realisations rid0, rid0 + 1, ..."""
    z = pk + uint64(rid0) * GAMMA
    s = _S32 * (_ONE - (uint64(site) & _ONE))
    for j in range(r.shape[0]):
        r[j] = a + b * float64((mix(z) >> s) & _LOW32)
        z += GAMMA


@njit(inline="always")
def fill_ring(ring, kn, r, L, rid0, a, b):
    """Sites r (even) and r + 1 of a strip of L sites (r alone if r + 1 = L), layer key kn,
    into rows r & 3 and (r + 1) & 3 of ring (>= 4 rows): the kernels' sweeps keep the rows
    of two site pairs in hand."""
    pk = pair_key(kn, r)
    if r + 1 < L:
        fill_pair(ring[r & 3], ring[(r + 1) & 3], pk, rid0, a, b)
    else:
        fill_one(ring[r & 3], pk, r, rid0, a, b)


@njit(cache=True)
def fill(out, key, layer, first, rid0, a, b):
    """out[c, j] = a + b x of site first + c, realisation rid0 + j, at `layer` of the
    stream with key `key` (any parity of `first`: a pair cut by either end is drawn alone)."""
    kn = layer_key(key, layer)
    n = out.shape[0]
    c = 0
    if n > 0 and (first & 1):
        fill_one(out[0], pair_key(kn, first), first, rid0, a, b)
        c = 1
    while c + 1 < n:
        fill_pair(out[c], out[c + 1], pair_key(kn, first + c), rid0, a, b)
        c += 2
    if c < n:
        fill_one(out[c], pair_key(kn, first + c), first + c, rid0, a, b)


# ---------------------------------------------------------------- quantile transforms
#
# The non-uniform distributions (schema.Dist: discrete, bimodal, beta, gaussian) are drawn
# as Q(x) of the same 32-bit x the uniform draws use (docs/physics.md section 9.5, "Drawing
# a general distribution"): kind STEP, a table of cut points c_1 < ... < c_{K-1} (integers
# below 2^32, as floats) and values v_0 .. v_{K-1}: Q(x) = v_k with k the number of cuts
# <= x, so value k has probability exactly (c_{k+1} - c_k) 2^-32; kind LINEAR, nodes
# v_0 .. v_N of the quantile function at u = j / N: Q(x) interpolates them linearly at
# u = (x + 1/2) 2^-32. Kernels draw x as a + b x with (a, b) = (0, 1), which is x exactly.

QUANTILE_NONE = 0      # a + b x as drawn (fixed or uniform)
QUANTILE_STEP = 1
QUANTILE_LINEAR = 2
NO_TABLE = np.zeros(0)


@njit(inline="always")
def quantile(x, kind, cut, val):
    """Q(x) of one draw x (0 <= x < 2^32, a float64) for the table (kind, cut, val)."""
    if kind == QUANTILE_STEP:
        m = cut.shape[0]
        if m <= 16:                          # the number of cuts <= x, without a branch to mispredict
            k = 0
            for c in range(m):
                k += cut[c] <= x
            return val[k]
        lo, hi = 0, m
        while lo < hi:                       # by bisection
            mid = (lo + hi) >> 1
            if cut[mid] <= x:
                lo = mid + 1
            else:
                hi = mid
        return val[lo]
    n = val.shape[0] - 1
    t = (_TWO_M33 + _TWO_M32 * x) * n
    j = min(int(t), n - 1)
    return val[j] + (t - j) * (val[j + 1] - val[j])


@njit(cache=True)
def fill_dist(out, key, layer, first, rid0, lo, hi, kind, cut, val):
    """out[c, j] = the draw of site first + c, realisation rid0 + j: lo + (hi - lo) u as
    a + b x (kind QUANTILE_NONE), else Q(x) of the table (fill with a + b x = x, then Q)."""
    if kind == QUANTILE_NONE:
        a, b = affine(lo, hi - lo)
        fill(out, key, layer, first, rid0, a, b)
        return
    fill(out, key, layer, first, rid0, 0.0, 1.0)
    for c in range(out.shape[0]):
        r = out[c]
        for j in range(r.shape[0]):
            r[j] = quantile(r[j], kind, cut, val)


@njit(cache=True)
def uniform_block(key, layer, n_sites, rid0, n_rids):
    """Uniforms of shape (n_sites, n_rids) for sites 0.. of one layer, drawn by the kernel
    path (used by tests to compare kernel and numpy twin)."""
    out = np.empty((n_sites, n_rids))
    a, b = affine(0.0, 1.0)
    fill(out, key, layer, 0, rid0, a, b)
    return out


# ---------------------------------------------------------------- numpy twins


def _mix_np(z):
    z = np.asarray(z, dtype=np.uint64)
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


def stream_key(seed, stream):
    """Key of `stream` under `seed`, a numpy uint64 scalar (computed once per run)."""
    s = _mix_np(np.array([seed], dtype=np.uint64))
    return _mix_np(s ^ (np.array([stream], dtype=np.uint64) * GAMMA))[0]


def affine_np(lo, w):
    """numpy twin of affine (float64 scalars)."""
    lo, w = np.float64(lo), np.float64(w)
    return lo + w * _TWO_M33, w * _TWO_M32


def bits_np(key, layers, sites, rids):
    """x (uint64 below 2^32) for broadcastable arrays of layers, sites and realisation ids
    under one stream key."""
    k = np.array([key], dtype=np.uint64)
    kn = _mix_np(k ^ (np.asarray(layers, dtype=np.uint64) * GAMMA))
    site = np.asarray(sites, dtype=np.uint64)
    km = _mix_np(kn + (site >> _ONE))
    h = _mix_np(km + np.asarray(rids, dtype=np.uint64) * GAMMA)
    return (h >> (_S32 * (_ONE - (site & _ONE)))) & _LOW32


def draw_np(key, layers, sites, rids, a, b):
    """numpy twin of the kernels' draws: a + b x for broadcastable arrays of layers, sites
    and realisation ids under one stream key."""
    return np.float64(a) + np.float64(b) * bits_np(key, layers, sites, rids).astype(np.float64)


def uniform01_np(key, layers, sites, rids):
    """Uniforms (x + 1/2) 2^-32 in (0, 1) for broadcastable arrays of layers, sites and
    realisation ids under one stream key."""
    return draw_np(key, layers, sites, rids, _TWO_M33, _TWO_M32)


def quantile_np(x, kind, cut, val):
    """numpy twin of quantile on an array of x (the same operations, so the same bits)."""
    x = np.asarray(x, dtype=np.float64)
    val = np.asarray(val, dtype=np.float64)
    if kind == QUANTILE_STEP:
        return val[np.searchsorted(np.asarray(cut, dtype=np.float64), x, side="right")]
    n = val.shape[0] - 1
    t = (_TWO_M33 + _TWO_M32 * x) * n
    j = np.minimum(t.astype(np.int64), n - 1)
    return val[j] + (t - j) * (val[j + 1] - val[j])


def draw_dist_np(key, layers, sites, rids, lo, hi, kind, cut, val):
    """numpy twin of fill_dist for broadcastable arrays of layers, sites and realisation ids."""
    if kind == QUANTILE_NONE:
        return draw_np(key, layers, sites, rids, *affine_np(lo, hi - lo))
    return quantile_np(bits_np(key, layers, sites, rids), kind, cut, val)
