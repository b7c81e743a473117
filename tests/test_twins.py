"""Every numba kernel against its numpy twin in mcwave/reference, which has the kernel's call
signature: kernel(*args) and twin(*args) run on copies of the same seeded random arguments,
and the arrays they write in place and what they return must agree.

rtol 0 in the table means bit for bit: the twin does the kernel's floating-point operations
in the kernel's order (sums over sites in site order), only on whole arrays. Scratch
arguments start as NaN, so neither side may read one before writing it.
"""
from dataclasses import dataclass

import numpy as np
import pytest

from mcwave import plan, reference, rng, stats, tails
from mcwave.models import base, qmodel, threeleg, wave
from mcwave.models.base import medium_draw
from mcwave.observables import diagnostics, profile
from mcwave.schema import Dist

H, T, Q, W = reference.helpers, reference.threeleg, reference.qmodel, reference.wave

SHAPES = [(33, 1), (32, 7), (15, 64)]     # (sites L, realisations B): odd widths, a batch of 1
MEDIUM = rng.stream_key(2024, rng.STREAM_MEDIUM)
OVERLOAD = rng.stream_key(2024, rng.STREAM_OVERLOAD)
U64 = np.uint64
# the quantile-table kinds (docs/physics.md 9.5)
BIMODAL = Dist("bimodal", 0.0, 1.0, (0.0, 1.0), (0.5, 0.5))
DISCRETE = Dist("discrete", 0.1, 0.9, (0.1, 0.5, 0.9), (0.2, 0.3, 0.5))
BETA = Dist("beta", 0.0, 1.0, (2.0, 5.0))
GAUSS = Dist("gaussian", -0.5, 0.5, (0.3,))
TELEGRAPH = Dist("bimodal", -0.4, 0.4, (-0.4, 0.4), (0.5, 0.5))


def rng_none():
    """(kind, cut, val) of no table: the draw is lo + (hi - lo) u."""
    return rng.QUANTILE_NONE, rng.NO_TABLE, rng.NO_TABLE


@dataclass(frozen=True)
class Pair:
    kernel: object
    twin: object
    make: object            # (rs, L, B) -> the argument tuple
    outputs: tuple = ()     # the arguments written in place (compared too): i, or (i, j) for args[i][j]
    rtol: float = 0.0       # 0: bit for bit
    why: str = "same operations in the same order"
    scalar: bool = False    # a scalar kernel: called per element of the sample, the twin on the arrays


def nan(*shape):
    return np.full(shape, np.nan)


def ell_for(L):
    """Noise cells must tile the strip: the widest of 4, 3, 2, 1 sites that divides L."""
    return next(e for e in (4, 3, 2, 1) if L % e == 0)


def u64(rs, n):
    return rs.integers(0, 2**64, size=n, dtype=U64)


def stress(rs, *shape):
    """O(1) values of both signs (so that tension, underflow and overflow all occur)."""
    return rs.normal(0.3, 1.0, shape)


def region(L):
    return 2, L - 3


def threeleg_args(rs, L, B, p, n_from, n_to, K=2, rule=0, mu=0.0):
    """p: the Medium's p fields ((p_lo, p_hi) or medium_draw's); rule an index of
    threeleg.REARRANGE, mu the middle leg's lean."""
    state = (rs.random((K, L, B)), rs.normal(0.0, 0.3, (K, L, B)), nan(max(L, 5), B),
             nan(8 if rule or mu else 5, B))
    m = threeleg.Medium(MEDIUM, *p, rearrange=rule, mu=mu)
    return state, np.array([0.7, 0.0])[:K], m, int(rs.integers(1000)), n_from, n_to


def qmodel_args(rs, L, B, q, n_from, n_to, K=2):
    state = (rs.exponential(size=(K, L, B)), nan(max(L, 5), B), nan(5, B))
    return state, np.array([0.6, 0.0])[:K], qmodel.Medium(MEDIUM, *q), int(rs.integers(1000)), n_from, n_to


TREE = rng.stream_key(2024, rng.STREAM_TREE)


def mean_field_args(rs, L, B, q, n_from, n_to, K=2):
    """The mean-field kernel's arguments: the lattice's state plus Wn, P, U (scratch, NaN)."""
    state, g, m, rid0, a, b = qmodel_args(rs, L, B, q, n_from, n_to, K)
    return (*state[:3], nan(L, B), nan(2 * L, B), nan(2, B)), g, qmodel.MeanFieldMedium(m, TREE), rid0, a, b


def wave_args(rs, L, B, eps, tau, n_from, n_to, r=0.6, ell=None, channels=2):
    ell = ell_for(L) if ell is None or L % ell else ell
    K = channels
    S = np.zeros((K, L, B)) if n_from == 0 else rs.normal(0.0, 0.1, (K, L, B))
    state = (rs.random((K, L, B)), S, nan(L // ell, B), nan(3, B), nan(2, B))
    if isinstance(eps, Dist):                  # a tabled noise: the table holds 1 + v
        kind, cut, val = medium_draw(eps)[2:]
        medium = wave.Medium(MEDIUM, r * r, eps.b, ell, tau, kind, cut, 1.0 + val)
    else:
        medium = wave.Medium(MEDIUM, r * r, eps, ell, tau)
    return state, np.array([0.3, 0.0])[:K], medium, int(rs.integers(1000)), n_from, n_to


def welford_args(rs, L, B, n0):
    prior = rs.normal(3.0, 2.0, (L, n0))
    mean = prior.mean(axis=1) if n0 else np.zeros(L)
    m2 = ((prior - mean[:, None]) ** 2).sum(axis=1) if n0 else np.zeros(L)
    return mean, m2, n0, rs.normal(3.0, 2.0, (L, B))


def state(*j):
    """Outputs: arrays j of the state tuple, the first argument of a model's advance."""
    return tuple((0, i) for i in j)




def bin_args(rs, L, B):
    field = stress(rs, L, B)
    scale, lo, hi = 0.5, -0.25, 0.75
    field[0, 0], field[-1, -1] = lo / scale, hi / scale      # exactly on the edges
    return field, scale, lo, hi, 10


PAIRS = {
    # ---- rng.py
    "rng.mix": Pair(rng.mix, H.mix, lambda rs, L, B: (u64(rs, L * B),), scalar=True),
    "rng.layer_key": Pair(rng.layer_key, H.layer_key,
                          lambda rs, L, B: (u64(rs, L * B), rs.integers(0, 10**6, L * B)), scalar=True),
    "rng.pair_key": Pair(rng.pair_key, H.pair_key,
                         lambda rs, L, B: (u64(rs, L * B), rs.integers(0, 2**34, L * B)), scalar=True),
    "rng.hash64": Pair(rng.hash64, H.hash64,
                       lambda rs, L, B: (u64(rs, L * B), rs.integers(0, 10**10, L * B)), scalar=True),
    "rng.affine": Pair(rng.affine, H.affine,
                       lambda rs, L, B: (rs.normal(size=L * B), rs.exponential(size=L * B)), scalar=True),
    "rng.uniform01": Pair(rng.uniform01, H.uniform01,
                          lambda rs, L, B: (u64(rs, L * B), rs.integers(0, 2**34, L * B),
                                            rs.integers(0, 10**10, L * B)), scalar=True),
    "rng.draw": Pair(rng.draw, H.draw,
                     lambda rs, L, B: (u64(rs, L * B), rs.integers(0, 2**34, L * B), rs.integers(0, 10**10, L * B),
                                       rs.normal(size=L * B), rs.exponential(size=L * B)), scalar=True),
    "rng.fill, from an even site": Pair(rng.fill, H.fill,
                                        lambda rs, L, B: (nan(L, B), MEDIUM, 12, 2**32, int(rs.integers(10**6)),
                                                          *rng.affine(0.2, 0.5)), outputs=(0,)),
    "rng.fill, from an odd site": Pair(rng.fill, H.fill,
                                       lambda rs, L, B: (nan(L, B), MEDIUM, 3, 2**32 - 5, int(rs.integers(10**6)),
                                                         *rng.affine(-1.0, 3.0)), outputs=(0,)),
    "rng.uniform_block": Pair(rng.uniform_block, H.uniform_block,
                              lambda rs, L, B: (MEDIUM, int(rs.integers(10**4)), L, int(rs.integers(10**6)), B)),
    "rng.fill_dist, uniform": Pair(rng.fill_dist, H.fill_dist,
                                   lambda rs, L, B: (nan(L, B), MEDIUM, 12, 2**32 - 5, int(rs.integers(10**6)),
                                                     0.2, 0.7, *rng_none()), outputs=(0,)),
    "rng.fill_dist, discrete table, from an odd site": Pair(
        rng.fill_dist, H.fill_dist, lambda rs, L, B: (nan(L, B), MEDIUM, 3, 2**32 - 5, int(rs.integers(10**6)),
                                                      0.0, 0.0, *DISCRETE.table), outputs=(0,)),
    "rng.fill_dist, linear table": Pair(
        rng.fill_dist, H.fill_dist, lambda rs, L, B: (nan(L, B), MEDIUM, 4, 6, int(rs.integers(10**6)),
                                                      0.0, 0.0, *BETA.table), outputs=(0,)),
    # ---- models/threeleg.py
    "threeleg._draw_p": Pair(threeleg._draw_p, T.draw_p,
                             lambda rs, L, B: (nan(L, B), threeleg.Medium(MEDIUM, 0.2, 0.6), 17, 5), outputs=(0,)),
    "threeleg._draw_p, beta": Pair(threeleg._draw_p, T.draw_p,
                                   lambda rs, L, B: (nan(L, B), threeleg.Medium(MEDIUM, *medium_draw(BETA)), 17, 5),
                                   outputs=(0,)),
    "threeleg.advance, bimodal p": Pair(
        threeleg.advance, T.advance, lambda rs, L, B: threeleg_args(rs, L, B, medium_draw(BIMODAL), 0, 23),
        outputs=state(0, 1, 2)),
    "threeleg.advance, beta p, one channel, from layer 3": Pair(
        threeleg.advance, T.advance, lambda rs, L, B: threeleg_args(rs, L, B, medium_draw(BETA), 3, 19, K=1),
        outputs=state(0, 1)),
    "threeleg.tensile_levels, discrete p": Pair(
        threeleg.tensile_levels, T.tensile_levels,
        lambda rs, L, B: (stress(rs, L, B), stress(rs, L, B), threeleg.Medium(MEDIUM, *medium_draw(DISCRETE)), 7, 30,
                          *region(L), np.array([0.01, 0.3]))),
    "threeleg._legs_row": Pair(threeleg._legs_row, T.legs_row,
                               lambda rs, L, B: (rs.random(B), rs.normal(size=B), rs.random(B), nan(B), nan(B)),
                               outputs=(3, 4)),
    "threeleg.advance, random p": Pair(
        threeleg.advance, T.advance, lambda rs, L, B: threeleg_args(rs, L, B, (0.0, 1.0), 0, 23),
        outputs=state(0, 1, 2)),
    "threeleg.advance, random p, one channel": Pair(
        threeleg.advance, T.advance, lambda rs, L, B: threeleg_args(rs, L, B, (0.0, 1.0), 0, 23, K=1),
        outputs=state(0, 1)),
    "threeleg.advance, random p, one channel, widths 1 to 4": Pair(
        threeleg.advance, T.advance, lambda rs, L, B: threeleg_args(rs, 1 + L % 4, B, (0.2, 0.9), 3, 11, K=1),
        outputs=state(0, 1)),
    "threeleg.advance, fixed p, from layer 5": Pair(
        threeleg.advance, T.advance, lambda rs, L, B: threeleg_args(rs, L, B, (0.4, 0.4), 5, 19),
        outputs=state(0, 1, 2)),
    "threeleg._legs_dropped": Pair(threeleg._legs_dropped, T.dropped_legs,
                                   lambda rs, L, B: (stress(rs, L * B), stress(rs, L * B), rs.random(L * B)),
                                   scalar=True),
    "threeleg.advance, drop_tensile, random p": Pair(
        threeleg.advance, T.advance, lambda rs, L, B: threeleg_args(rs, L, B, (0.0, 1.0), 0, 23, rule=1),
        outputs=state(0, 1, 2)),
    "threeleg.advance, drop_tensile, random p, one channel, widths 1 to 4": Pair(
        threeleg.advance, T.advance, lambda rs, L, B: threeleg_args(rs, 1 + L % 4, B, (0.2, 0.9), 3, 11, K=1, rule=1),
        outputs=state(0, 1)),
    "threeleg.advance, drop_tensile, fixed p, from layer 5": Pair(
        threeleg.advance, T.advance, lambda rs, L, B: threeleg_args(rs, L, B, (0.4, 0.4), 5, 19, rule=1),
        outputs=state(0, 1, 2)),
    "threeleg.tensile_levels, drop_tensile": Pair(
        threeleg.tensile_levels, T.tensile_levels,
        lambda rs, L, B: (stress(rs, L, B), stress(rs, L, B), threeleg.Medium(MEDIUM, 0.0, 1.0, rearrange=1), 7, 30,
                          *region(L), np.array([0.01, 0.3]))),
    "threeleg._legs_leaning": Pair(threeleg._legs_leaning, T.leaning_legs,
                                   lambda rs, L, B: (stress(rs, L * B), stress(rs, L * B), rs.random(L * B),
                                                     np.full(L * B, 0.3)), scalar=True),
    "threeleg.advance, leaning, random p": Pair(
        threeleg.advance, T.advance, lambda rs, L, B: threeleg_args(rs, L, B, (0.0, 1.0), 0, 23, mu=0.3),
        outputs=state(0, 1, 2)),
    "threeleg.advance, leaning, fixed p, one channel, widths 1 to 4": Pair(
        threeleg.advance, T.advance, lambda rs, L, B: threeleg_args(rs, 1 + L % 4, B, (0.4, 0.4), 3, 11, K=1,
                                                                   mu=-0.25),
        outputs=state(0, 1)),
    "threeleg.tensile_levels, leaning": Pair(
        threeleg.tensile_levels, T.tensile_levels,
        lambda rs, L, B: (stress(rs, L, B), stress(rs, L, B), threeleg.Medium(MEDIUM, 0.0, 1.0, mu=0.3), 7, 30,
                          *region(L), np.array([0.01, 0.3]))),
    "threeleg.tensile_levels, random p": Pair(
        threeleg.tensile_levels, T.tensile_levels,
        lambda rs, L, B: (stress(rs, L, B), stress(rs, L, B), threeleg.Medium(MEDIUM, 0.0, 1.0), 7, 30, *region(L),
                          np.array([0.01, 0.3]))),
    "threeleg.tensile_levels, fixed p": Pair(
        threeleg.tensile_levels, T.tensile_levels,
        lambda rs, L, B: (stress(rs, L, B), stress(rs, L, B), threeleg.Medium(MEDIUM, 0.5, 0.5), 7, 30, 0, L,
                          np.zeros(0))),
    # ---- models/qmodel.py
    "qmodel._draw_q": Pair(qmodel._draw_q, Q.draw_q,
                           lambda rs, L, B: (nan(L, B), qmodel.Medium(MEDIUM, 0.1, 0.9), 3, 11), outputs=(0,)),
    "qmodel.advance, discrete q": Pair(qmodel.advance, Q.advance,
                                       lambda rs, L, B: qmodel_args(rs, L, B, medium_draw(DISCRETE), 0, 33),
                                       outputs=state(0, 1)),
    "qmodel.advance, beta q, one channel": Pair(
        qmodel.advance, Q.advance, lambda rs, L, B: qmodel_args(rs, L, B, medium_draw(BETA), 0, 33, K=1),
        outputs=state(0)),
    "qmodel.advance, random q": Pair(qmodel.advance, Q.advance,
                                     lambda rs, L, B: qmodel_args(rs, L, B, (0.0, 1.0), 0, 33), outputs=state(0, 1)),
    "qmodel.advance, random q, one channel": Pair(
        qmodel.advance, Q.advance, lambda rs, L, B: qmodel_args(rs, L, B, (0.0, 1.0), 0, 33, K=1), outputs=state(0)),
    "qmodel.advance, random q, one channel, widths 1 to 4": Pair(
        qmodel.advance, Q.advance, lambda rs, L, B: qmodel_args(rs, 1 + L % 4, B, (0.1, 0.8), 2, 13, K=1),
        outputs=state(0)),
    "qmodel.advance, fixed q, from layer 4": Pair(
        qmodel.advance, Q.advance, lambda rs, L, B: qmodel_args(rs, L, B, (0.5, 0.5), 4, 21), outputs=state(0, 1)),
    "qmodel._deal": Pair(qmodel._deal, Q.deal, lambda rs, L, B: (nan(2 * L, B), nan(2, B), TREE, 7,
                                                                int(rs.integers(1000))), outputs=(0,)),
    "qmodel.advance_mean_field, random q": Pair(
        qmodel.advance_mean_field, Q.advance_mean_field, lambda rs, L, B: mean_field_args(rs, L, B, (0.2, 0.8), 0, 17),
        outputs=state(0, 1, 3, 4)),
    "qmodel.advance_mean_field, random q, one channel, widths 1 to 4": Pair(
        qmodel.advance_mean_field, Q.advance_mean_field,
        lambda rs, L, B: mean_field_args(rs, 1 + L % 4, B, (0.0, 1.0), 3, 12, K=1), outputs=state(0, 3, 4)),
    "qmodel.advance_mean_field, fixed q, from layer 4": Pair(
        qmodel.advance_mean_field, Q.advance_mean_field,
        lambda rs, L, B: mean_field_args(rs, L, B, (0.5, 0.5), 4, 15), outputs=state(0, 1, 3, 4)),
    # ---- models/wave.py
    "wave.draw_noise": Pair(wave.draw_noise, W.draw_noise,
                            lambda rs, L, B: (nan(L, B), MEDIUM, 9, 40, 0.3, 2**32 - 5), outputs=(0,)),
    "wave.advance, white noise": Pair(wave.advance, W.advance,
                                      lambda rs, L, B: wave_args(rs, L, B, 0.4, 1, 0, 29, ell=1),
                                      outputs=state(0, 1, 2)),
    "wave.advance, white noise, one channel": Pair(
        wave.advance, W.advance, lambda rs, L, B: wave_args(rs, L, B, 0.4, 1, 0, 29, ell=1, channels=1),
        outputs=state(0, 1)),
    "wave.advance, white noise on cells, from layer 4": Pair(
        wave.advance, W.advance, lambda rs, L, B: wave_args(rs, L, B, 0.2, 1, 4, 17, ell=3), outputs=state(0, 1, 2)),
    "wave.advance, white noise, one channel, width 2": Pair(
        wave.advance, W.advance, lambda rs, L, B: wave_args(rs, 2, B, 0.4, 1, 0, 9, channels=1), outputs=state(0, 1)),
    "wave.advance, noise held 3 layers": Pair(
        wave.advance, W.advance, lambda rs, L, B: wave_args(rs, L, B, 0.3, 3, 0, 29), outputs=state(0, 1, 2)),
    "wave.advance, frozen noise, from layer 7": Pair(
        wave.advance, W.advance, lambda rs, L, B: wave_args(rs, L, B, 0.5, 0, 7, 30), outputs=state(0, 1, 2)),
    "wave.advance, gaussian white noise, one channel": Pair(
        wave.advance, W.advance, lambda rs, L, B: wave_args(rs, L, B, GAUSS, 1, 0, 29, ell=1, channels=1),
        outputs=state(0, 1, 2)),
    "wave.advance, telegraph noise held 3 layers": Pair(
        wave.advance, W.advance, lambda rs, L, B: wave_args(rs, L, B, TELEGRAPH, 3, 0, 29), outputs=state(0, 1, 2)),
    "wave.advance, frozen gaussian noise, from layer 7": Pair(
        wave.advance, W.advance, lambda rs, L, B: wave_args(rs, L, B, GAUSS, 0, 7, 30), outputs=state(0, 1, 2)),
    "wave.advance, no noise, from layer 2": Pair(
        wave.advance, W.advance, lambda rs, L, B: wave_args(rs, L, B, 0.0, 1, 2, 31, r=1.0), outputs=state(0, 1)),
    # ---- models/base.py, observables
    "base.tension_floor": Pair(base.tension_floor, H.tension_floor,
                               lambda rs, L, B: (stress(rs, L, B), *region(L))),
    "base.negative_levels": Pair(base.negative_levels, H.negative_levels,
                                 lambda rs, L, B: (stress(rs, L, B), *region(L), np.array([0.05, 0.5]))),
    "base.weighted_site_sums": Pair(base.weighted_site_sums, H.weighted_site_sums,
                                    lambda rs, L, B: (stress(rs, L, B), np.arange(L) - L // 2 + 0.5)),
    "diagnostics.site_sums": Pair(diagnostics.site_sums, H.site_sums, lambda rs, L, B: (stress(rs, 3, L, B),)),
    "profile.negative_cells": Pair(profile.negative_cells, H.negative_cells,
                                   lambda rs, L, B: (stress(rs, L, B), *region(L))),
    # ---- tails.py, plan.py, stats.py
    "tails.bin_counts": Pair(tails.bin_counts, H.bin_counts, bin_args),
    "tails.mean_square": Pair(tails.mean_square, H.mean_square, lambda rs, L, B: (stress(rs, L, B), 0.7)),
    "plan.overload_rows, fixed": Pair(plan.overload_rows, H.overload_rows,
                                      lambda rs, L, B: (OVERLOAD, 3, L, B, 0, 1.5, 0.0, 0.25)),
    "plan.overload_rows, uniform": Pair(plan.overload_rows, H.overload_rows,
                                        lambda rs, L, B: (OVERLOAD, 3, L, B, 1, 0.5, 2.0, 1.25)),
    # unshifted: a shift near the draw would turn the last-bit difference into a large relative one
    "plan.overload_rows, exponential": Pair(plan.overload_rows, H.overload_rows,
                                            lambda rs, L, B: (OVERLOAD, 3, L, B, 2, 1.5, 0.0, 0.0), rtol=1e-14,
                                            why="np.log1p (numpy's own loop) and numba's (libm) differ in the "
                                                "last bit for ~7% of arguments"),
    "stats._welford, empty": Pair(stats._welford, H.welford, lambda rs, L, B: welford_args(rs, L, B, 0),
                                  outputs=(0, 1), rtol=1e-13,
                                  why="Chan's batch update against Welford's recurrence: other operations"),
    "stats._welford, after 37": Pair(stats._welford, H.welford, lambda rs, L, B: welford_args(rs, L, B, 37),
                                     outputs=(0, 1), rtol=1e-13,
                                     why="Chan's batch update against Welford's recurrence: other operations"),
}


def copies(args):
    """Fresh copies of the arrays among args (and in a state tuple), the rest as they are."""
    def copy(a):
        if isinstance(a, np.ndarray):
            return a.copy()
        return tuple(copy(x) for x in a) if type(a) is tuple else a
    return tuple(copy(a) for a in args)


def results(args, ret, outputs):
    ret = ret if isinstance(ret, tuple) else () if ret is None else (ret,)
    pick = lambda o: args[o] if isinstance(o, int) else args[o[0]][o[1]]
    return [np.asarray(pick(o)) for o in outputs] + [np.asarray(r) for r in ret]


def assert_agree(got, want, rtol):
    assert len(got) == len(want)
    for j, (g, w) in enumerate(zip(got, want)):
        assert g.shape == w.shape and g.dtype == w.dtype, (j, g.shape, w.shape, g.dtype, w.dtype)
        if rtol == 0.0:
            assert g.tobytes() == w.tobytes(), (j, np.flatnonzero(g != w)[:5])
        else:
            np.testing.assert_allclose(g, w, rtol=rtol, atol=0.0, err_msg=f"output {j}")


@pytest.mark.parametrize("L,B", SHAPES)
@pytest.mark.parametrize("name", list(PAIRS))
def test_kernel_equals_twin(name, L, B):
    pair = PAIRS[name]
    args = pair.make(np.random.default_rng([L, B, sorted(PAIRS).index(name)]), L, B)
    if pair.scalar:
        ret = pair.twin(*args)
        twin = np.stack(ret, axis=-1) if isinstance(ret, tuple) else np.asarray(ret)   # tuple: one column each
        kernel = np.array([pair.kernel(*x) for x in zip(*args)], dtype=twin.dtype)
        assert_agree([kernel], [twin], pair.rtol)
        return
    a_k, a_t = copies(args), copies(args)
    got = results(a_k, pair.kernel(*a_k), pair.outputs)
    want = results(a_t, pair.twin(*a_t), pair.outputs)
    assert_agree(got, want, pair.rtol)
    assert all(np.isfinite(g).all() for g in got if g.dtype.kind == "f")


NOT_TWINS = {W.three_level}     # an independent formulation, tested against the kernel in test_wave.py


def test_the_table_covers_every_kernel_with_a_twin():
    """Every public twin in mcwave/reference is some row's twin."""
    twins = {p.twin for p in PAIRS.values()} | NOT_TWINS
    for mod in (H, T, Q, W):
        for fname in dir(mod):
            f = getattr(mod, fname)
            if callable(f) and not fname.startswith("_") and getattr(f, "__module__", None) == mod.__name__:
                assert f in twins, f"{mod.__name__}.{fname} has no row in PAIRS"
