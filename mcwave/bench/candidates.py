"""Counter-based generators measured against each other (bench section 2): each fills a
layer's (sites, realisations) array with lo + w u, a pure function of (key, layer, site,
realisation), looping over realisations innermost as the kernels do. mcwave uses `pair`
(mcwave/rng.py); the others are what it was chosen against:

    splitmix64        one splitmix64 hash per draw, 53 bits (mcwave's generator before)
    pair              one splitmix64 hash per (site pair, realisation), its halves 2 x 32 bits
    rid pair          one splitmix64 hash per (site, realisation pair), 2 x 32 bits interleaved
    philox4x32-10     Random123's Philox4x32, 10 rounds (and 7): 4 x 32 bits for 4 sites
    threefry2x64-20   Random123's Threefry2x64, 20 rounds (and 13): 2 x 64 = 4 x 32 bits
    squares32         Widynski's counter-based squares32: 4 64-bit squarings per 32 bits
    lowbias32         a 32-bit hash (lowbias32) on 32-bit lanes, keyed by 32 bits of the
                      site key: the cheapest 32-bit design (unfit: 2^32 keys collide, and
                      2^32 realisations exhaust its counter)

Philox and Threefry are checked against Random123's known-answer vectors
(tests/test_bench.py), so their speeds are those of the real designs.
"""
import numpy as np
from numba import float64, njit, uint32, uint64

from .. import rng

_G = rng.GAMMA
_M32 = np.uint64(0xFFFFFFFF)
_S32 = np.uint64(32)
_T32 = 1.0 / 4294967296.0
_T53 = 1.0 / 9007199254740992.0
mix = rng.mix


@njit(cache=True)
def splitmix64(out, key, layer, rid0, lo, w):
    kn = rng.layer_key(key, layer)
    for i in range(out.shape[0]):
        ki = mix(kn + uint64(i))
        o = out[i]
        z = ki + uint64(rid0) * _G
        for b in range(out.shape[1]):
            o[b] = lo + w * (float64(mix(z) >> np.uint64(11)) * _T53)
            z += _G


@njit(cache=True)
def pair(out, key, layer, rid0, lo, w):
    a, b = rng.affine(lo, w)
    rng.fill(out, key, layer, 0, rid0, a, b)


@njit(cache=True)
def rid_pair(out, key, layer, rid0, lo, w):
    """(rid0 even, as the bench calls it)"""
    a, bb = rng.affine(lo, w)
    kn = rng.layer_key(key, layer)
    for i in range(out.shape[0]):
        o = out[i]
        z = mix(kn + uint64(i)) + uint64(rid0 >> 1) * _G
        for j in range(out.shape[1] // 2):
            h = mix(z)
            o[2 * j] = a + bb * float64(h >> _S32)
            o[2 * j + 1] = a + bb * float64(h & _M32)
            z += _G


_PM0, _PM1 = np.uint64(0xD2511F53), np.uint64(0xCD9E8D57)
_PW0, _PW1 = np.uint64(0x9E3779B9), np.uint64(0xBB67AE85)


def _philox(rounds):
    @njit(inline="always")
    def bijection(c0, c1, c2, c3, k0, k1):
        for _ in range(rounds):
            p0 = _PM0 * c0
            p1 = _PM1 * c2
            c0, c1, c2, c3 = (p1 >> _S32) ^ c1 ^ k0, p1 & _M32, (p0 >> _S32) ^ c3 ^ k1, p0 & _M32
            k0 = (k0 + _PW0) & _M32
            k1 = (k1 + _PW1) & _M32
        return c0, c1, c2, c3
    return bijection


philox10, philox7 = _philox(10), _philox(7)


def _philox_fill(bijection):
    @njit(cache=True)
    def fill(out, key, layer, rid0, lo, w):
        """Counter (rid lo, rid hi, site quad, layer), key = the stream key's halves."""
        a, bb = rng.affine(lo, w)
        k0, k1 = key & _M32, key >> _S32
        for m in range(out.shape[0] // 4):
            o0, o1, o2, o3 = out[4 * m], out[4 * m + 1], out[4 * m + 2], out[4 * m + 3]
            for b in range(out.shape[1]):
                r = uint64(rid0 + b)
                x0, x1, x2, x3 = bijection(r & _M32, r >> _S32, uint64(m), uint64(layer), k0, k1)
                o0[b] = a + bb * float64(x0)
                o1[b] = a + bb * float64(x1)
                o2[b] = a + bb * float64(x2)
                o3[b] = a + bb * float64(x3)
    return fill


philox10_fill, philox7_fill = _philox_fill(philox10), _philox_fill(philox7)

_ROT = (16, 42, 12, 31, 16, 32, 24, 21)
_PARITY = 0x1BD11BDAA9FC1A22


def _threefry_source(rounds):
    """Threefry2x64 with `rounds` rounds, unrolled (numba vectorises straight-line code)."""
    lines = ["def bijection(c0, c1, k0, k1):", f"    k2 = k0 ^ k1 ^ uint64({_PARITY})",
             "    x0 = c0 + k0", "    x1 = c1 + k1"]
    ks = ("k0", "k1", "k2")
    for r in range(rounds):
        rot = _ROT[r % 8]
        lines += ["    x0 = x0 + x1", f"    x1 = (x1 << uint64({rot})) | (x1 >> uint64({64 - rot}))",
                  "    x1 = x1 ^ x0"]
        if r % 4 == 3:
            s = (r + 1) // 4
            lines += [f"    x0 = x0 + {ks[s % 3]}", f"    x1 = x1 + {ks[(s + 1) % 3]} + uint64({s})"]
    lines.append("    return x0, x1")
    return "\n".join(lines)


def _threefry(rounds):
    scope = {"uint64": uint64}
    exec(_threefry_source(rounds), scope)   # noqa: S102 (generated straight-line code, no input)
    return njit(inline="always")(scope["bijection"])


threefry20, threefry13 = _threefry(20), _threefry(13)


def _threefry_fill(bijection):
    @njit(cache=True)
    def fill(out, key, layer, rid0, lo, w):
        """Counter (rid, layer << 32 | site quad), key (stream key, its mix)."""
        a, bb = rng.affine(lo, w)
        k1 = mix(key)
        for m in range(out.shape[0] // 4):
            o0, o1, o2, o3 = out[4 * m], out[4 * m + 1], out[4 * m + 2], out[4 * m + 3]
            c1 = (uint64(layer) << _S32) | uint64(m)
            for b in range(out.shape[1]):
                x0, x1 = bijection(uint64(rid0 + b), c1, key, k1)
                o0[b] = a + bb * float64(x0 >> _S32)
                o1[b] = a + bb * float64(x0 & _M32)
                o2[b] = a + bb * float64(x1 >> _S32)
                o3[b] = a + bb * float64(x1 & _M32)
    return fill


threefry20_fill, threefry13_fill = _threefry_fill(threefry20), _threefry_fill(threefry13)


@njit(inline="always")
def _squares32(ctr, key):
    x = ctr * key
    y = x
    z = y + key
    x = x * x + y
    x = (x >> _S32) | (x << _S32)
    x = x * x + z
    x = (x >> _S32) | (x << _S32)
    x = x * x + y
    x = (x >> _S32) | (x << _S32)
    return (x * x + z) >> _S32


@njit(cache=True)
def squares32(out, key, layer, rid0, lo, w):
    a, bb = rng.affine(lo, w)
    kn = rng.layer_key(key, layer)
    for i in range(out.shape[0]):
        ki = mix(kn + uint64(i)) | uint64(1)
        o = out[i]
        for b in range(out.shape[1]):
            o[b] = a + bb * float64(_squares32(uint64(rid0 + b), ki))


def _u32_op(build, nargs):
    """A numba intrinsic on uint32 in 32-bit arithmetic (numba widens uint32 * uint32 to 64 bits,
    so 32-bit lanes need the LLVM instruction itself: vpmulld on 16 lanes at 512 bits)."""
    from numba import types
    from numba.core.extending import intrinsic

    def codegen(context, builder, sig, llargs):
        return build(builder, *llargs)

    if nargs == 1:
        @intrinsic
        def op(typingctx, x):
            return types.uint32(types.uint32), codegen
    else:
        @intrinsic
        def op(typingctx, x, y):
            return types.uint32(types.uint32, types.uint32), codegen
    return op


def _xorshr(n):
    from llvmlite import ir

    return _u32_op(lambda builder, x: builder.xor(x, builder.lshr(x, ir.Constant(ir.IntType(32), n))), 1)


_mul32 = _u32_op(lambda builder, x, y: builder.mul(x, y), 2)
_add32 = _u32_op(lambda builder, x, y: builder.add(x, y), 2)
_xs16, _xs15 = _xorshr(16), _xorshr(15)
_L1, _L2, _G32 = np.uint32(0x7FEB352D), np.uint32(0x846CA68B), np.uint32(0x9E3779B9)


@njit(inline="always")
def _lowbias32(x):
    x = _mul32(_xs16(x), _L1)
    x = _mul32(_xs15(x), _L2)
    return _xs16(x)


@njit(cache=True)
def lowbias32(out, key, layer, rid0, lo, w):
    """lowbias32 of a Weyl sequence on 32-bit lanes, keyed by 32 bits of the site key."""
    a, bb = rng.affine(lo, w)
    kn = rng.layer_key(key, layer)
    for i in range(out.shape[0]):
        ki = uint32(mix(kn + uint64(i)) & _M32)
        o = out[i]
        z = _add32(ki, _mul32(uint32(rid0 & 0xFFFFFFFF), _G32))
        for b in range(out.shape[1]):
            o[b] = a + bb * float64(_lowbias32(z))
            z = _add32(z, _G32)


# name: (fill, bits per uniform, uniforms per hash, what it is)
CANDIDATES = {
    "splitmix64": (splitmix64, 53, 1, "splitmix64 finaliser per draw (mcwave before)"),
    "pair": (pair, 32, 2, "splitmix64 per site pair, 2 x 32 bits (mcwave now)"),
    "rid pair": (rid_pair, 32, 2, "splitmix64 per realisation pair, 2 x 32 bits"),
    "philox4x32-10": (philox10_fill, 32, 4, "Random123 Philox4x32, 10 rounds"),
    "philox4x32-7": (philox7_fill, 32, 4, "Philox4x32, 7 rounds"),
    "threefry2x64-20": (threefry20_fill, 32, 4, "Random123 Threefry2x64, 20 rounds"),
    "threefry2x64-13": (threefry13_fill, 32, 4, "Threefry2x64, 13 rounds"),
    "squares32": (squares32, 32, 1, "Widynski's squares32 (4 64-bit squarings)"),
    "lowbias32": (lowbias32, 32, 1, "32-bit hash on 32-bit lanes (unfit: 32-bit keys)"),
}


@njit(cache=True)
def philox_kat(c0, c1, c2, c3, k0, k1):
    """Philox4x32-10 of one counter (Random123's known-answer test)."""
    return philox10(uint64(c0), uint64(c1), uint64(c2), uint64(c3), uint64(k0), uint64(k1))


@njit(cache=True)
def threefry_kat(c0, c1, k0, k1):
    """Threefry2x64-20 of one counter (Random123's known-answer test)."""
    return threefry20(uint64(c0), uint64(c1), uint64(k0), uint64(k1))
