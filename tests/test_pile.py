"""Sandpile (2D wedge) stresses: closed forms, the marching solver and Edwards' arching.

docs/physics.md section 7; seed equations bcc, osl, fpa, epe. Everything here is deterministic.
"""

import math

import numpy as np
import pytest

from mcwave.theory.arching import arching_profile_nodiff, solve_arching
from mcwave.theory.pile import (
    base_load,
    bcc_profile,
    characteristic_slopes,
    check_wedge,
    fpa_centre,
    fpa_params,
    fpa_peak_x,
    osl_cell_averages,
    osl_profile,
    osl_sxx,
    slip_plane_c0sq,
    yield_function,
)
from mcwave.theory.pile_numerics import convergence_study, fit_order, l1_error, solve_wedge

PHI = math.radians(30.0)
C = 1.0 / math.tan(PHI)

# (c, c0, mu) cases: BCC at the slip plane, FPA, a generic mu > 0 and mu < 0, a steep pile
CASES = {
    "bcc": (C, math.sqrt(slip_plane_c0sq(PHI)), 0.0),
    "fpa": (C, 1.0, fpa_params(PHI)[1]),
    "mu_pos": (C, math.sqrt(0.3), 0.4),
    "mu_neg": (C, math.sqrt(0.4), -0.5),
    "steep": (1.0 / math.tan(math.radians(40.0)), 0.5, 0.1),
}


def _reference_osl(x, z, c, c0, mu, rho):
    """docs/physics.md section 7.4, transcribed literally (x >= 0 only)."""
    lp = (mu + math.sqrt(mu * mu + 4 * c0 * c0)) / 2
    lm = (mu - math.sqrt(mu * mu + 4 * c0 * c0)) / 2
    K = c * c - mu * c - c0 * c0
    if x < lp * z:
        return rho * (c * z - (mu / lp) * x) / (c - lm), -rho * lm * x / (c - lm)
    if x < c * z:
        return rho * (c - mu) * (c * z - x) / K, rho * c0 * c0 * (c * z - x) / K
    return 0.0, 0.0


def _pde_residuals(profile, x, z, c0, mu, rho, h=1e-5):
    """Central-difference residuals of both equilibrium equations at points (x, z)."""
    szz_zp, sxz_zp = profile(x, z + h)
    szz_zm, sxz_zm = profile(x, z - h)
    szz_xp, sxz_xp = profile(x + h, z)
    szz_xm, sxz_xm = profile(x - h, z)
    sxx_xp = osl_sxx(x + h, szz_xp, sxz_xp, c0, mu)
    sxx_xm = osl_sxx(x - h, szz_xm, sxz_xm, c0, mu)
    r1 = (szz_zp - szz_zm) / (2 * h) + (sxz_xp - sxz_xm) / (2 * h) - rho
    r2 = (sxz_zp - sxz_zm) / (2 * h) + (sxx_xp - sxx_xm) / (2 * h)
    return r1, r2


def _interior_points(c, lp, z, n=41):
    """Points well away from the kinks x = 0, +-l+ z, +-c z, on both sides."""
    u = np.linspace(0.05, 0.95, n)
    s = np.concatenate([u * lp, lp + u * (c - lp)])
    return np.concatenate([-s[::-1], s]) * z


# ----------------------------------------------------------------------------- closed forms


@pytest.mark.parametrize("name", sorted(CASES))
def test_closed_form_satisfies_both_equilibrium_equations(name):
    c, c0, mu = CASES[name]
    rho, z = 1.7, 2.0
    lp, _ = characteristic_slopes(c0, mu)
    x = _interior_points(c, lp, z)
    r1, r2 = _pde_residuals(lambda xx, zz: osl_profile(xx, zz, c, c0, mu, rho), x, z, c0, mu, rho)
    assert np.max(np.abs(r1)) < 1e-6 * rho
    assert np.max(np.abs(r2)) < 1e-6 * rho


def test_residual_check_detects_a_wrong_formula():
    # Negative control: flip the sign of mu in the inner szz slope; the residuals must see it.
    c, c0, mu = CASES["mu_neg"]
    rho, z = 1.0, 1.0
    lp, lm = characteristic_slopes(c0, mu)

    def wrong(x, zz):
        szz, sxz = osl_profile(x, zz, c, c0, mu, rho)
        ax = np.abs(x)
        inner = ax <= lp * zz
        return np.where(inner, rho * (c * zz + (mu / lp) * ax) / (c - lm), szz), sxz

    x = _interior_points(c, lp, z)
    r1, r2 = _pde_residuals(wrong, x, z, c0, mu, rho)
    assert np.max(np.abs(r1)) + np.max(np.abs(r2)) > 0.1


@pytest.mark.parametrize("name", sorted(CASES))
def test_closed_form_matches_docs_physics_text(name):
    c, c0, mu = CASES[name]
    z, rho = 1.3, 0.9
    x = np.linspace(0.0, 1.1 * c * z, 97)
    szz, sxz = osl_profile(x, z, c, c0, mu, rho)
    ref = np.array([_reference_osl(xi, z, c, c0, mu, rho) for xi in x])
    np.testing.assert_allclose(szz, ref[:, 0], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(sxz, ref[:, 1], rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("name", sorted(CASES))
def test_boundary_conditions_continuity_and_symmetry(name):
    c, c0, mu = CASES[name]
    z, rho, eps = 1.0, 1.0, 1e-10
    lp, _ = characteristic_slopes(c0, mu)
    prof = lambda x: osl_profile(np.asarray(x, float), z, c, c0, mu, rho)  # noqa: E731
    # zero stress on and outside the free surfaces, both components
    for x in (c * z, -c * z, 1.2 * c * z, -3.0 * c * z):
        assert prof(x)[0] == 0.0 and prof(x)[1] == 0.0
    # traction-free surface: all stresses -> 0 as x -> c z from inside (continuity)
    szz, sxz = prof(c * z - eps)
    assert abs(szz) < 1e-8 and abs(sxz) < 1e-8
    # stress continuous across the apex characteristics x = +-l+ z
    for x0 in (lp * z, -lp * z):
        a, b = np.array(prof(x0 - eps)), np.array(prof(x0 + eps))
        assert np.max(np.abs(a - b)) < 1e-8
    # szz even, sxz odd, sxz(0) = 0
    x = np.linspace(0.0, c * z, 51)
    s_p, t_p = prof(x)
    s_m, t_m = prof(-x)
    np.testing.assert_allclose(s_p, s_m, rtol=0, atol=1e-14)
    np.testing.assert_allclose(t_p, -t_m, rtol=0, atol=1e-14)
    assert prof(0.0)[1] == 0.0
    # flux (sxz, sxx) continuous across the axis, where sign(x) jumps
    (sl, tl), (sr, tr) = prof(-eps), prof(eps)
    assert abs(osl_sxx(-eps, sl, tl, c0, mu) - osl_sxx(eps, sr, tr, c0, mu)) < 1e-8


@pytest.mark.parametrize("name", sorted(CASES))
def test_base_load_is_the_weight_of_the_pile(name):
    c, c0, mu = CASES[name]
    for z, rho in ((1.0, 1.0), (2.5, 0.3)):
        edges = np.linspace(-1.05 * c * z, 1.05 * c * z, 1001)
        szz, sxz = osl_cell_averages(edges, z, c, c0, mu, rho)
        load = np.sum(szz * np.diff(edges))
        assert load == pytest.approx(base_load(c, z, rho), rel=1e-12)
        assert base_load(c, z, rho) == pytest.approx(rho * c * z * z)
        assert abs(np.sum(sxz * np.diff(edges))) < 1e-12  # odd shear


def test_bcc_flat_top_and_equivalence_with_osl_at_mu_zero():
    c, c0, _ = CASES["bcc"]
    z, rho = 1.5, 2.0
    x = np.linspace(-1.1 * c * z, 1.1 * c * z, 301)
    b = bcc_profile(x, z, c, c0, rho)
    o = osl_profile(x, z, c, c0, 0.0, rho)
    np.testing.assert_allclose(b[0], o[0], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(b[1], o[1], rtol=1e-12, atol=1e-14)
    top = np.abs(x) <= c0 * z
    np.testing.assert_allclose(b[0][top], rho * z * c / (c + c0), rtol=1e-13)
    assert slip_plane_c0sq(PHI) == pytest.approx(1.0 / (1.0 + 2.0 * math.tan(PHI) ** 2))
    assert c > c0  # "automatically c > c0" at the slip plane


@pytest.mark.parametrize("mu", [0.0, -0.5, 0.3, fpa_params(PHI)[1]])
def test_wings_at_failure_exactly_on_the_slip_plane_relation(mu):
    c = C
    c0sq = slip_plane_c0sq(PHI, mu)
    c0 = math.sqrt(c0sq)
    lp, _ = characteristic_slopes(c0, mu)
    z = 1.0
    xw = np.linspace(lp * z, c * z, 12)[1:-1]  # inside the wing
    szz, sxz = osl_profile(xw, z, c, c0, mu, 1.0)
    Y = yield_function(szz, sxz, osl_sxx(xw, szz, sxz, c0, mu), PHI)
    np.testing.assert_allclose(Y, 1.0, rtol=1e-9)
    # off the relation the wing is beyond failure (Y > 1), never below it
    for f in (0.8, 1.2):
        c0b = math.sqrt(f * c0sq)
        if c <= characteristic_slopes(c0b, mu)[0]:
            continue
        szz, sxz = osl_profile(xw, z, c, c0b, mu, 1.0)
        Y = yield_function(szz, sxz, osl_sxx(xw, szz, sxz, c0b, mu), PHI)
        assert np.all(Y > 1.0 + 1e-4)
    # with the slip-plane c0^2 the wing stress is the same for every mu (where both are wing)
    c0_bcc = math.sqrt(slip_plane_c0sq(PHI))
    xw = np.linspace(max(lp, c0_bcc) * z, c * z, 12)[1:-1]
    szz0, sxz0 = osl_profile(xw, z, c, c0_bcc, 0.0, 1.0)
    szz_mu, sxz_mu = osl_profile(xw, z, c, c0, mu, 1.0)
    np.testing.assert_allclose(szz_mu, szz0, rtol=1e-12)
    np.testing.assert_allclose(sxz_mu, sxz0, rtol=1e-12)


@pytest.mark.parametrize("phi_deg", [20.0, 30.0, 35.0, 45.0])
def test_fpa_centre_peak_and_fixed_principal_axes(phi_deg):
    phi = math.radians(phi_deg)
    c = 1.0 / math.tan(phi)
    c0sq, mu = fpa_params(phi)
    assert c0sq == 1.0 and mu == pytest.approx(-2.0 * math.tan(phi))
    assert slip_plane_c0sq(phi, mu) == pytest.approx(1.0)  # FPA's mu is the slip-plane one
    z, rho = 1.7, 1.3
    szz0, sxz0 = osl_profile(0.0, z, c, 1.0, mu, rho)
    assert szz0 == pytest.approx(fpa_centre(z, phi, rho), rel=1e-12)
    assert szz0 == pytest.approx(rho * z * (1.0 - math.sin(phi)), rel=1e-12)
    assert osl_sxx(0.0, szz0, sxz0, 1.0, mu) == pytest.approx(szz0)  # isotropic on the axis
    x = np.linspace(0.0, c * z, 200001)
    szz, sxz = osl_profile(x, z, c, 1.0, mu, rho)
    assert x[np.argmax(szz)] == pytest.approx(fpa_peak_x(z, phi), abs=2 * (x[1] - x[0]))
    assert fpa_peak_x(z, phi) == pytest.approx(characteristic_slopes(1.0, mu)[0] * z, rel=1e-12)
    assert szz0 < szz.max()  # the dip
    # principal axes fixed throughout the right half: tan(2 theta) = 2 sxz/(szz - sxx) = cot(phi)
    inside = (x > 0.01 * c * z) & (x < 0.99 * c * z)
    sxx = osl_sxx(x[inside], szz[inside], sxz[inside], 1.0, mu)
    np.testing.assert_allclose(2 * sxz[inside] / (szz[inside] - sxx), c, rtol=1e-9)


def test_dip_for_negative_mu_and_sharp_peak_for_positive_mu():
    z = 1.0
    x = np.linspace(0.0, C * z, 2001)
    for name, dip in (("mu_neg", True), ("fpa", True), ("mu_pos", False)):
        c, c0, mu = CASES[name]
        szz, _ = osl_profile(x, z, c, c0, mu, 1.0)
        slope0 = (szz[1] - szz[0]) / (x[1] - x[0])
        if dip:
            assert slope0 > 0 and szz[0] < szz.max()
        else:
            assert slope0 < 0 and szz[0] == szz.max()  # a cusp: slope -+ on the two sides


def test_validity_checks_raise_value_error():
    with pytest.raises(ValueError, match="l\\+"):
        check_wedge(0.5, 0.6, 0.0)  # c < l+ = c0: the apex ray leaves the pile
    with pytest.raises(ValueError, match="l\\+"):
        osl_profile(0.0, 1.0, 1.0, 0.5, 1.0, 1.0)  # mu > 0 pushes l+ beyond c
    with pytest.raises(ValueError, match="c0"):
        osl_profile(0.0, 1.0, 1.0, 0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="c = cot"):
        bcc_profile(0.0, 1.0, -1.0, 0.5, 1.0)
    with pytest.raises(ValueError, match="rho"):
        osl_profile(0.0, 1.0, 2.0, 0.5, 0.0, -1.0)
    with pytest.raises(ValueError, match="depth"):
        osl_profile(0.0, -1.0, 2.0, 0.5, 0.0, 1.0)
    with pytest.raises(ValueError, match="phi"):
        fpa_params(math.pi / 2)
    with pytest.raises(ValueError, match="slip-plane"):
        slip_plane_c0sq(PHI, mu=2.0)  # mu tan(phi) > 1
    with pytest.raises(ValueError, match="finite"):
        base_load(float("nan"), 1.0, 1.0)
    with pytest.raises(ValueError, match="even"):
        solve_wedge(C, 0.5, 0.0, 1.0, 1.0, 51)
    with pytest.raises(ValueError, match="l\\+"):
        solve_wedge(0.5, 0.6, 0.0, 1.0, 1.0, 50)
    with pytest.raises(ValueError, match="limiter"):
        solve_wedge(C, 0.5, 0.0, 1.0, 1.0, 50, limiter="nope")
    with pytest.raises(ValueError, match="cfl"):
        solve_wedge(C, 0.5, 0.0, 1.0, 1.0, 50, cfl=1.5)


# ----------------------------------------------------------------------------- marching solver


@pytest.mark.parametrize("name", sorted(CASES))
def test_solver_matches_closed_form_and_conserves_load(name):
    c, c0, mu = CASES[name]
    z, rho = 1.0, 1.0
    x, szz, sxz, info = solve_wedge(c, c0, mu, rho, z, 400, return_info=True)
    ezz, exz = osl_cell_averages(info["edges"], z, c, c0, mu, rho)
    scale = rho * z * c  # ~ the stress level
    assert np.max(np.abs(szz - ezz)) < 0.02 * scale
    assert np.max(np.abs(sxz - exz)) < 0.02 * scale
    # base load: exact up to what leaves through the free surface (tiny)
    assert info["load"] + info["surface_loss"] == pytest.approx(base_load(c, z, rho), rel=1e-12)
    assert info["load"] == pytest.approx(base_load(c, z, rho), rel=1e-4)
    assert np.sum(szz) * info["dx"] == pytest.approx(base_load(c, z, rho), rel=1e-4)
    # the scheme is mirror-symmetric: szz even, sxz odd
    np.testing.assert_allclose(szz, szz[::-1], rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(sxz, -sxz[::-1], rtol=0, atol=1e-12 * scale)


def test_solver_profiles_flat_top_dip_and_peak():
    z = 1.0
    # BCC: flat top over |x| <= c0 z
    c, c0, mu = CASES["bcc"]
    x, szz, _ = solve_wedge(c, c0, mu, 1.0, z, 400)
    top = np.abs(x) < 0.8 * c0 * z
    flat = z * c / (c + c0)
    assert np.max(np.abs(szz[top] - flat)) < 3e-3 * flat
    # FPA: dip on the axis, centre value and peak position
    c, c0, mu = CASES["fpa"]
    x, szz, _ = solve_wedge(c, c0, mu, 1.0, z, 400)
    mid = len(x) // 2
    centre = 1.5 * szz[mid] - 0.5 * szz[mid + 1]  # linear extrapolation from x = dx/2, 3dx/2
    assert centre == pytest.approx(fpa_centre(z, PHI, 1.0), rel=5e-3)
    assert centre < 0.9 * szz.max()
    assert abs(x[mid:][np.argmax(szz[mid:])] - fpa_peak_x(z, PHI)) < 0.02 * c * z
    # generic mu < 0: dip on the axis, maximum on the apex ray x = l+ z
    c, c0, mu = CASES["mu_neg"]
    x, szz, _ = solve_wedge(c, c0, mu, 1.0, z, 400)
    lp = characteristic_slopes(c0, mu)[0]
    assert szz[mid] < szz.max()
    assert abs(x[mid:][np.argmax(szz[mid:])] - lp * z) < 0.02 * c * z
    # mu > 0: maximum on the axis, decreasing outward
    c, c0, mu = CASES["mu_pos"]
    x, szz, _ = solve_wedge(c, c0, mu, 1.0, z, 400)
    right = szz[mid:]
    assert np.argmax(szz) in (mid - 1, mid)
    assert np.all(np.diff(right[: int(0.9 * len(right))]) < 0)


def test_solver_self_similarity():
    # RSF scaling: szz(x, z)/z depends on x/z only, so the cell-averaged profile at depth 2
    # equals twice the one at depth 1 on the same number of cells.
    c, c0, mu = CASES["mu_neg"]
    _, s1, t1 = solve_wedge(c, c0, mu, 1.0, 1.0, 200)
    _, s2, t2 = solve_wedge(c, c0, mu, 1.0, 2.0, 200)
    np.testing.assert_allclose(s2, 2 * s1, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(t2, 2 * t1, rtol=1e-9, atol=1e-12)


# Observed L1 orders (szz / sxz, nx = 100..800, phi = 30 deg), measured when this was written:
#   first order (limiter=None): bcc 1.01/1.06, fpa 0.91/0.91, mu_pos 1.04/1.06, mu_neg 0.92/0.92
#   MC limiter:                 bcc 1.69/1.70, fpa 1.45/1.49, mu_pos 1.75/1.70, mu_neg 1.50/1.57
# The exact solution is piecewise linear with kinks (axis, x = +-l+ z, surfaces). Godunov
# smears each kink over ~sqrt(dx z): an O(dx) L1 error, order 1. The limited scheme is second
# order on the linear pieces but clips at the kinks; where the kink is a local extremum
# (the FPA / mu < 0 maximum at x = l+ z) the limiter drops to first order there and the max-norm
# error decays only like dx^0.7, giving L1 orders ~1.4-1.75 (rising slowly with resolution).
ORDER_BOUNDS = {None: (0.8, 1.2), "mc": (1.3, 2.1)}


@pytest.mark.parametrize("limiter", [None, "mc"])
@pytest.mark.parametrize("name", ["bcc", "fpa", "mu_pos", "mu_neg"])
def test_solver_converges_with_measured_order(name, limiter):
    c, c0, mu = CASES[name]
    res = convergence_study(c, c0, mu, 1.0, 1.0, [100, 200, 400, 800], limiter=limiter)
    lo, hi = ORDER_BOUNDS[limiter]
    for key in ("err_szz", "err_sxz"):
        e = np.array(res[key])
        assert np.all(np.diff(e) < 0), (key, e)  # decreasing at every refinement
    assert lo < res["order_szz"] < hi, res
    assert lo < res["order_sxz"] < hi, res
    if limiter == "mc":
        first = l1_error(c, c0, mu, 1.0, 1.0, 800, limiter=None)[0]
        assert res["err_szz"][-1] < 0.5 * first  # the correction pays off


def test_fit_order_recovers_a_known_power():
    h = np.array([0.1, 0.05, 0.025])
    assert fit_order(h, 3.0 * h ** 1.5) == pytest.approx(1.5, abs=1e-12)


# ----------------------------------------------------------------------------- arching (epe)


def test_arching_dip_for_outward_convection():
    c, rho, z = 1.5, 1.0, 1.0
    x, w, info = solve_arching(c, 0.5, 0.02, rho, z, 201, return_info=True)
    mid = len(x) // 2
    assert x[mid] == 0.0
    assert w[mid] == np.min(w[np.abs(x) < 0.5 * c * z])  # a minimum on the axis
    assert w[mid] < 0.5 * w.max()
    np.testing.assert_allclose(w, w[::-1], rtol=0, atol=1e-12)
    # weight conserved to round-off, the leak through the surfaces is the only loss
    assert info["load"] + info["leak"] == pytest.approx(info["source"], rel=1e-12)
    assert info["leak"] == pytest.approx(2 * 0.02 * rho * z / (c - 0.5), rel=0.3)


def test_arching_sign_convention():
    c, rho, z = 1.5, 1.0, 1.0
    _, w_in = solve_arching(c, -0.5, 0.05, rho, z, 201)  # inward: sharp central peak
    _, w_0 = solve_arching(c, 0.0, 0.05, rho, z, 201)  # no texture: hump
    _, w_out = solve_arching(c, 0.5, 0.05, rho, z, 201)  # outward: dip
    mid = 100
    assert np.argmax(w_in) == mid and np.argmax(w_0) == mid
    assert w_in[mid] > w_0[mid] > w_out[mid]
    assert np.argmin(w_out[50:151]) == 50


def test_arching_no_diffusion_converges_to_characteristics_solution():
    c, V0, rho, z = 1.5, 0.5, 1.0, 1.0
    errs, hs = [], []
    sub = (np.arange(64) + 0.5) / 64 - 0.5
    for nx in (51, 101, 201, 401):
        x, w = solve_arching(c, V0, 0.0, rho, z, nx)
        dx = x[1] - x[0]
        exact = arching_profile_nodiff(x[:, None] + dx * sub, z, c, V0, rho).mean(axis=1)
        errs.append(np.sum(np.abs(w - exact)) * dx / (rho * c * z * z))
        hs.append(dx)
    # first-order upwind; observed 0.97 when written
    assert 0.85 < fit_order(hs, errs) < 1.15
    assert errs[-1] < 0.01
    xs = np.linspace(-c * z, c * z, 7)
    assert arching_profile_nodiff(0.0, z, c, V0, rho) == 0.0
    assert arching_profile_nodiff(V0 * z, z, c, V0, rho) == pytest.approx(rho * z)
    assert np.all(arching_profile_nodiff(xs, z, c, 0.0, rho) == rho * (c * z - np.abs(xs)) / c)


def test_arching_validity_checks():
    with pytest.raises(ValueError, match="V0"):
        solve_arching(1.0, 1.2, 0.1, 1.0, 1.0, 51)
    with pytest.raises(ValueError, match="delta"):
        solve_arching(1.0, -0.2, 0.0, 1.0, 1.0, 51)
    with pytest.raises(ValueError, match="odd"):
        solve_arching(1.0, 0.2, 0.1, 1.0, 1.0, 50)
    with pytest.raises(ValueError, match="D0"):
        solve_arching(1.0, 0.2, -0.1, 1.0, 1.0, 51)


# ----------------------------------------------------------------------------- IFE (stretch)


def test_ife_active_solution_is_a_hump_at_failure_everywhere():
    from mcwave.theory.pile_numerics import ife_active_profile, ife_active_similarity, ife_sxx

    sim = ife_active_similarity(PHI)
    c, sg, p, q = sim["c"], sim["sigma"], sim["p"], sim["q"]
    assert c == pytest.approx(C)
    # base load rho c z^2 and zero stress at the surface
    assert sim["load"] == pytest.approx(c, rel=1e-5)
    assert p[-1] == 0.0 and q[-1] == 0.0
    # hump: maximum on the axis, decreasing outward, above the BCC flat top
    assert np.all(np.diff(p) < 0)
    c0 = math.sqrt(slip_plane_c0sq(PHI))
    assert p[0] > 1.1 * c / (c + c0)
    assert p[0] == pytest.approx(0.789430, abs=2e-6)  # regression value, phi = 30 deg
    # Mohr-Coulomb saturated everywhere inside, |sxz| <= tan(phi) szz
    inner = slice(1, -1)
    sxx = ife_sxx(p[inner], q[inner], PHI)
    np.testing.assert_allclose(yield_function(p[inner], q[inner], sxx, PHI), 1.0, rtol=1e-9)
    assert np.all(np.abs(q[inner]) <= math.tan(PHI) * p[inner] * (1 + 1e-12))
    # active branch on the axis: sxx/szz = (1 - sin phi)/(1 + sin phi)
    k_active = (1 - math.sin(PHI)) / (1 + math.sin(PHI))
    assert ife_sxx(p[0], 0.0, PHI) / p[0] == pytest.approx(k_active)
    # near the surface: the slip-plane wing state shared by all OSL slip-plane closures
    k = -3  # c - sigma = 2 c/2000
    assert q[k] / p[k] == pytest.approx(sim["wing_ratio"], rel=2e-3)
    assert p[k] / (c - sg[k]) == pytest.approx(sim["wing_slope"], rel=1e-2)
    szz_w, sxz_w = osl_profile(sg[k], 1.0, c, c0, 0.0, 1.0)
    assert p[k] == pytest.approx(float(szz_w), rel=1e-2)
    # equilibrium: residuals of the similarity equations, by finite differences
    dp, dq = np.gradient(p, sg), np.gradient(q, sg)
    X = np.concatenate([[ife_sxx(p[0], q[0], PHI)], ife_sxx(p[inner], q[inner], PHI), [0.0]])
    dX = np.gradient(X, sg)
    body = slice(2, int(0.95 * len(sg)))
    assert np.max(np.abs((p - sg * dp + dq - 1.0)[body])) < 1e-5
    assert np.max(np.abs((q - sg * dq + dX)[body])) < 1e-5
    # the physical profile is the RSF-scaled similarity solution
    szz, sxz = ife_active_profile(np.array([-0.5, 0.0, 0.5, 2 * C]), 2.0, PHI, 1.5)
    assert szz[0] == szz[2] and sxz[0] == -sxz[2] and szz[3] == 0.0
    assert szz[1] == pytest.approx(1.5 * 2.0 * p[0])


def test_ife_closure_checks():
    from mcwave.theory.pile_numerics import ife_sxx

    with pytest.raises(ValueError, match="tan"):
        ife_sxx(1.0, 1.0, PHI)  # |sxz| > tan(phi) szz
    with pytest.raises(ValueError, match="branch"):
        ife_sxx(1.0, 0.1, PHI, branch="other")
    k_passive = (1 + math.sin(PHI)) / (1 - math.sin(PHI))
    assert ife_sxx(1.0, 0.0, PHI, "passive") == pytest.approx(k_passive)


# ----------------------------------------------------------------------------- cones (section 7.7)

from mcwave.theory.pile import (  # noqa: E402
    cone_amplitude,
    cone_base_load,
    cone_centre,
    fpa_cone_centre,
    fpa_cone_profile,
    hoop_stress,
    yield_function_3d,
)
from mcwave.theory.pile_numerics import cone_cell_averages, cone_profile, cone_similarity  # noqa: E402

# (c0sq, mu, hoop) at phi = 30 deg: the linear hoop closures (quadrature) and the nonlinear one
CONES = {
    "fpa_uniaxial": (1.0, fpa_params(PHI)[1], "uniaxial"),
    "fpa_radial": (1.0, fpa_params(PHI)[1], "radial"),
    "bcc_radial": (slip_plane_c0sq(PHI), 0.0, "radial"),
    "bcc_uniaxial": (slip_plane_c0sq(PHI), 0.0, "uniaxial"),
    "osl_uniaxial": (slip_plane_c0sq(PHI, -0.5), -0.5, "uniaxial"),
}


@pytest.mark.parametrize("phi_deg", [20.0, 30.0, 35.0, 40.0])
def test_fpa_cone_centre_is_the_wedges(phi_deg):
    """FPA with the uniaxial hoop closure: Abel's exponents are 2 and 1, A = sin(phi)/2 and
    szz(0) = rho z (1 - sin phi) (derived for mcwave); the quadrature and scipy's ODE agree."""
    phi = math.radians(phi_deg)
    c = 1.0 / math.tan(phi)
    mu = fpa_params(phi)[1]
    assert cone_amplitude(c, 1.0, mu) == pytest.approx(0.5 * math.sin(phi), rel=1e-12)
    assert cone_centre(c, 1.0, mu, z=2.0, rho=1.5) == pytest.approx(fpa_cone_centre(2.0, phi, 1.5), rel=1e-12)
    assert fpa_cone_centre(1.0, phi, 1.0) == pytest.approx(1.0 - math.sin(phi), rel=1e-15)
    assert cone_similarity(c, 1.0, mu)["p0"] == pytest.approx(1.0 - math.sin(phi), abs=1e-11)


@pytest.mark.parametrize("phi_deg", [20.0, 30.0, 40.0])
def test_fpa_cone_closed_form_is_the_ode_solution(phi_deg):
    """The FPA cone (uniaxial hoop closure) in closed form (rational functions of r/z) against
    scipy's solution of the similarity equations, and its base load."""
    phi = math.radians(phi_deg)
    c = 1.0 / math.tan(phi)
    x = np.linspace(-1.1 * c, 1.1 * c, 2201) * 1.3
    szz, srz = fpa_cone_profile(x, 1.3, phi, 0.7)
    ozz, orz = cone_profile(x, 1.3, c, 1.0, fpa_params(phi)[1], 0.7, "uniaxial")
    np.testing.assert_allclose(szz, ozz, rtol=0, atol=1e-10)
    np.testing.assert_allclose(srz, orz, rtol=0, atol=1e-10)
    assert float(fpa_cone_profile(0.0, 1.3, phi, 0.7)[0]) == pytest.approx(fpa_cone_centre(1.3, phi, 0.7), rel=1e-14)
    r = np.linspace(0.0, c * 1.3, 200001)
    p = fpa_cone_profile(r, 1.3, phi, 0.7)[0]
    load = 2 * math.pi * np.sum(0.5 * (p[1:] * r[1:] + p[:-1] * r[:-1]) * np.diff(r))
    assert load == pytest.approx(cone_base_load(c, 1.3, 0.7), rel=1e-8)


@pytest.mark.parametrize("name", sorted(CONES))
def test_cone_similarity_solution(name):
    """The ODE solution: both sides meet on the apex ray, the base carries the cone's weight
    (int_0^c s p ds = c^2/6), the stresses vanish on the surface, the equilibrium equations
    hold (finite differences) and, for the linear closures, A is the quadrature's."""
    c0sq, mu, hoop = CONES[name]
    sim = cone_similarity(C, c0sq, mu, hoop)
    assert sim["mismatch"] < 1e-8
    assert sim["load"] == pytest.approx(C * C / 6.0, rel=1e-8)
    if sim["kappa"] is not None:
        assert sim["A"] == pytest.approx(cone_amplitude(C, c0sq, mu, hoop), rel=1e-10)
        assert sim["p0"] == pytest.approx(cone_centre(C, c0sq, mu, hoop), rel=1e-10)
    p, q = sim["pq"](np.array([C, 1.01 * C]))
    assert np.all(p == 0.0) and np.all(q == 0.0)
    lp = sim["l_plus"]
    h = 1e-5
    for s in np.concatenate([np.linspace(0.1, 0.9, 5) * lp, lp + np.linspace(0.1, 0.9, 5) * (C - lp)]):
        (pm, pp), (qm, qp) = sim["pq"](np.array([s - h, s + h]))
        p0, q0 = (float(v) for v in sim["pq"](s))
        R = lambda a, b: c0sq * a + mu * b  # noqa: E731
        X = lambda a, b: float(hoop_stress(a, b, R(a, b), hoop))  # noqa: E731
        r1 = p0 - s * (pp - pm) / (2 * h) + (qp - qm) / (2 * h) + q0 / s - 1.0
        r2 = q0 - s * (qp - qm) / (2 * h) + (R(pp, qp) - R(pm, qm)) / (2 * h) + (R(p0, q0) - X(p0, q0)) / s
        assert abs(r1) < 1e-6 and abs(r2) < 1e-6, (s, r1, r2)
    # weighted cell averages carry the exact load: pi sum |x| szz dx = rho pi (c z)^2 z / 3
    z, rho = 1.7, 0.8
    edges = np.linspace(-1.05 * C * z, 1.05 * C * z, 401)
    ezz, exz = cone_cell_averages(edges, z, C, c0sq, mu, rho, hoop)
    xc = 0.5 * (edges[1:] + edges[:-1])
    load = math.pi * np.sum(ezz * np.abs(xc) * np.diff(edges))
    assert load == pytest.approx(cone_base_load(C, z, rho), rel=1e-8)
    assert cone_base_load(C, z, rho) == pytest.approx(rho * math.pi * (C * z) ** 2 * z / 3)
    np.testing.assert_allclose(ezz, ezz[::-1], atol=1e-14)
    np.testing.assert_allclose(exz, -exz[::-1], atol=1e-14)


def test_cone_profiles_against_the_wedges():
    """FPA: the cone has the wedge's centre value but a smaller dip; BCC: the wedge's flat top
    becomes a lower flat top with the radial hoop closure and a broad maximum on the axis
    with the uniaxial one."""
    s = np.linspace(0.0, C, 4001)
    p_fpa = cone_similarity(C, *CONES["fpa_uniaxial"])["pq"](s)[0]
    wedge = osl_profile(s, 1.0, C, 1.0, fpa_params(PHI)[1], 1.0)[0]
    assert p_fpa[0] == pytest.approx(wedge[0], abs=1e-11)
    dip_cone, dip_wedge = 1 - p_fpa[0] / p_fpa.max(), 1 - wedge[0] / wedge.max()
    assert dip_cone == pytest.approx(0.14774, abs=1e-4) and dip_wedge == pytest.approx(0.4, abs=1e-3)
    c0 = math.sqrt(slip_plane_c0sq(PHI))
    p_rad = cone_similarity(C, *CONES["bcc_radial"])["pq"](s)[0]
    inner = s < 0.99 * c0
    np.testing.assert_allclose(p_rad[inner], p_rad[0], rtol=1e-12)
    assert p_rad[0] < C / (C + c0)                           # below the wedge's flat top
    p_uni = cone_similarity(C, *CONES["bcc_uniaxial"])["pq"](s)[0]
    assert np.argmax(p_uni) == 0 and np.all(np.diff(p_uni) <= 1e-12)


@pytest.mark.parametrize("name", sorted(CONES))
def test_cone_plastic_set_has_zero_volume(name):
    """Mohr-Coulomb in the cone (slip-plane closures): Y < 1 everywhere inside, Y -> 1 only on
    the free surface, where the wedge's whole wings are at failure."""
    c0sq, mu, hoop = CONES[name]
    z = 1.0
    x = (1.0 - np.logspace(0, -6, 3001)) * C * z             # from the axis to 1e-6 c z below the surface
    szz, sxz = cone_profile(x, z, C, c0sq, mu, 1.0, hoop)
    sxx = osl_sxx(x, szz, sxz, math.sqrt(c0sq), mu)
    Y = yield_function_3d(szz, sxz, sxx, hoop_stress(szz, sxz, sxx, hoop), PHI)
    assert np.all(Y < 1.0)
    assert abs(Y[-1] - 1.0) < 1e-5
    # the set where Y >= 1 - eps shrinks onto the surface as eps -> 0
    width = [C * z - x[np.argmax(Y >= 1.0 - eps)] for eps in (1e-2, 1e-3, 1e-4, 1e-5)]
    assert np.all(np.diff(width) < 0) and width[-1] < 0.05 * C * z, width
    # the hoop stress lies between the meridian-plane principal stresses: the 3D Y is the 2D one
    np.testing.assert_allclose(Y[1:], yield_function(szz, sxz, sxx, PHI)[1:], rtol=1e-12)
