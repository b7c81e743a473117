"""The IFE (Mohr-Coulomb) limit states of the wedge: the passive solution with its matching
planes, and whether active and passive bound the BCC profile (docs/physics.md section 7.9)."""
import math

import numpy as np
import pytest

from mcwave.theory.pile import osl_profile, slip_plane_c0sq, yield_function
from mcwave.theory.pile_ife import (
    ife_bounds,
    ife_passive_profile,
    ife_passive_similarity,
    ife_wing,
    mohr_coulomb_stresses,
    passive_outer_bracket,
    passive_turning_point,
)
from mcwave.theory.pile_numerics import ife_active_similarity, ife_sxx

PHI = math.radians(30.0)
C = 1.0 / math.tan(PHI)


@pytest.fixture(scope="module")
def sim():
    return ife_passive_similarity(PHI)


def _pq_reference(phi, p0, s_end, branch):
    """Independent reference: the similarity equations in (szz, sxz) with the closure ife_sxx and
    its derivatives by central differences, integrated in s from the axis."""
    from scipy.integrate import solve_ivp

    def G(p, q):
        return float(ife_sxx(p, q, phi, branch))

    def rhs(s, y):
        p, q = y
        h = 1e-6 * p
        gp = (G(p + h, q) - G(p - h, q)) / (2 * h)
        gq = (G(p, q + h) - G(p, q - h)) / (2 * h) if q > h else 0.0
        det = s * s - gq * s - gp           # det [[-s, 1], [gp, gq - s]]
        b1, b2 = 1.0 - p, -q
        return [((gq - s) * b1 - b2) / det, (-gp * b1 - s * b2) / det]

    return solve_ivp(rhs, [0.0, s_end], [p0, 0.0], rtol=1e-10, atol=1e-13, dense_output=True)


def test_passive_solution_is_at_failure_in_equilibrium_and_carries_the_weight(sim):
    n, sg, p, q, X = sim["n_inner"], sim["sigma"], sim["p"], sim["q"], sim["sxx"]
    assert sim["c"] == pytest.approx(C)
    # base load rho c z^2: quadrature of the inner solution plus the wing's triangle
    assert sim["load"] == pytest.approx(C, rel=1e-10)
    # the traction on the matching plane is continuous in the sampled stresses; szz is not
    s_m = sim["sigma_m"]
    tx = lambda i: X[i] - s_m * q[i]  # noqa: E731
    tz = lambda i: q[i] - s_m * p[i]  # noqa: E731
    assert sg[n - 1] == sg[n] == s_m
    assert tx(n - 1) == pytest.approx(tx(n), abs=1e-10) and tz(n - 1) == pytest.approx(tz(n), abs=1e-10)
    assert sim["p_out"] > 3.0 * sim["p_in"]
    # inner region on the passive root (psi above pi/4 + phi/2 at 30 degrees), outer on the active
    assert math.isnan(sim["sigma_switch"]) and np.all(sim["psi"][:n] > math.pi / 4 + PHI / 2)
    np.testing.assert_allclose(X[:n], ife_sxx(p[:n], q[:n], PHI, "passive"), rtol=1e-12)
    np.testing.assert_allclose(X[n:-1], ife_sxx(p[n:-1], q[n:-1], PHI, "active"), rtol=1e-12)
    # the plane lies before the point where the inner trajectory would meet a characteristic
    assert s_m < 0.9 * sim["sigma_turn"]
    # equilibrium: residuals of the similarity equations by finite differences, each region
    for part in (slice(0, n), slice(n, len(sg) - 1)):
        s_, p_, q_, X_ = sg[part], p[part], q[part], X[part]
        dp, dq, dX = (np.gradient(v, s_) for v in (p_, q_, X_))
        body = slice(2, -2)
        assert np.max(np.abs((p_ - s_ * dp + dq - 1.0)[body])) < 1e-5
        assert np.max(np.abs((q_ - s_ * dq + dX)[body])) < 1e-5
    # a pronounced dip: the centre is the minimum of szz
    assert sim["p0"] == pytest.approx(sim["Pi0"] * (1 - math.sin(PHI)))
    assert sim["p0"] < 0.25 and np.all(np.diff(p[:n]) > 0)  # rising from the axis to the plane
    # the stress-free surface and the outer region = the exact wing state = the BCC wing
    assert p[-1] == q[-1] == 0.0
    w = ife_wing(PHI)
    assert sim["psi"][-1] == pytest.approx(w["psi"])
    wing = sg[n:] > math.sqrt(slip_plane_c0sq(PHI))
    bcc = osl_profile(sg[n:][wing], 1.0, C, math.sqrt(slip_plane_c0sq(PHI)), 0.0, 1.0)
    np.testing.assert_allclose(p[n:][wing], bcc[0], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(q[n:][wing], bcc[1], rtol=1e-12, atol=1e-15)


def test_passive_inner_region_matches_an_independent_integration(sim):
    ref = _pq_reference(PHI, sim["p0"], 0.95 * sim["sigma_m"], "passive")
    n = sim["n_inner"]
    s = sim["sigma"][:n]
    pick = s <= 0.95 * sim["sigma_m"]
    p_ref, q_ref = ref.sol(s[pick])
    np.testing.assert_allclose(sim["p"][:n][pick], p_ref, atol=1e-6)
    np.testing.assert_allclose(sim["q"][:n][pick], q_ref, atol=1e-6)


def test_from_the_axis_the_passive_root_meets_a_characteristic_it_cannot_cross():
    for Pi0 in (0.3, 0.6, 0.9, 1.2):
        tp = passive_turning_point(PHI, Pi0)
        assert tp["turned"]
        assert tp["s"] == pytest.approx(tp["slope"], rel=1e-8)   # on a slip line
        assert abs(tp["det"]) < 1e-10
        # crossing with continuous stress would need both numerators to vanish there
        assert min(abs(v) for v in tp["numerators"]) > 1e-2


def test_one_matching_plane_gives_a_family_of_passive_solutions():
    """The plane need not sit where the outer state is the exact wing: for planes at s = 0.20 and
    0.26 the shot behind the plane brackets a trajectory into the surface node, like the active
    solution's, so the one-plane passive solution is a one-parameter family."""
    psi_w = ife_wing(PHI)["psi"]
    for s_m, grid in ((0.20, (0.35, 0.375)), (0.26, (0.425, 0.45))):
        (_, _, end_lo, _), (_, _, end_hi, _) = passive_outer_bracket(PHI, s_m, grid)
        assert end_lo > psi_w + 0.3 and end_hi < psi_w - 0.2


def test_active_and_passive_do_not_bound_bcc(sim):
    b = ife_bounds(PHI)
    xi, bcc, act, pas = b["xi"], b["bcc"], b["active"], b["passive"]
    # BCC lies below both limit states on one interval only, from the matching plane to where
    # the active hump falls below BCC's flat top, and never above both
    assert not np.any(b["above"])
    assert len(b["outside"]) == 1
    lo, hi = b["outside"][0]
    dxi = xi[1] - xi[0]
    assert lo == pytest.approx(sim["sigma_m"] / C, abs=1.5 * dxi)
    flat = C / (C + math.sqrt(slip_plane_c0sq(PHI)))
    cross = xi[np.flatnonzero(act < flat)[0]]
    assert hi == pytest.approx(cross, abs=1.5 * dxi)
    assert b["max_excursion"] > 0.05
    # in the wings all three coincide (the slip-plane wing state)
    wing = xi > math.sqrt(slip_plane_c0sq(PHI)) / C + 2 * dxi
    np.testing.assert_allclose(pas[wing], bcc[wing], rtol=1e-12, atol=1e-15)
    # the centre: passive dip < BCC flat top < active hump
    assert pas[0] < bcc[0] < act[0]
    assert act[0] == pytest.approx(ife_active_similarity(PHI)["p0"], rel=1e-12)


def test_active_solution_agrees_with_the_principal_axis_formulation():
    """The active hump (shot in szz, sxz) and the same axis value shot in (P, psi) from psi = 0
    agree until the latter, off the separatrix by the round-off of p0, peels away near the surface."""
    from mcwave.theory.pile_ife import _at, _shoot, mohr_coulomb_stresses

    act = ife_active_similarity(PHI)
    sol = _shoot(PHI, (0.0, act["p0"] / (1 + math.sin(PHI)), 0.0))
    for s in (0.2, 0.5, 0.8, 1.1):
        _, P, psi = _at(sol, s * C / 1.2)
        p, q, _ = mohr_coulomb_stresses(P, psi, PHI)
        assert p == pytest.approx(np.interp(s * C / 1.2, act["sigma"], act["p"]), abs=1e-6)
        assert q == pytest.approx(np.interp(s * C / 1.2, act["sigma"], act["q"]), abs=1e-6)


def test_passive_profile_is_rsf_scaled_and_symmetric(sim):
    x = np.array([-0.3, 0.0, 0.3, 0.9, 2 * C])
    szz, sxz = ife_passive_profile(x, 2.0, PHI, 1.5)
    assert szz[0] == szz[2] and sxz[0] == -sxz[2] and szz[4] == 0.0 and sxz[1] == 0.0
    assert szz[1] == pytest.approx(3.0 * sim["p0"])
    w = ife_wing(PHI)
    assert szz[3] == pytest.approx(1.5 * w["a"] * (C * 2.0 - 0.9))
    inner = ife_passive_profile(0.1, 1.0, PHI, 1.0)
    assert yield_function(*inner, ife_sxx(*inner, PHI, "passive"), PHI) == pytest.approx(1.0)


@pytest.mark.parametrize("deg", [20.0, 30.0, 40.0])
def test_states_at_failure_have_yield_function_one(deg):
    """mohr_coulomb_stresses, from which every IFE state is built, is at failure with the yield
    map's yield function, at any mean stress and major axis."""
    phi = math.radians(deg)
    P, psi = np.array([0.3, 1.0, 2.5]), np.array([0.0, 0.7, math.pi / 2.0])
    for p, q, g in zip(*mohr_coulomb_stresses(P[:, None], psi[None, :], phi)):
        np.testing.assert_allclose(yield_function(p, q, g, phi), 1.0, rtol=1e-13)


@pytest.mark.parametrize("deg", [20.0, 40.0])
def test_passive_solution_at_other_repose_angles(deg):
    phi = math.radians(deg)
    s = ife_passive_similarity(phi)
    assert s["load"] == pytest.approx(s["c"], rel=1e-10)
    n, m = s["n_inner"], s["sigma_m"]
    for a, b in ((s["sxx"], s["q"]), (s["q"], s["p"])):      # tx = sxx - s sxz, tz = sxz - s szz
        assert a[n - 1] - m * b[n - 1] == pytest.approx(a[n] - m * b[n], abs=1e-10)
    # at 40 degrees the inner region leaves the passive root continuously before the plane
    assert math.isnan(s["sigma_switch"]) == (deg < 30.0)
    assert ife_bounds(phi)["outside"]


def test_passive_refuses_a_bad_angle():
    with pytest.raises(ValueError):
        ife_passive_similarity(-0.1)


def test_plot_script_draws_the_bounds_and_refuses_a_bad_angle(tmp_path):
    import os
    import subprocess
    import sys

    script = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "analysis", "plot_pile.py")
    out = tmp_path / "bounds.png"
    r = subprocess.run([sys.executable, script, "--bounds", "-o", str(out)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == str(out) and os.path.getsize(out) > 20000
    r = subprocess.run([sys.executable, script, "--bounds", "--phi", "95", "-o", str(tmp_path / "x.png")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and "--phi" in r.stderr and not (tmp_path / "x.png").exists()
    # a file that is not BCC at the slip plane at that angle is refused, not drawn under the curves
    from conftest import run_in_process, scene_text

    from mcwave.scene import parse_scene

    osl = tmp_path / "osl.h5"
    run_in_process(parse_scene(scene_text('kind = "pile"\nphi = 30.0\nclosure = "osl"\nmu = -0.5\nslip_plane = true',
                                          lattice="width = 120\ndepth = 40", load="gravity = 1.0",
                                          observables="profile = true", ensemble="realisations = 1",
                                          output=str(osl))))
    r = subprocess.run([sys.executable, script, "--bounds", str(osl), "-o", str(tmp_path / "y.png")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "--bounds draws BCC at the slip plane" in r.stderr, r.stderr
    assert not (tmp_path / "y.png").exists()
