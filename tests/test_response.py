"""The response's estimators: c_R from second moments (the per-realisation identities
behind it, its exact value where theory has one, its window), peaks only where resolved,
the baseline without disorder, and physical units when dz != dx and c0 != 1."""
import math

import numpy as np
import pytest
from conftest import run_in_process, scene_text

from mcwave import peaks, reference, rng, theory
from mcwave.models import base, threeleg, wave
from mcwave.scene import parse_scene
from mcwave.store import open_result


def run(tmp_path, model, lattice, load, observables, ensemble, name="r"):
    s = parse_scene(scene_text(model, lattice=lattice, load=load, observables=observables,
                               ensemble=ensemble, output=str(tmp_path / f"{name}.h5")))
    plan, result, sections = run_in_process(s)
    return s, {sec.name: sec for sec in sections}


def rows(section):
    return {r.label: r for r in section.rows}


# ---- the identities, per realisation, against the numpy references


def test_wave_moment_identity_per_realisation():
    """J[n] = sum_i (x_i + 1/2) S_i held at layer n (the kernel's) is half the first
    difference of M2 = sum_i x_i^2 s_i (s from the numpy twin, mcwave.reference.wave), and
    grows by r^2 sum_i (1 + v_i) s_i per layer: E10 summed once."""
    L, B, r, eps, ell, tau = 160, 5, 0.6, 0.5, 2, 3
    top = np.zeros((L, B))
    top[L // 2 - 3: L // 2 + 4] = np.random.default_rng(2).random((7, B))
    key = rng.stream_key(6, 0)
    x = np.arange(L) - L // 2
    P, S = top[None].copy(), np.zeros((1, L, B))
    A, U, N = np.ones((L // ell, B)), np.empty((3, B)), np.empty((2, B))
    Pt, St, At = P.copy(), S.copy(), A.copy()          # the twin's state
    medium = wave.Medium(key, r * r, eps, ell, tau)
    m = wave.WaveModel(parse_scene(scene_text(f'kind = "wave"\ncourant = {r}', lattice=f"width = {L}\ndepth = 60")))
    J_prev = None
    for n in range(1, 61):
        s = Pt[0].copy()                                 # s[n - 1]
        reference.wave.advance((Pt, St, At, U, N), np.zeros(1), medium, 0, n - 1, n)
        onev = np.repeat(At, ell, axis=0)                # 1 + v[n - 1]
        wave.advance((P, S, A, U, N), np.zeros(1), medium, 0, n - 1, n)
        J = m.horizontal_moment((P, S, A, U, N), 0)
        dM2 = (x**2) @ Pt[0] - (x**2) @ s
        np.testing.assert_allclose(2 * J, dM2, rtol=1e-10, atol=1e-10)
        if J_prev is not None:
            np.testing.assert_allclose(J - J_prev, r * r * (onev * s).sum(axis=0), rtol=1e-10, atol=1e-12)
        J_prev = J


def test_threeleg_moment_identity_per_realisation():
    """J = sum_i x_i X_i grows by sum_i (1 - p_i) Ft_i per layer, p of the emitting grains
    (numpy twin with the same p)."""
    L, B, n_max = 96, 4, 30
    key = rng.stream_key(3, 0)
    x = (np.arange(L) - L // 2).astype(float)
    Ft, X = np.zeros((1, L, B)), np.zeros((1, L, B))
    Ft[0, L // 2] = 1.0
    P, buf = np.empty((L, B)), np.empty((5, B))
    J_prev = 0.0
    for n in range(n_max):
        p = rng.draw_np(key, n, np.arange(L)[:, None], np.arange(B)[None, :], *rng.affine_np(0.1, 0.6))
        growth = ((1.0 - p) * Ft[0]).sum(axis=0)
        reference.threeleg.advance((Ft, X, P, buf), np.zeros(1), threeleg.Medium(key, 0.1, 0.7), 0, n, n + 1)
        J = base.weighted_site_sums(X[0], x)
        np.testing.assert_allclose(J - J_prev, growth, rtol=1e-12, atol=1e-12)
        J_prev = J


# ---- c_R against exact results


def test_threeleg_c_R_is_c0_exactly(tmp_path):
    """E6: <J> grows by (1 - <p>) per layer at every layer, so c_R = sqrt(1 - <p>) tan psi
    on the window from the top; within 3 standard errors (seeded)."""
    s, sec = run(tmp_path, 'kind = "threeleg"\ntan_psi = 0.7\np = {dist = "uniform", lo = 0.2, hi = 0.6}',
                 "width = 256\ndepth = 100", "point = 1.0", "depths = [25, 50, 100]\nresponse = true",
                 "realisations = 2048\nblock = 32\nseed = 9")
    q = sec["response"].quantities
    c0 = math.sqrt(0.6) * 0.7
    assert sec["response"].attrs["c_R_window"] == [0, 100]
    assert abs(q["c_R"].data[()] - c0) < 3 * q["c_R"].stderr[()]
    assert 0 < q["c_R"].stderr[()] < 1e-3 * c0
    assert np.all(np.abs(q["c_R_windows"].data - c0) < 4 * q["c_R_windows"].stderr)
    r = rows(sec["response"])
    row = next(v for k, v in r.items() if k.startswith("c_R ("))
    assert row.exact and row.reference == pytest.approx(c0)
    # the peak speed is a different estimator; its reference is the pure lattice's peaks
    assert abs(q["peak_speed"].data[()] - q["peak_speed_clean"].data[()]) < 4 * q["peak_speed"].stderr[()]


def test_white_noise_c_R_is_c0_exactly(tmp_path):
    """E9: under noise redrawn every layer <sum_i v s> = 0, so c_R = c0 on every window."""
    s, sec = run(tmp_path, 'kind = "wave"\ncourant = 0.5\nnoise = {amplitude = 0.3, ell = 1, tau = 1}',
                 "width = 512\ndepth = 150", "point = 1.0\npoint_width = 6.0",
                 "depths = [50, 150]\nresponse = true", "realisations = 1024\nblock = 16\nseed = 4")
    q = sec["response"].quantities
    assert sec["response"].attrs["c_R_window"] == [0, 150]
    assert abs(q["c_R"].data[()] - 1.0) < 3 * q["c_R"].stderr[()]


def frozen_scene(depths, realisations=4096):
    return ('kind = "wave"\ncourant = 0.5\nnoise = {amplitude = 0.3, ell = 8, tau = "frozen"}',
            "width = 1024\ndepth = 400", "point = 1.0\npoint_width = 16.0",
            f"depths = {depths}\nresponse = true", f"realisations = {realisations}\nblock = 64\nseed = 12")


def test_frozen_noise_c_R_is_the_homogenised_speed(tmp_path):
    """The scene of issue 11 (frozen eps = 0.3, ell = 8, a load of 16 sites, depths
    25..400): the shallow depth lies inside the transient (4 ell/c0 = 64 layers), so the
    window is (100, 400], and c_R agrees with homogenisation within 3 standard errors; the
    peaks at depth 25 (separation 25 sites, width 16) are unresolved and left out."""
    s, sec = run(tmp_path, *frozen_scene([25, 100, 200, 400]))
    resp = sec["response"]
    q = resp.quantities
    assert resp.attrs["c_R_window"] == [100, 400]
    c, se = q["c_R"].data[()], q["c_R"].stderr[()]
    hom = theory.cR_homogenised(0.3)
    assert abs(c - hom) < 3 * se and se < 5e-4
    # second order misses the exact homogenised value by 3.8e-4 > se/2: shown as out of range
    second = next(r for r in resp.rows if r.label.startswith("c_R theory: second order"))
    assert math.isnan(second.value) and "out of range" in second.note
    assert abs(hom - theory.cR_frozen(theory.vbar2_uniform(0.3))) > 0.5 * se
    assert list(q["resolved"].data) == [False, True, True, True]
    assert math.isnan(q["peak_right"].data[0]) and np.isfinite(q["peak_right"].data[1:]).all()
    assert resp.attrs["peak_speed_depths"] == [100, 200, 400]
    assert resp.attrs["peak_speed_note"] == "left out: n=25 unresolved"
    theory_rows = [r for r in resp.rows if r.label.startswith("c_R theory: homogenised")]
    assert len(theory_rows) == 1 and theory_rows[0].value == pytest.approx(hom)


def test_unresolved_depths_refuse_with_a_note(tmp_path):
    """Only depths inside the transient and with merged peaks: c_R and the peak speed are
    NaN, and the notes say which depths to record."""
    s, sec = run(tmp_path, *frozen_scene([10, 25], realisations=256))
    resp = sec["response"]
    q = resp.quantities
    assert math.isnan(q["c_R"].data[()]) and math.isnan(q["peak_speed"].data[()])
    notes = " ".join(r.note for r in resp.rows)
    assert "record a depth >= 64" in notes
    assert "REFUSED" in notes and "record at least two depths >=" in resp.attrs["peak_speed_note"]
    assert "left out: n=10 unresolved, n=25 unresolved" in resp.attrs["peak_speed_note"]
    need = int(resp.attrs["peak_speed_note"].split(">= ")[1].split()[0])
    # the hint is the depth where 2 c0 n reaches 6 widths: a 16-site load, little broadening
    assert 6 * 16 / (2 * 0.5) < need < 1.3 * 6 * 16 / (2 * 0.5)


# ---- units


def test_units_when_dz_differs_from_dx_and_c0_is_not_one(tmp_path):
    """c0 = 2, dx = 0.5, Courant 1 (dz = 0.25): the exact rays of E8 sit at x = +-c0 z in
    physical units, and c_R = c0 to round-off; at Courant 0.5 (dz = 0.125) the second-moment
    c_R without noise is still c0 exactly (E10)."""
    for courant in (1.0, 0.5):
        s, sec = run(tmp_path, f'kind = "wave"\nc0 = 2.0\ndx = 0.5\ncourant = {courant}',
                     "width = 512\ndepth = 100", "point = 1.0" + ("" if courant == 1 else "\npoint_width = 4.0"),
                     "depths = [40, 100]\nresponse = true", "realisations = 2\nblock = 1", name=f"u{courant}")
        q = sec["response"].quantities
        dz = courant * 0.5 / 2.0
        np.testing.assert_allclose(q["z"].data, np.array([40, 100]) * dz)
        assert q["c_R"].data[()] == pytest.approx(2.0, rel=1e-12)
        assert q["c0"].data[()] == 2.0
        if courant == 1.0:
            np.testing.assert_allclose(q["peak_right"].data, 2.0 * q["z"].data, rtol=1e-12)
            np.testing.assert_allclose(q["peak_left"].data, -2.0 * q["z"].data, rtol=1e-12)
        with open_result(s.output) as f:
            for name in ("x", "z", "peak_right"):     # in the scene's unit of length, that of model.dx
                assert f[f"response/{name}"].attrs["units"] == "1", name
                assert f[f"response/{name}"].attrs["scene_units"] == "length", name
            assert f["response/c_R"].attrs["units"] == "1" and "scene_units" not in f["response/c_R"].attrs
            assert f.attrs["model_dx"] == 0.5 and f.attrs["model_dz"] == dz and f.attrs["model_c0"] == 2.0
            assert f.attrs["model_courant"] == courant and f.attrs["model_noise_amplitude"] == 0.0
            np.testing.assert_allclose(np.diff(f["response/x"][()]), 0.5)


def test_threeleg_positions_in_units_of_tan_psi(tmp_path):
    s, sec = run(tmp_path, 'kind = "threeleg"\ntan_psi = 0.5\np = {dist = "fixed", value = 0.0}',
                 "width = 256\ndepth = 60", "point = 1.0", "depths = [30, 60]\nresponse = true",
                 "realisations = 1\nblock = 1")
    q = sec["response"].quantities
    # p = 0: exact rays one site per layer, x = i tan(psi), z = n
    np.testing.assert_allclose(q["peak_right"].data, 0.5 * np.array([30, 60]), atol=1e-12)
    assert q["c_R"].data[()] == pytest.approx(0.5, rel=1e-12)
    with open_result(s.output) as f:
        assert f.attrs["model_tan_psi"] == 0.5 and f.attrs["model_p_dist"] == "fixed"
        assert f.attrs["model_dx"] == 0.5 and f.attrs["model_dz"] == 1.0


# ---- the peak estimator


def test_fit_peak_exact_for_a_gaussian_and_continuous():
    x = np.arange(200, dtype=float)
    g = np.exp(-0.5 * ((x - 120.3) / 6.5) ** 2)
    mu, w = peaks.fit_peak(g, 60, 200)
    assert mu == pytest.approx(120.3, abs=1e-9) and w == pytest.approx(6.5, rel=1e-9)
    # a site crossing the half-maximum edge enters with zero weight: no jump
    edge = 120 + int(np.ceil(6.5 * math.sqrt(2 * math.log(2))))
    h = g + 0.002 * np.sin(x)                      # a wiggle, not a Gaussian any more
    below, above = h.copy(), h.copy()
    half = 0.5 * h[60:200].max()
    below[edge], above[edge] = half * (1 - 1e-9), half * (1 + 1e-9)
    mb, wb = peaks.fit_peak(below, 60, 200)
    ma, wa = peaks.fit_peak(above, 60, 200)
    assert abs(mb - ma) < 1e-6 and abs(wb - wa) < 1e-6


# ---- refusals of c_R (issue 12): never a number with an error bar where it means nothing


def test_buried_mean_refuses_c_R(tmp_path):
    """White noise eps = 0.99 at the CFL limit: the mean is buried in noise, so c_R and every
    window's c_R are NaN with the note, not a number with a tiny error bar."""
    s, sec = run(tmp_path, f'kind = "wave"\ncourant = {1 / math.sqrt(1.99)!r}\n'
                           f'noise = {{amplitude = 0.99, ell = 1, tau = 1}}',
                 "width = 256\ndepth = 100", "point = 1.0", "depths = [50, 100]\nresponse = true",
                 "realisations = 256\nblock = 16\nseed = 1")
    resp = sec["response"]
    q = resp.quantities
    assert resp.attrs["mean_buried_in_noise"] is True
    assert np.isnan(q["c_R"].data).all() and np.isnan(q["c_R"].stderr).all()
    assert np.isnan(q["c_R_windows"].data).all() and np.isnan(q["c_R_windows"].stderr).all()
    assert resp.attrs["c_R_note"] == "REFUSED: mean response buried in noise"
    row = next(r for r in resp.rows if r.label.startswith("c_R ("))
    assert row.note == "REFUSED: mean response buried in noise" and not row.exact
    with open_result(s.output) as f:
        assert np.isnan(f["response/c_R"][()]).all()


def test_non_positive_c_R_squared_refuses_c_R():
    """If <J> does not grow (c_R^2 <= 0, here forced by flipping the moments' sign), c_R is
    NaN with a note saying so, never a negative or imaginary speed."""
    from mcwave.observables.base import key
    from mcwave.plan import Plan
    from mcwave.stats import merge_all

    s = parse_scene(scene_text('kind = "threeleg"\np = {dist = "uniform", lo = 0.0, hi = 1.0}',
                               observables="depths = [20, 40]\nresponse = true",
                               ensemble="realisations = 64\nblock = 16\nseed = 3"))
    plan = Plan(s)
    resp = next(o for o in plan.observables if o.name == "response")
    blocks = [plan.compute_block(b)["response"] for b in range(s.ensemble.n_blocks)]
    for b in blocks:
        for di in range(len(s.observables.depths)):
            b[key("J", di)].mean *= -1.0
    sec = resp.finalize(merge_all(blocks), blocks)
    q = sec.quantities
    assert np.isnan(q["c_R"].data).all() and np.isnan(q["c_R"].stderr).all()
    assert sec.attrs["c_R_note"].startswith("REFUSED: c_R^2 = -") and "<= 0" in sec.attrs["c_R_note"]
    assert np.isnan(q["c_R_windows"].data).all()
    row = next(r for r in sec.rows if r.label.startswith("c_R ("))
    assert row.note.startswith("REFUSED: c_R^2")
