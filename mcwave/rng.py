"""Counter-based random numbers: every draw is a pure function of
(seed, stream, realisation id, layer, site).

No generator state exists anywhere, so a realisation gives the same numbers on any
rank, in any batch and after a resume. The hash is the splitmix64 finaliser:

    stream key  k_s   = mix(mix(seed) ^ (stream * GAMMA))        (once per run)
    layer key   k_n   = mix(k_s ^ (layer * GAMMA))                (once per layer)
    site key    k_ni  = mix(k_n + site)                           (once per site, per layer)
    draw        x     = mix(k_ni + realisation * GAMMA)           (once per draw)

The last step is exactly splitmix64's output sequence started at `k_ni`, evaluated at
the realisation id, so the realisation axis (the innermost, vectorised loop of every
kernel) walks a generator that passes BigCrush. `uniform01` keeps the top 53 bits.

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
_S11 = np.uint64(11)
_TWO_M53 = 1.0 / 9007199254740992.0

# Streams: one per independent source of randomness in a scene.
STREAM_MEDIUM = 0      # p of the three-leg lattice, q of the q-model, v of the wave equation
STREAM_OVERLOAD = 1    # random overload at the top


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
def site_key(layer_key_, site):
    """Key of one site within a layer."""
    return mix(layer_key_ + uint64(site))


@njit(inline="always")
def uniform01(site_key_, rid):
    """Uniform draw in [0, 1) for realisation `rid` at a site key (53-bit resolution)."""
    return float64(mix(site_key_ + uint64(rid) * GAMMA) >> _S11) * _TWO_M53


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


def uniform01_np(key, layers, sites, rids):
    """numpy twin of the kernel draw: uniforms for broadcastable arrays of
    layers, sites and realisation ids under one stream key."""
    k = np.array([key], dtype=np.uint64)
    kn = _mix_np(k ^ (np.asarray(layers, dtype=np.uint64) * GAMMA))
    ki = _mix_np(kn + np.asarray(sites, dtype=np.uint64))
    x = _mix_np(ki + np.asarray(rids, dtype=np.uint64) * GAMMA)
    return (x >> _S11).astype(np.float64) * _TWO_M53


@njit(cache=True)
def uniform_block(key, layer, n_sites, rid0, n_rids):
    """Uniforms of shape (n_sites, n_rids) for one layer, drawn by the kernel path
    (used by tests to compare kernel and numpy twin)."""
    out = np.empty((n_sites, n_rids))
    kn = layer_key(key, layer)
    for i in range(n_sites):
        ki = site_key(kn, i)
        for b in range(n_rids):
            out[i, b] = uniform01(ki, rid0 + b)
    return out
