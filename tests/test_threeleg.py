"""Random three-leg lattice: the exact results E5, E6, E7 of docs/physics.md, plus the
tensile-leg count of section 3.5 (the kernels against their numpy twins: test_twins.py)."""
import numpy as np
import pytest
from conftest import run_in_process, scene_text

from mcwave import reference, rng
from mcwave.models import threeleg
from mcwave.peaks import ray_speed, two_peaks
from mcwave.scene import parse_scene


def kernel(L, B, K, n, p_lo, p_hi, gravity, tops, seed=3, rid0=0, tan_psi=1.0):
    key = rng.stream_key(seed, rng.STREAM_MEDIUM)
    F = np.zeros((K, L, B))
    X = np.zeros((K, L, B))
    for k in range(K):
        F[k] = tops[k]
    threeleg.advance((F, X, np.empty((max(L, 5), B)), np.empty((5, B))), np.asarray(gravity, float),
                     threeleg.Medium(key, p_lo, p_hi), rid0, 0, n)
    return F, X * tan_psi, key


def pure_lattice(L, n, p=0.5):
    """Ft of the pure lattice after n layers under a unit point load (the numpy twin)."""
    F, X = np.zeros((1, L, 1)), np.zeros((1, L, 1))
    F[0, L // 2] = 1.0
    reference.threeleg.advance((F, X, np.empty((L, 1)), None), np.zeros(1), threeleg.Medium(0, p, p), 0, 0, n)
    return F[0, :, 0]


def test_segments_equal_one_pass():
    """Advancing 0 -> 10 -> 25 gives the same numbers as 0 -> 25."""
    L, B = 40, 5
    key = rng.stream_key(1, 0)
    a = [np.zeros((1, L, B)) for _ in range(2)]
    b = [np.zeros((1, L, B)) for _ in range(2)]
    a[0][0, L // 2] = b[0][0, L // 2] = 1.0
    P, buf = np.empty((L, B)), np.empty((5, B))
    g, m = np.array([0.3]), threeleg.Medium(key, 0.0, 1.0)
    threeleg.advance((*a, P, buf), g, m, 0, 0, 25)
    threeleg.advance((*b, P, buf), g, m, 0, 0, 10)
    threeleg.advance((*b, P, buf), g, m, 0, 10, 25)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_E7_conservation_per_realisation():
    """sum_i Ft = load + w0 L n for every realisation and depth, to round-off."""
    L, B, w0 = 96, 9, 0.8
    rs = np.random.default_rng(1)
    top = rs.exponential(size=(L, B))
    for n in (1, 17, 60):
        F, _, _ = kernel(L, B, 1, n, 0.0, 1.0, [w0], [top])
        expect = top.sum(axis=0) + w0 * L * n
        np.testing.assert_allclose(F[0].sum(axis=0), expect, rtol=1e-12)


@pytest.mark.parametrize("p", [0.0, 0.3, 0.75, 1.0])
def test_E5_pure_lattice_second_moment(p):
    L, n = 256, 100
    top = np.zeros((L, 1))
    top[L // 2] = 1.0
    F, _, _ = kernel(L, 1, 1, n, p, p, [0.0], [top])
    i = np.arange(L) - L // 2
    G = F[0, :, 0]
    assert abs(G.sum() - 1.0) < 1e-12
    assert abs((i * G).sum()) < 1e-10
    assert abs((i * i * G).sum() - (1.0 - p) * n * n) < 1e-9 * n * n


def test_E5_pure_lattice_two_peaks():
    """Pure lattice: two peaks of weight 1/2 near x = +-c0 n, variance ~ p n / 2."""
    L, n, p = 512, 200, 0.5
    top = np.zeros((L, 1))
    top[L // 2] = 1.0
    G = kernel(L, 1, 1, n, p, p, [0.0], [top])[0][0, :, 0]
    xr, xl, wr, wl = two_peaks(G, L // 2)
    c0 = np.sqrt(1 - p)
    assert abs(xr - c0 * n) < 1.0 and abs(xl + c0 * n) < 1.0
    assert abs(G[L // 2 + 1:].sum() - 0.5) < 0.01
    assert abs(wr**2 / (p * n / 2) - 1) < 0.1


def test_tensile_legs_zero_for_pure_rays():
    """p = 0 sends all force along the two rays: no leg is ever tensile."""
    L, B, n = 64, 2, 20
    top = np.zeros((L, B))
    top[L // 2] = 1.0
    F, Fx, key = kernel(L, B, 1, n, 0.0, 0.0, [0.0], [top])
    assert (threeleg.tensile_levels(F[0], Fx[0], threeleg.Medium(key, 0.0, 0.0), 0, n, 0, L, np.zeros(0)) == 0).all()


DEPTHS = [20, 40, 60, 80]


def e6_scene(tmp_path, p_hi=1.0, tan_psi=1.0):
    text = scene_text(f'kind = "threeleg"\ntan_psi = {tan_psi}\np = {{dist = "uniform", lo = 0.0, hi = {p_hi}}}',
                      lattice="width = 192\ndepth = 80",
                      observables=f"depths = {DEPTHS}\nresponse = true",
                      ensemble="realisations = 3072\nblock = 96\nseed = 11",
                      output=str(tmp_path / "e6.h5"))
    return parse_scene(text)


def test_E6_mean_response_is_pure_lattice_at_mean_p(tmp_path):
    """<G> over i.i.d. random p equals the pure lattice at <p>, within error bars."""
    scene = e6_scene(tmp_path)
    _, _, sections = run_in_process(scene)
    q = sections[0].quantities
    L = scene.lattice.width
    z = []
    for di, n in enumerate(DEPTHS):
        pure = pure_lattice(L, n)
        mean, err = q["G"].data[di], q["G"].stderr[di]
        ok = err > 1e-6
        z.append((mean[ok] - pure[ok]) / err[ok])
    z = np.concatenate(z)
    assert np.abs(z).max() < 5.0
    # <z^2> = 1 if the error bars are right (not merely large). Neighbouring sites are
    # strongly correlated, so its spread over seeds is ~0.07 (measured over 6 seeds):
    # the window is about 4 of those.
    chi2 = (z**2).mean()
    assert 0.7 < chi2 < 1.3, chi2


def test_E6_ray_speed_equals_bare_c0(tmp_path):
    """c_R (second moments) equals c0(<p>) = sqrt(1 - <p>) tan(psi) exactly in expectation;
    the peak speed of the disordered lattice equals the pure lattice's (same estimator),
    which is within 2e-3 of c0 at these depths; the jackknife errors cover both."""
    tan_psi = 0.8
    scene = e6_scene(tmp_path, tan_psi=tan_psi)
    _, _, sections = run_in_process(scene)
    q = sections[0].quantities
    L = scene.lattice.width
    half = []
    for n in DEPTHS:
        pure = pure_lattice(L, n)
        xr, xl, _, _ = two_peaks(pure, L // 2)
        half.append(0.5 * (xr - xl) * tan_psi)
    c_pure = ray_speed(np.array(DEPTHS, float), half)
    c0 = np.sqrt(0.5) * tan_psi
    assert abs(c_pure / c0 - 1) < 2e-3
    c, err = q["c_R"].data[()], q["c_R"].stderr[()]
    assert 0 < err < 1e-3 * c0
    assert abs(c - c0) < 3 * err
    ps, ps_err = q["peak_speed"].data[()], q["peak_speed"].stderr[()]
    assert abs(ps - c_pure) < 3 * ps_err
    assert q["peak_speed_clean"].data[()] == pytest.approx(c_pure, rel=1e-9)
    assert q["c0"].data[()] == pytest.approx(c0)
