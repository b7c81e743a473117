"""General disorder distributions (docs/physics.md section 9.5): the quantile tables'
draws against the exact distributions, their moments, kernel = twin to the bit, E6 for
every p distribution and the q-model's exact <v^2> for non-uniform q+."""
import numpy as np
import pytest
from conftest import run_in_process, scene_text
from scipy import stats
from scipy.special import betainc

from mcwave import reference, rng
from mcwave.models import qmodel, threeleg
from mcwave.models.base import medium_draw
from mcwave.scene import parse_scene
from mcwave.schema import TABLE_NODES, Dist

BIMODAL = Dist("bimodal", 0.0, 1.0, (0.0, 1.0), (0.5, 0.5))
DISCRETE = Dist("discrete", 0.1, 0.9, (0.1, 0.5, 0.9), (0.2, 0.3, 0.5))
BETA = Dist("beta", 0.0, 1.0, (2.0, 5.0))
BETA_Q = Dist("beta", 0.1, 0.9, (0.5, 0.5))          # U-shaped, infinite density at both ends
DISTS = {"bimodal": BIMODAL, "discrete": DISCRETE, "beta": BETA, "beta_q": BETA_Q}
KEY = rng.stream_key(21, rng.STREAM_MEDIUM)


def kernel_draws(d, L=64, B=4096, layer=3):
    """p of one layer as the three-leg kernel draws it (its _draw_p)."""
    P = np.empty((L, B))
    threeleg._draw_p(P, threeleg.Medium(KEY, *medium_draw(d)), layer, 5)
    return P.ravel()


def exact_cdf(d, x):
    if d.kind == "beta":
        return betainc(*d.values, (x - d.a) / (d.b - d.a))
    return np.array([sum(w for v, w in zip(d.values, d.weights) if v <= xi) for xi in np.atleast_1d(x)])


@pytest.mark.parametrize("name", list(DISTS))
def test_kernel_draws_follow_the_exact_distribution(name):
    """chi^2 of 2^18 kernel draws in bins of equal exact probability (beta) or on the values
    (discrete) against the exact distribution: p-value above 1e-4 (seeded, so it cannot
    flake; a table off by one node, a wrong cut or a swapped value fails by far)."""
    d = DISTS[name]
    x = kernel_draws(d)
    if d.kind == "beta":
        edges = d.a + (d.b - d.a) * stats.beta.ppf(np.linspace(0, 1, 41), *d.values)
        counts = np.histogram(x, edges)[0]
        expected = np.full(40, x.size / 40)
    else:
        assert set(np.unique(x)) <= set(d.values)
        counts = np.array([(x == v).sum() for v in d.values])
        expected = x.size * np.asarray(d.weights)
    chi2 = ((counts - expected) ** 2 / expected).sum()
    assert stats.chi2.sf(chi2, len(counts) - 1) > 1e-4, (chi2, counts)


@pytest.mark.parametrize("name", list(DISTS))
def test_sampled_moments_are_within_the_stated_cdf_error_of_the_nominal(name):
    """The moments the theory uses are the table's; |<v> - nominal| <= (hi - lo) sup|F_s - F|
    (integrate F_s - F over the support), with sup|F_s - F| <= 1/TABLE_NODES; and the sample
    mean of the kernel's draws agrees with the table's mean within 5 standard errors."""
    d = DISTS[name]
    assert d.cdf_error() <= 1.0 / TABLE_NODES
    assert abs(d.mean - d.nominal_mean) <= (d.b - d.a) * d.cdf_error() + 1e-15
    assert abs(d.variance - d.nominal_variance) <= 2 * (d.b - d.a) ** 2 * d.cdf_error() + 1e-15
    x = kernel_draws(d, B=1024)
    assert abs(x.mean() - d.mean) < 5 * np.sqrt(d.variance / x.size)
    if d.kind != "beta":     # a discrete table's moments are exact sums over the cut widths
        p = np.diff(np.concatenate([[0.0], d.table[1], [2.0**32]])) / 2.0**32
        assert np.allclose(p, d.weights, atol=2.0**-32)


def test_linear_table_matches_the_exact_quantile_at_its_nodes():
    """x at a node's u = (x + 1/2) 2^-32 maps onto the exact quantile there (to round-off);
    the table ends are the support's ends."""
    for d in (BETA, BETA_Q):
        j = np.array([1, 1000, TABLE_NODES // 2, TABLE_NODES - 7])
        x = j * 2.0**32 / TABLE_NODES - 0.5
        got = rng.quantile_np(x, *d.table)
        np.testing.assert_allclose(exact_cdf(d, got), j / TABLE_NODES, atol=1e-12)
        assert d.table[2][0] == d.a and d.table[2][-1] == d.b


@pytest.mark.parametrize("name", list(DISTS))
@pytest.mark.parametrize("K", [1, 2])
def test_kernels_equal_twins_to_the_bit(name, K):
    """three-leg (advance and tensile_levels) and q-model kernels against their numpy twins
    for the tabled kinds, one and two channels, an odd width."""
    d = DISTS[name]
    rs = np.random.default_rng(3)
    L, B = 11, 6
    g = np.array([0.7, 0.0])[:K]
    m = threeleg.Medium(KEY, *medium_draw(d))
    F, X = rs.random((K, L, B)), rs.normal(0, 0.3, (K, L, B))
    a = (F.copy(), X.copy(), np.zeros((max(L, 5), B)), np.zeros((5, B)))
    b = (F.copy(), X.copy(), np.zeros((max(L, 5), B)), None)
    threeleg.advance(a, g, m, 7, 2, 9)
    reference.threeleg.advance(b, g, m, 7, 2, 9)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    cuts = np.array([0.05, 0.2])
    assert np.array_equal(threeleg.tensile_levels(a[0][0], a[1][0], m, 7, 9, 2, 9, cuts),
                          reference.threeleg.tensile_levels(a[0][0], a[1][0], m, 7, 9, 2, 9, cuts))
    mq = qmodel.Medium(KEY, *medium_draw(d))
    W = rs.exponential(size=(K, L, B))
    a = (W.copy(), np.zeros((max(L, 5), B)), np.zeros((5, B)))
    b = (W.copy(), np.zeros((max(L, 5), B)), None)
    qmodel.advance(a, g, mq, 7, 2, 9)
    reference.qmodel.advance(b, g, mq, 7, 2, 9)
    assert np.array_equal(a[0], b[0])


P_TABLES = {
    "bimodal": 'p = {dist = "bimodal", values = [0.0, 1.0]}',
    "beta": 'p = {dist = "beta", a = 2.0, b = 5.0, lo = 0.0, hi = 1.0}',
    "discrete": 'p = {dist = "discrete", values = [0.1, 0.5, 0.9], probabilities = [0.2, 0.3, 0.5]}',
}


@pytest.mark.parametrize("name", list(P_TABLES))
def test_E6_mean_response_is_pure_lattice_at_mean_p(tmp_path, name):
    """<G> over i.i.d. p of every tabled kind equals the pure lattice at the sampled <p>
    (E6: linear in the emitter's p) within 5 standard errors at every site, with <z^2> ~ 1."""
    scene = parse_scene(scene_text(f'kind = "threeleg"\n{P_TABLES[name]}', lattice="width = 128\ndepth = 40",
                                   observables="depths = [20, 40]\nresponse = true",
                                   ensemble="realisations = 1536\nblock = 96\nseed = 12",
                                   output=str(tmp_path / "e6.h5")))
    p = scene.model.p.mean
    _, _, sections = run_in_process(scene)
    q = sections[0].quantities
    z = []
    for di, n in enumerate([20, 40]):
        F, X = np.zeros((1, 128, 1)), np.zeros((1, 128, 1))
        F[0, 64] = 1.0
        reference.threeleg.advance((F, X, np.empty((128, 1)), None), np.zeros(1), threeleg.Medium(0, p, p), 0, 0, n)
        mean, err = q["G"].data[di], q["G"].stderr[di]
        ok = err > 1e-6
        z.append((mean[ok] - F[0, ok, 0]) / err[ok])
    z = np.concatenate(z)
    assert np.abs(z).max() < 5.0, np.abs(z).max()
    assert 0.5 < (z**2).mean() < 1.6, (z**2).mean()


@pytest.mark.parametrize("q", ['{dist = "bimodal", values = [0.2, 0.8]}',
                               '{dist = "beta", a = 0.5, b = 0.5, lo = 0.1, hi = 0.9}'])
def test_qmodel_v2_of_non_uniform_q_matches_the_exact_recursion(tmp_path, q):
    """histogram/v2 under gravity for a bimodal and a U-shaped beta q+ (both <q+> = 1/2)
    equals the exact two-point recursion with the sampled variance of q+ (only <q+^2> enters,
    docs/physics.md 9.3), within 3 standard errors; and differs from the recursion with
    the variance of U[0, 1] by more than 5 (so the variance is what the test sees)."""
    from mcwave import theory

    s = parse_scene(scene_text(f'kind = "qmodel"\nq = {q}', lattice="width = 128\ndepth = 80",
                               load="gravity = 1.0", observables="depths = [20, 80]\nhistogram = true",
                               ensemble="realisations = 512\nblock = 32\nseed = 8",
                               output=str(tmp_path / "v2.h5")))
    _, _, sections = run_in_process(s)
    sec = {x.name: x for x in sections}["histogram"]
    v2, err = sec.quantities["v2"].data, sec.quantities["v2"].stderr
    var = s.model.q.variance
    W = theory.qmodel_two_point(80, 128, var, w_g=1.0)
    exact = np.array([W[n][0] / n**2 for n in (20, 80)])
    assert np.all(np.abs(v2 - exact) < 3 * err), (v2, exact, err)
    np.testing.assert_allclose(sec.quantities["v2_exact"].data, exact, rtol=1e-12)
    W12 = theory.qmodel_two_point(80, 128, 1.0 / 12.0, w_g=1.0)
    assert np.any(np.abs(v2 - np.array([W12[n][0] / n**2 for n in (20, 80)])) > 5 * err)


# ---- the wave equation's noise: truncated gaussian and telegraph (bimodal / discrete) v

GAUSS = Dist("gaussian", -0.7, 0.7, (0.3,))
TELEGRAPH = Dist("bimodal", -0.3, 0.3, (-0.3, 0.3), (0.5, 0.5))


def test_truncated_gaussian_draws_follow_the_exact_distribution():
    """chi^2 of 2^18 draws of the wave kernel's table against the truncated normal's exact
    CDF in 40 bins of equal probability (p-value above 1e-4), none beyond |v| < 1 - margin;
    the sampled <v^2> is within 2 vmax^2 sup|F_s - F| of the truncated normal's."""
    kind, cut, val = medium_draw(GAUSS)[2:]
    A = np.empty((64, 4096))
    rng.fill_dist(A, KEY, 2, 0, 9, 0.0, 0.0, kind, cut, 1.0 + val)
    v = A.ravel() - 1.0
    assert np.abs(v).max() <= 0.7 + 1e-15
    tn = stats.truncnorm(-0.7 / 0.3, 0.7 / 0.3, scale=0.3)
    counts = np.histogram(v, tn.ppf(np.linspace(0, 1, 41)))[0]
    chi2 = ((counts - v.size / 40) ** 2 / (v.size / 40)).sum()
    assert stats.chi2.sf(chi2, 39) > 1e-4, chi2
    assert abs(GAUSS.moment(2) - tn.var()) <= 2 * 0.7**2 * GAUSS.cdf_error()
    assert abs(GAUSS.nominal_variance - tn.var()) < 1e-14


@pytest.mark.parametrize("d", [GAUSS, TELEGRAPH], ids=["gaussian", "telegraph"])
@pytest.mark.parametrize("L, K, ell, tau", [(9, 1, 1, 1), (8, 2, 2, 3), (9, 1, 3, 0)])
def test_wave_kernel_equals_twin_for_tabled_noise(d, L, K, ell, tau):
    """White noise on single sites (which skips the fused uniform sweep), block and frozen
    noise, one and two channels: kernel and numpy twin to the bit, and A ends holding the
    table's 1 + v (both values of a telegraph noise)."""
    from mcwave.models import wave

    kind, cut, val = medium_draw(d)[2:]
    m = wave.Medium(KEY, 0.36, d.b, ell, tau, kind, cut, 1.0 + val)
    rs = np.random.default_rng(4)
    B = 5
    P = rs.random((K, L, B))
    a = (P.copy(), np.zeros((K, L, B)), np.ones((L // ell, B)), np.ones((3, B)), np.ones((2, B)))
    b = (P.copy(), np.zeros((K, L, B)), np.ones((L // ell, B)), None, None)
    g = np.array([0.3, 0.0])[:K]
    wave.advance(a, g, m, 5, 0, 7)
    reference.wave.advance(b, g, m, 5, 0, 7)
    assert all(np.array_equal(x, y) for x, y in zip(a[:3], b[:3]))
    if d is TELEGRAPH:
        assert set(np.unique(a[2])) == set(1.0 + np.asarray(d.values))


def wave_run(tmp_path, noise, depths, realisations, seed):
    s = parse_scene(scene_text(f'kind = "wave"\ncourant = 0.5\nnoise = {noise}',
                               lattice=f"width = 512\ndepth = {depths[-1]}",
                               load="point = 1.0\npoint_width = 16.0",
                               observables=f"depths = {depths}\nresponse = true",
                               ensemble=f"realisations = {realisations}\nblock = 64\nseed = {seed}",
                               output=str(tmp_path / "w.h5")))
    _, _, sections = run_in_process(s)
    resp = {x.name: x for x in sections}["response"]
    return s, resp, resp.quantities["c_R"].data[()], resp.quantities["c_R"].stderr[()]


def test_block_gaussian_noise_c_R_is_second_order_with_the_sampled_variance(tmp_path):
    """Block noise (ell = 4, tau = 4) with a truncated gaussian v: c_R on the headline window
    agrees with second order on the grid evaluated with the table's <v^2> within 3 standard
    errors (the row is in range), and the row's value is that prediction; a uniform noise of
    the same half-width (vmax) would predict a different speed by more than 3 errors."""
    from mcwave import theory

    s, resp, c, se = wave_run(tmp_path, '{dist = "gaussian", sigma = 0.15, margin = 0.3, ell = 4, tau = 4}',
                              [60, 120, 240], 1024, 41)
    a, b = resp.attrs["c_R_window"]
    second = theory.rays.second_order_window(s.model.v, 0.5, 4, 4, a, b)
    assert second == pytest.approx(theory.rays.second_order_window(
        math_sqrt3(s.model.v.moment(2)), 0.5, 4, 4, a, b), rel=1e-12)
    row = next(r for r in resp.rows if r.label.startswith("c_R theory: second order"))
    assert row.value == pytest.approx(second)
    assert abs(c - second) < 3 * se, (c, second, se)
    assert abs(c - theory.rays.second_order_window(0.7, 0.5, 4, 4, a, b)) > 3 * se


def math_sqrt3(vbar2):
    """The uniform half-width of <v^2> = vbar2 (eps^2 / 3 = vbar2)."""
    return float(np.sqrt(3.0 * vbar2))


def test_frozen_telegraph_noise_c_R_is_the_homogenised_speed(tmp_path):
    """Frozen telegraph noise v = +-0.3 on cells of 8: c_R agrees with the exact homogenised
    speed <(1 + v)^-1>^(-1/2) = sqrt(0.91) of the two values within 3 standard errors, the
    row states it, and E9 holds for the same noise redrawn every layer (c_R = c0)."""
    s, resp, c, se = wave_run(tmp_path, '{dist = "bimodal", values = [-0.3, 0.3], ell = 8, tau = "frozen"}',
                              [80, 160, 240], 1024, 42)
    hom = np.sqrt(1 - 0.09)
    row = next(r for r in resp.rows if r.label.startswith("c_R theory: homogenised"))
    assert row.value == pytest.approx(hom, rel=1e-12)
    assert abs(c - hom) < 3 * se, (c, hom, se)
    s, resp, c, se = wave_run(tmp_path, '{dist = "bimodal", values = [-0.3, 0.3], ell = 1, tau = 1}',
                              [50, 100], 1024, 43)
    assert abs(c - 1.0) < 3 * se, (c, se)


def test_file_attributes_name_the_scene_keys_of_the_tabled_laws():
    """A gaussian noise's sigma and margin and a beta's shapes are stored as the scene wrote
    them, beside the sampled moments."""
    from mcwave.store import scene_attrs

    wave = parse_scene(scene_text('kind = "wave"\ncourant = 0.5\nnoise = {dist = "gaussian", sigma = 0.3, '
                                  'margin = 0.25, ell = 2, tau = 4}'))
    a = scene_attrs(wave)
    assert a["model_noise_dist"] == "gaussian" and a["model_noise_sigma"] == 0.3
    assert a["model_noise_margin"] == pytest.approx(0.25, abs=1e-15) and a["model_noise_vmax"] == 0.75
    tl = parse_scene(scene_text('kind = "threeleg"\np = {dist = "beta", a = 2.0, b = 5.0, lo = 0.0, hi = 1.0}'))
    b = scene_attrs(tl)
    assert (b["model_p_a"], b["model_p_b"], b["model_p_lo"], b["model_p_hi"]) == (2.0, 5.0, 0.0, 1.0)
