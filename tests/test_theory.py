"""mcwave.theory against limits, series expansions and independent evaluations.

Closed forms are checked against the general Bourret quadrature (docs/physics.md section 6.1), the
quadrature against real-space forms, and the lattice responses against direct iteration."""
import math

import numpy as np
import pytest
from scipy import integrate, special, stats

from mcwave import theory as T

# (vbar2, c0 in cells/layer, ell in sites, tau in layers): small and large A, A ~ 1
PARAMS = [(0.03, 0.5, 1.0, 4.0), (0.03, 0.5, 4.0, 4.0), (0.1, 1.0, 2.0, 1000.0),
          (0.02, 0.7, 3.0, 0.5), (0.05, 0.5, 1.0, 2.0), (0.01, 0.9, 8.0, 30.0),
          (0.03, 1.0, 1.0, 1e6), (0.01, 0.5, 100.0, 1e6), (0.01, 0.05, 32.0, 1e8)]


# ---- noise and homogenisation


def test_vbar2_uniform_is_the_second_moment():
    for eps in (0.1, 0.3, 0.9):
        m2 = integrate.quad(lambda v: v * v / (2 * eps), -eps, eps)[0]
        assert T.vbar2_uniform(eps) == pytest.approx(m2, rel=1e-12)


def test_mean_inverse_uniform_against_quadrature():
    for eps in (1e-3, 0.3, 0.9, 0.999):
        direct = integrate.quad(lambda v: 1 / ((1 + v) * 2 * eps), -eps, eps, epsrel=1e-12)[0]
        assert T.mean_inverse_uniform(eps) == pytest.approx(direct, rel=1e-10)
    assert T.mean_inverse_uniform(0.0) == 1.0


def test_homogenised_small_eps_expansion():
    # <(1+v)^-1> = 1 + e^2/3 + e^4/5 + ..., so c_R/c0 = 1 - e^2/6 - 7 e^4/120 + O(e^6)
    for eps in (0.02, 0.05, 0.1):
        series = 1 - eps**2 / 6 - 7 * eps**4 / 120
        assert abs(T.cR_homogenised(eps) - series) < 0.1 * eps**6


def test_homogenised_agrees_with_frozen_to_second_order_only():
    # the two agree to O(eps^2); their O(eps^4) difference is -(2/45) eps^4
    for eps in (0.01, 0.03, 0.1):
        diff = T.cR_homogenised(eps) - T.cR_frozen(T.vbar2_uniform(eps))
        assert diff / eps**4 == pytest.approx(-2 / 45, rel=5 * eps**2)


def test_homogenised_strong_disorder():
    e = np.array([0.5, 0.9, 0.99, 1 - 1e-9])
    c = T.cR_homogenised(e)
    assert np.all(np.isfinite(c)) and np.all(c > 0) and np.all(np.diff(c) < 0)
    assert T.cR_homogenised(1.0) == 0.0
    assert T.cR_homogenised(0.0) == 1.0
    with pytest.raises(ValueError):
        T.cR_homogenised(1.5)


# ---- closed-form ray speeds


def test_si_and_arctan_ratio_limits():
    small = np.array([1e-4, 1e-3])
    assert np.allclose(1 - T.si_ratio(small), small**2 / 18, rtol=1e-5)
    assert np.allclose(1 - T.arctan_ratio(small), small**2 / 3, rtol=1e-5)
    big = np.array([1e4, 1e6])
    assert np.all(np.abs(T.si_ratio(big) - math.pi / (2 * big)) < 1.01 / big**2)
    assert np.all(np.abs(T.arctan_ratio(big) - math.pi / (2 * big)) < 1.01 / big**2)
    assert T.si_ratio(0.0) == 1.0 and T.arctan_ratio(0.0) == 1.0
    assert T.si_ratio(math.inf) == 0.0 and T.arctan_ratio(math.inf) == 0.0


def test_block_and_exponential_limits():
    vb, c0, ell = 0.04, 0.5, 2.0
    for f in (T.cR_block, T.cR_exponential, T.cR_cells_block, T.cR_cells_exponential):
        assert f(vb, c0, ell, math.inf) == pytest.approx(T.cR_frozen(vb), rel=1e-15)
        assert f(vb, c0, ell, 0.0) == 1.0
        c = f(vb, c0, ell, np.geomspace(0.01, 1e4, 30))
        assert np.all(np.diff(c) < 0)  # longer-lived noise slows the ray more
    # A -> 0: 1 - (c_R/c0)^2 ~ vbar2 A^2/18 (block), vbar2 A^2/3 (exponential)
    tau = 1e-3
    A = T.a_parameter(c0, ell, tau)
    assert 1 - T.cR_block(vb, c0, ell, tau) ** 2 == pytest.approx(vb * A**2 / 18, rel=1e-5)
    assert 1 - T.cR_exponential(vb, c0, ell, tau) ** 2 == pytest.approx(vb * A**2 / 3, rel=1e-5)


def test_a_parameter_units():
    # pi times the cells crossed while the noise stays put: c0 tau / ell = 2 cells
    assert T.a_parameter(0.5, 2.0, 8.0) == pytest.approx(2 * math.pi)


# ---- Bourret quadrature


@pytest.mark.parametrize("vb,c0,ell,tau", PARAMS)
def test_bourret_bandlimited_reproduces_closed_forms(vb, c0, ell, tau):
    s = T.spectrum_bandlimited(vb, ell)
    assert T.cR_bourret(c0, s, T.time_block(tau)) == pytest.approx(T.cR_block(vb, c0, ell, tau), abs=1e-10)
    assert T.cR_bourret(c0, s, T.time_exponential(tau)) == pytest.approx(T.cR_exponential(vb, c0, ell, tau), abs=1e-10)


@pytest.mark.parametrize("vb,c0,ell,tau", PARAMS)
def test_bourret_cells_reproduces_real_space_forms(vb, c0, ell, tau):
    # the sinc^2 spectrum with its oscillatory tail, against the derived real-space results
    s = T.spectrum_cells(vb, ell)
    assert T.cR_bourret(c0, s, T.time_block(tau)) == pytest.approx(T.cR_cells_block(vb, c0, ell, tau), abs=1e-10)
    assert (T.cR_bourret(c0, s, T.time_exponential(tau))
            == pytest.approx(T.cR_cells_exponential(vb, c0, ell, tau), abs=1e-10))


@pytest.mark.parametrize("ell", [1.0, 8.0, 100.0])
def test_bourret_nearly_white_cells(ell):
    # c0 tau = 5e-5 sites: the kernel's feature sits at q ~ 2e4, far out in the sinc^2 tail
    vb, c0, tau = 0.03, 0.05, 0.001
    forms = ((T.time_block, T.cR_cells_block, T.gamma_cells_block),
             (T.time_exponential, T.cR_cells_exponential, T.gamma_cells_exponential))
    for time_corr, cR_ref, gamma_ref in forms:
        s, tc = T.spectrum_cells(vb, ell), time_corr(tau)
        cR = T.cR_bourret(c0, s, tc)
        assert cR == pytest.approx(cR_ref(vb, c0, ell, tau), abs=1e-12)
        assert 1 - cR == pytest.approx(1 - cR_ref(vb, c0, ell, tau), rel=1e-4)
        # Gamma ~ 1e-13 here, at the quadrature's absolute accuracy: a few digits only
        assert T.gamma_bourret(c0, s, tc) == pytest.approx(gamma_ref(vb, c0, ell, tau), rel=1e-3)


@pytest.mark.parametrize("make", [T.spectrum_bandlimited, T.spectrum_cells, T.spectrum_lattice_cells])
def test_bourret_frozen_and_white(make):
    for vb, ell in ((0.03, 1.0), (0.1, 4.0), (0.2, 7.0)):
        s = make(vb, ell)
        assert T.cR_bourret(0.6, s, T.time_frozen()) == pytest.approx(T.cR_frozen(vb), abs=1e-10)
        assert T.cR_bourret(0.6, s, T.time_block(math.inf)) == pytest.approx(T.cR_frozen(vb), abs=1e-10)
        assert T.cR_bourret(0.6, s, T.time_white()) == 1.0
        assert T.cR_bourret(0.6, s, T.time_exponential(1e-12)) == pytest.approx(1.0, abs=1e-10)


def test_lattice_cells_against_real_space_sum():
    # int dq/2pi Shat sin(aq)/(aq) over |q| < pi = sum_d C(d) [Si(pi(a+d)) + Si(pi(a-d))]/(2 pi a),
    # with C(d) = vbar2 (1 - |d|/ell)+ on the integers; the shift is vbar2 minus that
    vb, c0 = 0.05, 0.5
    for ell, tau in ((4, 4.0), (3, 10.0), (6, 2.0)):
        a, d = c0 * tau, np.arange(-ell + 1, ell)
        C = vb * (1 - np.abs(d) / ell)
        mean_C = np.sum(C * (special.sici(math.pi * (a + d))[0]
                             + special.sici(math.pi * (a - d))[0])) / (2 * math.pi * a)
        cR = T.cR_bourret(c0, T.spectrum_lattice_cells(vb, ell), T.time_block(tau))
        assert cR**2 == pytest.approx(1 - (vb - mean_C), abs=1e-10)


def test_lattice_cells_with_one_site_is_bandlimited():
    q = np.linspace(-3.1, 3.1, 41)
    assert np.allclose(T.spectrum_lattice_cells(0.07, 1)(q), T.spectrum_bandlimited(0.07, 1)(q), rtol=1e-13)


def test_cells_spectrum_is_transform_of_triangle():
    vb, ell = 0.08, 3.0
    for q in (0.0, 0.4, 2.1, 7.5):
        ft = 2 * integrate.quad(lambda x: vb * (1 - x / ell) * math.cos(q * x), 0, ell)[0]
        assert T.spectrum_cells(vb, ell)(q) == pytest.approx(ft, rel=1e-10, abs=1e-14)


@pytest.mark.parametrize("tc", [T.time_block(3.0), T.time_exponential(3.0)])
def test_time_kernels_against_numerical_t_integrals(tc):
    c0, tmax = 0.7, 3.0 if tc.kind == "block" else 80.0
    for q in (0.05, 0.6, 2.5):
        b = c0 * q
        K = c0 * q * integrate.quad(lambda t: tc.g(t) * math.sin(b * t), 0, tmax, limit=200)[0]
        M = c0**2 * q * integrate.quad(lambda t: t * tc.g(t) * math.sin(b * t), 0, tmax, limit=200)[0]
        assert T.bourret_speed_kernel(tc, c0, q) == pytest.approx(K, rel=1e-9)
        assert T.bourret_gamma_kernel(tc, c0, q) == pytest.approx(M, rel=1e-9)


# ---- peak broadening


def test_broadening_F_limits():
    assert T.broadening_F(0.0) == 0.0 and T.broadening_F(math.inf) == 1.0
    for A in (1e-3, 1e-2):
        assert T.broadening_F(A) == pytest.approx(4 * A**3 / (3 * math.pi), rel=1e-3)
        assert T.broadening_F_block(A) == pytest.approx(A**3 / (18 * math.pi), rel=1e-3)
    for A in (1e3, 1e5):
        assert 1 - T.broadening_F(A) == pytest.approx(4 / (math.pi * A), rel=1e-3)
    F = T.broadening_F(np.geomspace(1e-3, 1e4, 60))
    assert np.all(np.diff(F) > 0) and np.all((F > 0) & (F < 1))
    assert T.broadening_F_block(1e6) == pytest.approx(1, abs=1e-5)
    assert T.broadening_F(1e300) == 1.0 and T.broadening_F_block(1e300) == 1.0  # no overflow


@pytest.mark.parametrize("vb,c0,ell,tau", PARAMS)
def test_gamma_bourret_reproduces_closed_forms(vb, c0, ell, tau):
    A = T.a_parameter(c0, ell, tau)
    bl, ce = T.spectrum_bandlimited(vb, ell), T.spectrum_cells(vb, ell)
    scale = 0.25 * c0 * vb * ell
    assert (T.gamma_bourret(c0, bl, T.time_exponential(tau))
            == pytest.approx(T.gamma_broadening(vb, c0, ell, A), rel=1e-8))
    assert T.gamma_bourret(c0, bl, T.time_block(tau)) == pytest.approx(scale * T.broadening_F_block(A), rel=1e-8)
    assert (T.gamma_bourret(c0, ce, T.time_exponential(tau))
            == pytest.approx(T.gamma_cells_exponential(vb, c0, ell, tau), rel=1e-8))
    assert T.gamma_bourret(c0, ce, T.time_block(tau)) == pytest.approx(T.gamma_cells_block(vb, c0, ell, tau), rel=1e-8)


def test_gamma_frozen_and_white_limits():
    vb, c0, ell = 0.03, 0.5, 4.0
    frozen = 0.25 * c0 * vb * ell
    for make in (T.spectrum_bandlimited, T.spectrum_cells, T.spectrum_lattice_cells):
        s = make(vb, ell)
        assert T.gamma_bourret(c0, s, T.time_frozen()) == pytest.approx(frozen, rel=1e-13)
        # the delta-function limit is reached continuously from long-lived noise
        assert T.gamma_bourret(c0, s, T.time_exponential(1e5)) == pytest.approx(frozen, rel=1e-4)
        assert T.gamma_bourret(c0, s, T.time_white()) == 0.0
    assert T.gamma_broadening(vb, c0, ell, math.inf) == pytest.approx(frozen)
    assert T.gamma_broadening(vb, c0, ell, 0.0) == 0.0
    assert T.gamma_cells_block(vb, c0, ell, math.inf) == pytest.approx(frozen)
    assert T.gamma_cells_exponential(vb, c0, ell, math.inf) == pytest.approx(frozen)
    assert T.peak_variance_growth(frozen, 200.0) == pytest.approx(400 * frozen)


# ---- correlation and wave equation


def _leapfrog_r1(n, L):
    """Noiseless leapfrog at r = 1 from s = delta, zero initial shear (s[-1] = s[1])."""
    s = np.zeros(L)
    s[L // 2] = 1.0
    lap = lambda u: np.roll(u, 1) - 2 * u + np.roll(u, -1)  # noqa: E731
    prev, cur = None, s
    for _ in range(n):
        nxt = cur + 0.5 * lap(cur) if prev is None else 2 * cur - prev + lap(cur)
        prev, cur = cur, nxt
    return cur


@pytest.mark.parametrize("n,L", [(0, 16), (1, 16), (7, 40), (30, 101), (8, 16)])
def test_wave_noiseless_r1_is_the_leapfrog(n, L):
    assert np.allclose(T.wave_noiseless_r1(n, L), _leapfrog_r1(n, L), atol=1e-14)
    assert T.wave_noiseless_r1(n, L).sum() == pytest.approx(1.0)


def test_correlation_no_disorder_is_autocorrelation_of_response():
    # i.i.d. zero-mean overload of variance s2: C(D) = s2 sum_i G(i) G(i + D)
    n, L, s2 = 9, 64, 2.5
    G = T.wave_noiseless_r1(n, L)
    D = np.arange(-L // 2 + 1, L // 2)
    auto = s2 * np.array([np.dot(G, np.roll(G, -d)) for d in D])
    assert np.allclose(T.correlation_no_disorder(D, s2, 1.0, n), auto, atol=1e-14)
    assert T.side_peak_position(1.0, n) == D[np.argmax(auto * (D > 0))]
    assert T.correlation_no_disorder(0, s2, 1.0, 0) == pytest.approx(s2)


# ---- q-model


def test_qmodel_P_moments():
    m = [integrate.quad(lambda v, k=k: v**k * T.qmodel_P(v), 0, np.inf)[0] for k in range(3)]
    assert m == pytest.approx([1.0, 1.0, 1.5], rel=1e-10)
    assert T.qmodel_P(-0.5) == 0.0


def test_qmodel_mean_against_iteration():
    # per-realisation weight conservation makes the site average exactly j w_g
    rs = np.random.default_rng(11)
    L, w_g, w = 50, 0.3, np.zeros(50)
    for j in range(1, 41):
        qp = rs.random(L)
        w = w_g + np.roll(qp * w, 1) + np.roll((1 - qp) * w, -1)
        assert w.mean() == pytest.approx(T.qmodel_mean(j, w_g), rel=1e-12)


def test_qmodel_beta():
    assert T.qmodel_beta(1.0) == pytest.approx(1.0)
    assert T.qmodel_beta(0.5) == math.inf
    b = T.qmodel_beta(np.array([0.5 + 1e-9, 0.6, 0.8, 0.99]))
    assert b[0] > 1e8 and np.all(np.diff(b) < 0)
    assert T.qmodel_beta(0.75) == pytest.approx(math.log(2) / math.log(1.5))
    with pytest.raises(ValueError):
        T.qmodel_beta(0.4)


@pytest.mark.parametrize("n", [1, 7, 100, 10_000])
def test_qmodel_response_is_the_binomial_walk(n):
    i = np.arange(-n - 3, n + 4)
    G = T.qmodel_response(n, i)
    assert G.sum() == pytest.approx(1.0, abs=1e-10)
    assert np.dot(i, G) == pytest.approx(0.0, abs=1e-9 * n)
    assert np.dot(i * i, G) == pytest.approx(n, rel=1e-10)
    assert np.all(G[(i + n) % 2 == 1] == 0) and np.all(G[np.abs(i) > n] == 0)
    assert np.allclose(G[(i + n) % 2 == 0], stats.binom.pmf((i[(i + n) % 2 == 0] + n) // 2, n, 0.5),
                       rtol=1e-9, atol=1e-300)


def test_qmodel_response_against_averaged_iteration():
    # <G'>(i) = <q+> G(i-1) + <q-> G(i+1) with <q+> = 1/2
    L, n = 81, 30
    G = np.zeros(L)
    G[L // 2] = 1.0
    for _ in range(n):
        G = 0.5 * (np.roll(G, 1) + np.roll(G, -1))
    assert np.allclose(T.qmodel_response(n, np.arange(L) - L // 2), G, atol=1e-15)


# ---- three-leg lattice


@pytest.mark.parametrize("p", [0.0, 0.2, 0.5, 0.9])
@pytest.mark.parametrize("n", [1, 5, 60])
def test_threeleg_pure_response_moments(p, n):
    L = 2 * n + 11
    G = T.threeleg_pure_response(p, n, L)
    i = np.arange(L) - L // 2
    assert G.sum() == pytest.approx(1.0, rel=1e-12)
    assert np.dot(i, G) == pytest.approx(0.0, abs=1e-12)
    assert np.dot(i * i, G) == pytest.approx(T.threeleg_second_moment(p, n), rel=1e-12)


def test_threeleg_second_moment_does_not_depend_on_tan_psi():
    n, L, i = 40, 101, np.arange(101) - 50
    for tan_psi in (0.5, 2.0):
        G = T.threeleg_pure_response(0.3, n, L, tan_psi=tan_psi)
        assert np.dot(i * i, G) == pytest.approx(T.threeleg_second_moment(0.3, n), rel=1e-12)


def test_threeleg_pure_lattice_p0_is_two_deltas():
    G = T.threeleg_pure_response(0.0, 12, 40)
    assert np.allclose(G, T.wave_noiseless_r1(12, 40), atol=1e-14)


def test_threeleg_peaks_at_c0_n_with_variance_pn_over_2():
    # E5: peaks near +-c0 n (c0 in cells/layer: tan psi = 1), weight 1/2, variance ~ p n / 2
    p, n = 0.5, 400
    L = 2 * n + 41
    G = T.threeleg_pure_response(p, n, L)
    i = np.arange(L) - L // 2
    right = i > 0
    w = G[right].sum()
    mean = np.dot(i[right], G[right]) / w
    var = np.dot((i[right] - mean) ** 2, G[right]) / w
    assert w == pytest.approx(0.5, abs=1e-4)
    assert mean == pytest.approx(T.threeleg_c0(p, 1.0) * n, rel=2e-3)
    assert var == pytest.approx(p * n / 2, rel=0.02)


def test_threeleg_c0():
    assert T.threeleg_c0(0.36, 1.0) == pytest.approx(0.8)
    assert T.threeleg_c0(0.36, 2.0) == pytest.approx(1.6)


# ---- validity


def test_localisation_depth_and_second_order_validity():
    assert T.localisation_depth(0.03, 4.0) == pytest.approx(4 / 0.03)
    assert T.localisation_depth(0.03, 4.0, c0=0.5) == pytest.approx(8 / 0.03)
    assert T.second_order_valid(0.3, 4.0, 100.0)
    assert not T.second_order_valid(0.3, 4.0, 200.0)  # deeper than ell / vbar2 = 133
    assert not T.second_order_valid(0.5, 4.0, 1.0)  # vbar2 = 0.083 > 0.05
    assert not T.second_order_valid(1.0, 4.0, 1.0)
    assert T.second_order_valid(0.0, 4.0, 1e9)


def test_in_range_helpers():
    assert T.in_range_cfl(0.5, 0.3) and not T.in_range_cfl(1.0, 0.1) and not T.in_range_cfl(0.5, 1.0)
    assert T.in_range_wraparound(512, 0.5, 200, width=5) and not T.in_range_wraparound(400, 1.0, 200)


def test_invalid_vbar2_is_refused():
    with pytest.raises(ValueError):
        T.cR_frozen(-0.1)
    with pytest.raises(ValueError):
        T.spectrum_cells(1.5, 2.0)


# ---- the leapfrog on the grid (second order, discrete time) and the Bourret mean response


def _leapfrog(s0, n, r, L, v=None):
    """Direct leapfrog s[n+1] = 2 s[n] - s[n-1] + r^2 D2((1+v[n]) s[n]), half first step."""
    lap = lambda u: np.roll(u, 1) - 2 * u + np.roll(u, -1)  # noqa: E731
    prev, cur = None, np.asarray(s0, float)
    out = [cur]
    for k in range(n):
        u = cur * (1 + (v[k] if v is not None else 0.0))
        nxt = cur + 0.5 * r * r * lap(u) if prev is None else 2 * cur - prev + r * r * lap(u)
        prev, cur = cur, nxt
        out.append(cur)
    return np.array(out)


def test_leapfrog_kick_response_is_the_leapfrog():
    r, T_, L = 0.6, 25, 101
    c = L // 2
    kick = np.zeros(L)
    kick[c - 1:c + 2] = (1.0, -2.0, 1.0)
    prev, cur, direct = np.zeros(L), kick, [np.zeros(L), kick]
    lap = lambda u: np.roll(u, 1) - 2 * u + np.roll(u, -1)  # noqa: E731
    for _ in range(T_ - 1):
        prev, cur = cur, 2 * cur - prev + r * r * lap(cur)
        direct.append(cur)
    Q = T.leapfrog_kick_response(r, T_, 6)
    assert np.allclose(Q, np.array(direct)[:, c:c + 7], atol=1e-13)


def test_e10_shift_frozen_tends_to_vbar2_and_white_is_zero():
    # odd ell leaves the grid-scale mode q = pi (zero group velocity) in the spectrum: the
    # per-layer shift then oscillates about vbar2 with an amplitude ~ n^-1/2, which a
    # window of layers averages away; even ell converges fast
    for r, ell in ((0.5, 4), (0.3, 1), (0.9, 7)):
        s = T.e10_shift_lattice(0.04, r, ell, 0, 3000)
        assert T.e10_window(s, 1000, 3000) == pytest.approx(0.04, rel=1e-3)
        if ell % 2 == 0:
            assert s[3000] == pytest.approx(0.04, rel=1e-4)
        assert T.e10_shift_stationary(0.04, r, ell, math.inf) == 0.04
        assert np.all(T.e10_shift_lattice(0.04, r, ell, 1, 50) == 0.0)    # E9
        assert T.e10_shift_stationary(0.04, r, ell, 1) == 0.0


def test_e10_shift_cyclostationary_average_is_the_stationary_one():
    # averaged over whole redraw periods, the engine's fixed redraw layers give (1 - t/tau)
    for tau in (2, 4, 7):
        s = T.e10_shift_lattice(0.03, 0.5, 4, tau, 1000 + 10 * tau)
        assert (T.e10_window(s, 1000, 1000 + 10 * tau)
                == pytest.approx(T.e10_shift_stationary(0.03, 0.5, 4, tau), rel=1e-10))
    assert T.e10_shift_stationary(1.0, 0.5, 4, 2) == pytest.approx(1 / 16)   # r^2 (1/2) (2 - 2 C(1))


def test_e10_shift_continuum_limit_is_the_cells_formula():
    # r -> 0 and ell -> inf at fixed B = r tau / ell: the continuum cells result B/2 (B <= 1)
    vb, B = 0.03, 0.5
    errs = []
    for r, ell in ((0.5, 4), (0.25, 8), (0.125, 16), (0.0625, 32)):
        tau = int(B * ell / r)
        errs.append(abs(T.e10_shift_stationary(vb, r, ell, tau) / vb - 0.5 * B))
    assert errs[-1] < 1e-3 and np.all(np.diff(errs) < 0)
    # not the continuum-time formula on the lattice spectrum, which uses omega = c0 q
    c = 1 - T.cR_bourret(0.0625, T.spectrum_lattice_cells(vb, 4), T.time_block(32)) ** 2
    assert T.e10_shift_stationary(vb, 0.0625, 4, 32) == pytest.approx(c, rel=0.1)
    assert abs(T.e10_shift_stationary(vb, 0.0625, 4, 32) / c - 1) > 0.03


def test_e10_shift_is_second_order_of_the_leapfrog():
    # brute force: <sum v s>/F at second order is the v-quadratic part of the identity,
    # checked on explicit noise realisations by expanding in a small amplitude
    rs = np.random.default_rng(3)
    L, r, ell, tau, n, R = 64, 0.5, 4, 3, 12, 4000
    s0 = np.zeros(L)
    s0[L // 2 - 3:L // 2 + 3] = 1 / 6
    acc = np.zeros(n + 1)
    a = 1e-3
    for _ in range(R):
        cells = rs.uniform(-1, 1, size=(n // tau + 2, L // ell))
        v = np.stack([np.repeat(cells[k // tau], ell) for k in range(n + 1)])
        off = rs.integers(ell)     # random cell offset: the stationary cells of the theory
        v = np.roll(v, off, axis=1)
        sp, sm = _leapfrog(s0, n, r, L, a * v), _leapfrog(s0, n, r, L, -a * v)
        # sum v s is odd in v at first order; its quadratic part is (f(a) + f(-a))/2 / a^2 ...
        fp = (a * v * sp).sum(axis=1)
        fm = (-a * v * sm).sum(axis=1)
        acc += 0.5 * (fp + fm) / a**2
    mean = acc / R                 # = <sum v s2-term> per unit vbar2 * 3 (v ~ U[-1, 1])
    pred = -T.e10_shift_lattice(1.0 / 3.0, r, ell, tau, n)
    assert np.allclose(mean[1:], pred[1:], atol=0.05 * np.abs(pred).max())


def test_bourret_noiseless_is_the_leapfrog():
    L, r = 96, 0.5
    x = np.arange(L) - L // 2
    load = np.exp(-0.5 * (x / 3.0) ** 2)
    G = T.bourret_mean_response(r, load, [0, 1, 7, 30])
    direct = _leapfrog(load, 30, r, L)
    assert np.allclose(G, direct[[0, 1, 7, 30]], atol=1e-13)


@pytest.mark.parametrize("tau", [0, 1, 3])
@pytest.mark.parametrize("cells", ["random", "fixed"])
def test_bourret_conserves_and_gives_the_e10_shift(tau, cells):
    L, r, ell, vb = 256, 0.5, 4, 0.03
    x = np.arange(L) - L // 2
    load = np.exp(-0.5 * (x / 12.0) ** 2)
    load /= load.sum()
    G = T.bourret_mean_response(r, load, [40, 41, 80, 81], vb, ell, tau, cells=cells)
    assert np.allclose(G.sum(axis=1), 1.0, atol=1e-12)
    M2 = (G * x**2).sum(axis=1)
    shift = 1 - ((M2[3] - M2[2]) - (M2[1] - M2[0])) / (2 * r * r * 40)
    # random offset: exactly the k = 0 theory; engine cells: the same for a load >> ell
    ref = T.e10_window(T.e10_shift_lattice(vb, r, ell, tau, 81), 40, 80)
    assert shift == pytest.approx(ref, abs=1e-9 if cells == "random" else 2e-5)


def test_bourret_fixed_cells_with_one_site_cells_is_the_random_one():
    L, r = 128, 0.5
    load = np.zeros(L)
    load[L // 2] = 1.0
    a = T.bourret_mean_response(r, load, [20, 50], 0.02, 1, 0)
    b = T.bourret_mean_response(r, load, [20, 50], 0.02, 1, 0, cells="fixed")
    assert np.allclose(a, b, atol=1e-13)
    with pytest.raises(ValueError):
        T.bourret_mean_response(r, load, [5], 0.02, 2, 0, cells="sometimes")


def test_bourret_frozen_peak_shift_is_the_second_order_speed():
    # a load much wider than the cells moves at c0 sqrt(1 - vbar2) (k -> 0, frozen)
    L, r, vb = 2048, 0.5, 0.02
    x = np.arange(L) - L // 2
    load = np.exp(-0.5 * (x / 24.0) ** 2)
    G = T.bourret_mean_response(r, load / load.sum(), [600], vb, 1, 0)[0]
    G0 = T.bourret_mean_response(r, load / load.sum(), [600])[0]
    right = x > 0
    pos = np.dot(x[right], G[right]) / G[right].sum()
    pos0 = np.dot(x[right], G0[right]) / G0[right].sum()
    assert pos / pos0 == pytest.approx(T.cR_frozen(vb), rel=1e-3)


# ---- q-model two-point function


def test_qmodel_two_point_first_layers_by_hand():
    qv = 1 / 12
    W = T.qmodel_two_point(2, 16, qv)
    assert np.allclose(W[1], 1.0)
    assert W[2][0] == pytest.approx(4 + 2 * qv)
    assert W[2][2] == pytest.approx(4 - qv) and W[2][-2] == pytest.approx(4 - qv)
    assert W[2][1] == pytest.approx(4.0) and W[2][4] == pytest.approx(4.0)


def test_qmodel_two_point_conservation_and_sublattices():
    W = T.qmodel_two_point(60, 40, 0.05)
    j = np.arange(61)
    assert np.allclose(W.mean(axis=1), j**2, rtol=1e-12)   # sum_d W(d) = L m^2
    assert np.allclose(W[:, 1::2], (j**2)[:, None], rtol=1e-12)   # odd d: independent sublattices


def test_qmodel_two_point_against_simulation():
    rs = np.random.default_rng(5)
    L, J, R = 24, 30, 40000
    w = np.zeros((R, L))
    for _ in range(J):
        q = rs.random((R, L))
        w = 1.0 + np.roll(q * w, 1, axis=1) + np.roll((1 - q) * w, -1, axis=1)
    est = np.array([(w * np.roll(w, -d, axis=1)).mean() for d in range(L)])
    err = np.array([(w * np.roll(w, -d, axis=1)).mean(axis=1).std() / np.sqrt(R) for d in range(L)])
    W = T.qmodel_two_point(J, L)[J]
    assert np.all(np.abs(est - W) < 5 * err + 1e-9)


def test_qmodel_v2_tends_to_E1_like_inverse_sqrt():
    d = [1.5 - T.qmodel_v2(j, 8192) for j in (400, 1600, 6400)]
    assert 0.02 < d[0] < 0.07
    assert d[1] / d[0] == pytest.approx(0.5, abs=0.03) and d[2] / d[1] == pytest.approx(0.5, abs=0.03)
    assert T.qmodel_v2(6400, 8192) < 1.5


def test_qmodel_correlation_without_gravity():
    # zero-mean overload of variance s2: sum_d C(d) = 0 for every depth (the total is conserved)
    s2, L = 0.25, 64
    init = np.zeros(L)
    init[0] = s2
    W = T.qmodel_two_point(40, L, 1 / 12, w_g=0.0, initial=init)
    assert np.allclose(W.sum(axis=1), s2, atol=1e-12)     # sum_d <y_i y_{i+d}> = <y_i sum y> = s2
    assert W[40][0] > 0 and W[40][0] < s2
