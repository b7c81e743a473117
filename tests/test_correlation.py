"""The full correlation C_total(D) of the weights (the body channel: gravity plus the whole
overload, connected about the exact mean stress) next to C(D) of the fluct channel, and the
side peak's width (docs/physics.md sections 6.7 and 9.8).

Oracles: the q-model's exact two-point recursion with gravity and a mean load (9.3); the
pure three-leg lattice, where C = s2 (G * G) exactly and gravity, being deterministic there,
leaves the connected C_total equal to C to round-off; the side peak's width^2 against the
sum of the two rays' variances of the response measured in the same run."""
import math

import numpy as np
import pytest
from conftest import run_in_process, scene_text

from mcwave import peaks
from mcwave import theory as T
from mcwave.observables.correlation import circular_autocorrelation
from mcwave.scene import parse_scene

Z_MAX = 4.5     # the largest |z| allowed over the few hundred values a test compares (seeded runs)


def run(tmp_path, model, lattice, load, observables, ensemble):
    s = parse_scene(scene_text(model, lattice=lattice, load=load, observables=observables, ensemble=ensemble,
                               output=str(tmp_path / "c.h5")))
    plan, _, sections = run_in_process(s)
    return plan, {x.name: x for x in sections}


def autocorrelation(G):
    """sum_x G(x) G(x + D), D = -L//2 .. (the layout of the correlation's D axis)."""
    return circular_autocorrelation(G[:, None])[:, 0] * len(G)


@pytest.mark.parametrize("overload", ["", 'overload = {dist = "uniform", lo = 0.0, hi = 4.0}'],
                         ids=["gravity", "gravity+overload"])
def test_qmodel_total_correlation_is_the_exact_two_point_function(tmp_path, overload):
    """C_total(D) = W_n(D) - m_n^2 of the exact recursion (mean load m0 = 2 on top, overload
    variance 4/3, gravity 1) at every separation and depth, within Z_MAX standard errors;
    the q-model has no side peak, so every side-peak estimate is refused with a note."""
    L = 128
    plan, sec = run(tmp_path, 'kind = "qmodel"', f"width = {L}\ndepth = 40", f"gravity = 1.0\n{overload}",
                    'depths = [10, 40]\ncorrelation = {channels = ["body"]}',
                    "realisations = 2048\nblock = 64\nseed = 41")
    c = sec["correlation"]
    o = plan.scene.load.overload
    m0, s2 = (o.mean, o.variance) if o is not None else (0.0, 0.0)
    init = np.full(L, m0 * m0)
    init[0] += s2
    W = T.qmodel_two_point(40, L, 1 / 12, w_g=1.0, initial=init, mean0=m0)
    idx = (np.arange(L) - L // 2) % L
    exact = np.stack([W[n][idx] - (m0 + n) ** 2 for n in plan.depths])
    q = c.quantities
    assert "C" not in q and list(q["mean_stress"].data) == [m0 + 10, m0 + 40]
    z = (q["C_total"].data - exact) / q["C_total"].stderr
    assert np.abs(z).max() < Z_MAX, np.abs(z).max()
    assert abs(z.mean()) < 4 / math.sqrt(z.size) * 3        # no common offset (the mean is not biased)
    for name in ("total_side_position", "total_side_height", "total_side_width"):
        assert np.isnan(q[name].data).all()
    assert "no rays" in c.attrs["total_side_note"] and not q["total_side_resolved"].data.any()
    # the headline's exact expectation (what `mcwave check --coverage` tests the error bar against)
    (name, _, expected), = plan.observable("correlation").headline(c)
    assert name == "total_central_height" and expected == pytest.approx(exact[-1, L // 2], rel=1e-12)


def test_pure_threeleg_total_equals_fluct_and_s2_G_star_G(tmp_path):
    """Fixed p: gravity and the mean load stay uniform, so C_total (body, connected) equals C
    (fluct) to round-off; C = s2 sum_x G(x) G(x + D) with G the pure response, within Z_MAX
    standard errors; the side peak is resolved and its width^2 is the sum of the two rays'
    variances (up to the Gaussian fit's residual on the exact curves)."""
    L, p = 320, 0.5
    plan, sec = run(tmp_path, 'kind = "threeleg"\np = {dist = "fixed", value = 0.5}', f"width = {L}\ndepth = 60",
                    'gravity = 1.0\noverload = {dist = "uniform", lo = 0.0, hi = 2.0}',
                    'depths = [30, 60]\ncorrelation = {channels = ["fluct", "body"]}',
                    "realisations = 1024\nblock = 64\nseed = 42")
    q = sec["correlation"].quantities
    C, Ct = q["C"].data, q["C_total"].data
    np.testing.assert_allclose(Ct, C, rtol=0, atol=1e-10 * np.abs(C).max())
    s2 = plan.scene.load.overload.variance
    G = [T.threeleg_pure_response(p, n, L) for n in plan.depths]
    exact = np.stack([s2 * autocorrelation(g) for g in G])
    assert np.abs((C - exact) / q["C"].stderr).max() < Z_MAX
    assert q["side_resolved"].data.all() and q["total_side_resolved"].data.all()
    for di, g in enumerate(G):
        _, _, wr, wl = peaks.two_peaks(g, L // 2)
        n = plan.depths[di]
        lo = int(math.ceil(math.sqrt(1 - p) * n))
        _, w_exact = peaks.fit_peak(exact[di], L // 2 + lo, L)
        residual = abs(w_exact**2 - (wr**2 + wl**2))       # the fit on exact curves: non-Gaussian tops
        assert residual < 0.02 * (wr**2 + wl**2)
        w, se = q["total_side_width"].data[di], q["total_side_width"].stderr[di]
        assert abs(w**2 - (wr**2 + wl**2)) < Z_MAX * 2 * w * se + residual
        assert q["side_width"].data[di] == pytest.approx(w, rel=1e-9)


def test_random_threeleg_side_width_is_the_rays_variances(tmp_path):
    """p ~ U[0, 0.5]: the fluct side peak's width^2 equals width_right^2 + width_left^2 of
    the response to a point load in the same media, within Z_MAX combined standard errors
    (plus the Gaussian fit's residual of the pure lattice at <p>, E6)."""
    L = 384
    plan, sec = run(tmp_path, 'kind = "threeleg"\np = {dist = "uniform", lo = 0.0, hi = 0.5}',
                    f"width = {L}\ndepth = 80",
                    'point = 1.0\ngravity = 1.0\noverload = {dist = "uniform", lo = 0.0, hi = 2.0}',
                    'depths = [40, 80]\nresponse = true\ncorrelation = {channels = ["fluct", "body"]}',
                    "realisations = 2048\nblock = 64\nseed = 43")
    c, r = sec["correlation"].quantities, sec["response"].quantities
    assert c["side_resolved"].data.all()
    sum_rule(c)
    for di, n in enumerate(plan.depths):
        g = T.threeleg_pure_response(0.25, n, L)
        _, _, wr0, wl0 = peaks.two_peaks(g, L // 2)
        _, w0 = peaks.fit_peak(autocorrelation(g), L // 2 + int(math.ceil(c["side_bare"].data[di] / 2)), L)
        residual = abs(w0**2 - (wr0**2 + wl0**2))
        w, se = c["side_width"].data[di], c["side_width"].stderr[di]
        wr, wl = r["width_right"].data[di], r["width_left"].data[di]
        ser, sel = r["width_right"].stderr[di], r["width_left"].stderr[di]
        se_sum = math.hypot(2 * w * se, 2 * wr * ser, 2 * wl * sel)
        assert abs(w**2 - (wr**2 + wl**2)) < Z_MAX * se_sum + residual, (n, w**2, wr**2 + wl**2, se_sum)


def sum_rule(q):
    """sum_D C_total(D) and sum_D C(D): per realisation both are (1/L) (sum_i overload_i - L m0)^2,
    by conservation (E7), so their means agree to round-off in every model."""
    Ct, C = q["C_total"].data, q["C"].data
    np.testing.assert_allclose(Ct.sum(axis=1), C.sum(axis=1), rtol=0, atol=1e-12 * Ct.shape[1] * np.abs(Ct).max())


def test_wave_with_gravity_total_correlation_has_no_side_peak(tmp_path):
    """Frozen noise, gravity 1 and a random overload: the sum rule holds to round-off; the
    fluct side peak is resolved, but in C_total the fluctuations the noise makes of the
    growing mean load (C_total(0) > 100 C(0)) bury it: refused at every depth, with the
    reason, in the datasets and the summary."""
    plan, sec = run(tmp_path, 'kind = "wave"\ncourant = 0.5\nnoise = {amplitude = 0.3, ell = 4, tau = "frozen"}',
                    "width = 512\ndepth = 100", 'gravity = 1.0\noverload = {dist = "uniform", lo = 0.0, hi = 2.0}',
                    'depths = [50, 100]\ncorrelation = {channels = ["fluct", "body"]}',
                    "realisations = 512\nblock = 32\nseed = 44")
    c = sec["correlation"]
    q = c.quantities
    sum_rule(q)
    assert q["side_resolved"].data.all() and not q["total_side_resolved"].data.any()
    assert np.isnan(q["total_side_position"].data).all() and np.isnan(q["total_side_width"].data).all()
    assert c.attrs["total_side_note"].count("REFUSED") == 2
    assert (q["total_central_height"].data > 100 * q["central_height"].data).all()
    summary = {r.label: r for r in c.rows}
    assert summary["C_total side peak n=100"].note.startswith("REFUSED")
