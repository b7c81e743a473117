"""Negative forces: the baseline without disorder against an independent count on the pure
lattice, the trailing-leg formula, and the excess (the counting kernels against their numpy
twins: test_twins.py)."""
import math

import numpy as np
import pytest
from conftest import run_in_process, scene_text

from mcwave import reference
from mcwave.models.base import NEGATIVE_RTOL
from mcwave.models.threeleg import Medium
from mcwave.scene import parse_scene


def pure_lattice(p, n, L):
    """Ft and the vertical components fR, fL of the right and left legs of the pure lattice
    under a unit point load (the numpy twins)."""
    F, X = np.zeros((1, L, 1)), np.zeros((1, L, 1))
    F[0, L // 2] = 1.0
    reference.threeleg.advance((F, X, np.empty((L, 1)), None), np.zeros(1), Medium(0, p, p), 0, 0, n)
    Ft, fR, fL = F[0, :, 0], np.empty(L), np.empty(L)
    reference.threeleg.legs_row(Ft, X[0, :, 0], p, fR, fL)
    return Ft, fR, fL


def test_trailing_leg_of_a_pure_ray_is_tensile():
    """On a ray of the pure lattice X = Fx/tan psi = c0 Ft with c0 = sqrt(1 - p) (cells per
    layer), so the trailing leg carries f_L = [(1-p) - sqrt(1-p)] Ft / 2 < 0 and the leading
    one [(1-p) + sqrt(1-p)] Ft / 2. At the ray's maximum site the ratio approaches these
    like 1/n (the site sits within half a cell of the peak of a packet of width ~sqrt(n))."""
    p = 0.4
    trailing = ((1 - p) - math.sqrt(1 - p)) / 2
    leading = ((1 - p) + math.sqrt(1 - p)) / 2
    for n in (100, 400, 1600):
        L = 2 * n + 64
        Ft, fR, fL = pure_lattice(p, n, L)
        j = L // 2 + 1 + int(np.argmax(Ft[L // 2 + 1:]))
        assert abs(fL[j] / Ft[j] - trailing) < 0.25 / n
        assert abs(fR[j] / Ft[j] - leading) < 0.25 / n
        k = L - j                                   # the mirror site on the left ray
        assert abs(fR[k] / Ft[k] - trailing) < 0.25 / n


def test_baseline_is_the_pure_lattice_counted_independently(tmp_path):
    """The baseline of a disordered three-leg scene is the pure lattice at <p>: its stored
    fractions (any tension, below -1% and -10% of the mean) equal a numpy count on the
    reference response, and the excess is the disordered fraction minus it."""
    p_lo, p_hi, tan_psi, L, n = 0.2, 0.6, 0.7, 256, 100
    s = parse_scene(scene_text(f'kind = "threeleg"\ntan_psi = {tan_psi}\n'
                               f'p = {{dist = "uniform", lo = {p_lo}, hi = {p_hi}}}',
                               lattice=f"width = {L}\ndepth = {n}", load="point = 1.0",
                               observables=f"depths = [{n}]\nnegative = true",
                               ensemble="realisations = 512\nblock = 32\nseed = 2", output=str(tmp_path / "n.h5")))
    _, _, sections = run_in_process(s)
    q = {x.name: x for x in sections}["negative"].quantities
    p = 0.5 * (p_lo + p_hi)
    Ft, fR, fL = pure_lattice(p, n, L)
    h = int(math.floor(math.sqrt(1 - p) * n + 1e-9))
    cone = slice(L // 2 - h, L // 2 + h + 1)
    mean_stress = 1.0 / (2 * h + 1)
    any_cut = NEGATIVE_RTOL * np.abs(Ft[cone]).mean()
    for suffix, cut in (("", any_cut), ("_1pc", 0.01 * mean_stress), ("_10pc", 0.1 * mean_stress)):
        stress = (Ft[cone] < -cut).mean()
        leg_cut = cut if suffix == "" else cut * (1 - p) / 2
        legs = ((fR[cone] < -leg_cut).sum() + (fL[cone] < -leg_cut).sum()) / (2 * (2 * h + 1))
        assert q[f"point_stress{suffix}_clean"].data[-1] == pytest.approx(stress, abs=1e-12), suffix
        assert q[f"point_tensile_legs{suffix}_clean"].data[-1] == pytest.approx(legs, abs=1e-12), suffix
        for name in ("stress", "tensile_legs"):
            d = f"point_{name}{suffix}"
            assert q[d + "_excess"].data[-1] == pytest.approx(q[d].data[-1] - q[d + "_clean"].data[-1])
    # most of the pure lattice's tension is its trailing legs: about half the legs
    assert 0.45 < q["point_tensile_legs_clean"].data[-1] < 0.5
    assert q["point_tensile_legs_1pc"].data[-1] <= q["point_tensile_legs"].data[-1]


def test_baseline_with_a_random_overload_is_paired(tmp_path):
    """With a random overload the baseline is an ensemble of the run's first ids (the same
    overloads), with its own standard error: on the pure lattice a leg turns tensile where
    one ray carries ~6 times the other's force (f_L < 0 for F_r (c0 - (1-p)) > F_l (c0 + 1 - p)),
    which a shallow layer under an exponential overload sometimes has."""
    s = parse_scene(scene_text('kind = "threeleg"\np = {dist = "uniform", lo = 0.0, hi = 1.0}',
                               lattice="width = 128\ndepth = 10",
                               load='overload = {dist = "exponential", mean = 1.0}',
                               observables="depths = [10]\nnegative = true",
                               ensemble="realisations = 96\nblock = 32\nseed = 2", output=str(tmp_path / "o.h5")))
    plan, _, sections = run_in_process(s)
    q = {x.name: x for x in sections}["negative"].quantities
    assert q["body_tensile_legs_clean"].n_samples == 96
    assert q["body_tensile_legs_clean"].stderr[-1] > 0 and q["body_tensile_legs_clean"].data[-1] > 0
