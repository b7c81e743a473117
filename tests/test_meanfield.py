"""The q-model on its mean-field tree (docs/physics.md section 2.5) and the local tail exponent
(tails.local_exponent): exact <v^2> at finite depth and width, conservation, and the local
exponent of an exact stretched-exponential sample (the kernel against its numpy twin:
test_twins.py)."""
import numpy as np
import pytest
from conftest import run_in_process, scene_text

from mcwave import tails, theory
from mcwave.scene import parse_scene

K = 4.5     # standard errors allowed (seeded runs: they cannot flake)


def mean_field_scene(q="{dist = \"uniform\", lo = 0.2, hi = 0.8}", width=48, depth=30, load="gravity = 1.0",
                     realisations=1024, seed=9):
    return parse_scene(scene_text(f'kind = "qmodel"\nq = {q}\nmean_field = true',
                                  lattice=f"width = {width}\ndepth = {depth}", load=load,
                                  observables="depths = [1, 2, 5, 30]\n"
                                              "histogram = {bins = 40, range = [0.0, 4.0], tail = [1.2, 4.0]}",
                                  ensemble=f"realisations = {realisations}\nblock = 64\nseed = {seed}"), "s.toml")


@pytest.mark.parametrize("q,load", [("{dist = \"uniform\", lo = 0.2, hi = 0.8}", "gravity = 1.0"),
                                    ("{dist = \"uniform\", lo = 0.0, hi = 0.7}",
                                     "gravity = 0.5\noverload = {dist = \"exponential\", mean = 2.0}")],
                         ids=["bounded", "biased q, random overload"])
def test_v2_against_the_exact_mean_field_recursion(q, load):
    """<v^2> of the simulation at every recorded depth within K s.e. of theory.mean_field_v2 at
    the same width (the 1/(2L - 1) chance that both half-edges come from one grain included),
    and the mean-field value differs from the lattice's exact one (the test can tell them apart)."""
    plan, result, sections = run_in_process(mean_field_scene(q=q, load=load))
    h = {s.name: s for s in sections}["histogram"].quantities
    exact = plan.model.exact_v2(plan.depths)
    se = h["v2"].stderr
    np.testing.assert_allclose(h["v2"].data[se == 0], exact[se == 0], rtol=1e-12)   # depth 1 under gravity alone
    z = (h["v2"].data[se > 0] - exact[se > 0]) / se[se > 0]
    assert z.size >= 3 and np.all(np.abs(z) < K), z
    np.testing.assert_allclose(h["v2_exact"].data, exact)
    if "overload" not in load:
        lattice = theory.qmodel_two_point(30, 48, plan.scene.model.q.variance)[30, 0] / 30.0**2
        assert abs(lattice - exact[-1]) > 10 * h["v2"].stderr[-1]


def test_conservation_per_realisation():
    """E7 holds on the tree: every layer passes on exactly what it carries (two half-edges of
    every grain, two per receiving grain)."""
    from mcwave.models import model_for

    scene = mean_field_scene(width=37)
    m = model_for(scene)
    state = m.new_state(1, 16)
    m.advance(state, [1.0], 0, 0, 25)
    np.testing.assert_allclose(state[0][0].sum(axis=0), 25 * 37, rtol=1e-13)
    assert not np.array_equal(state[0][0][:, 0], state[0][0][:, 1])     # realisations differ


def test_the_recursion_limits():
    """Deep and wide: <v^2> -> 1/(1 - 4 q_var) at <q+> = 1/2 (3/2 for uniform q, E1's value);
    L = 1 is the single grain, which keeps its weight's shape (v = 1 under gravity alone)."""
    v = theory.mean_field_v2([20000], 10**7, 0.5, 1.0 / 12.0)[0]
    assert abs(v - 1.5) < 2e-3
    assert theory.mean_field_v2_limit(0.5, 0.36 / 12.0) == pytest.approx(1.0 / (1.0 - 0.12))
    np.testing.assert_allclose(theory.mean_field_v2([1, 5, 9], 1), 1.0)


def stretched_counts(rs, n, beta, edges, groups):
    """Per group, the histogram slots (underflow, bins, overflow) of n samples of
    S(v) = exp(-v^beta), drawn by inversion."""
    out = []
    for _ in range(groups):
        v = (-np.log(rs.random(n))) ** (1.0 / beta)
        inside = np.histogram(v, edges)[0]
        out.append(np.concatenate([[np.sum(v < edges[0])], inside, [np.sum(v >= edges[-1])]]))
    return np.array(out, dtype=np.float64)


@pytest.mark.parametrize("beta", [1.0, 1.5, 2.5])
def test_local_exponent_of_an_exact_stretched_exponential(beta):
    """S = exp(-v^beta) has d log(-log S) / d log v = beta at every v: every local exponent the
    grid admits lies within K jackknife s.e. of beta, the points beyond MIN_LOCAL_COUNT are
    refused (nan), and a wrong exponent (beta + 0.1) is rejected somewhere."""
    rs = np.random.default_rng(int(beta * 10))
    edges = np.linspace(0.0, 4.0, 161)
    c = stretched_counts(rs, 40000, beta, edges, 16)
    grid = tails.local_grid(edges, 0.5)
    v, b = tails.local_exponent(c.sum(axis=0), edges, grid)
    loo = np.array([tails.local_exponent(c.sum(axis=0) - g, edges, grid)[1] for g in c])
    se = np.sqrt((len(c) - 1) * np.mean((loo - loo.mean(axis=0)) ** 2, axis=0))
    ok = np.isfinite(b)
    assert ok.sum() >= 4
    assert np.all(np.abs(b[ok] - beta) < K * se[ok]), (b[ok], se[ok])
    assert np.any(np.abs(b[ok] - beta - 0.1) > K * se[ok])
    above = np.cumsum(c.sum(axis=0)[::-1])[::-1][1:][grid][1:]
    assert np.all(np.isnan(b[above < tails.MIN_LOCAL_COUNT]))
    np.testing.assert_allclose(v, np.sqrt(edges[grid][1:] * edges[grid][:-1]))
    assert np.all(np.diff(np.log(edges[grid])) >= tails.LOCAL_DLOGV - 1e-12)


def test_local_exponent_in_the_result_and_refusals():
    """The histogram stores v_local, beta_local (depth, local) with jackknife errors, nan (and
    no error) where refused."""
    plan, result, sections = run_in_process(mean_field_scene(realisations=256))
    h = {s.name: s for s in sections}["histogram"].quantities
    b = h["beta_local"]
    assert b.data.shape == (4, h["v_local"].data.size)
    assert np.all(np.isnan(b.stderr[np.isnan(b.data)]))
    assert np.isfinite(b.data[-1]).any() and np.isnan(b.data[-1]).any()


def test_limit_law_moments_uniform_q_are_E1():
    """For uniform q the tree's limit law is E1's 4 v e^-2v: E[V^k] = (k + 1)! / 2^k exactly, and
    the moment growth gives beta = 1 (E3 at q_M = 1)."""
    from scipy.special import gammaln

    lm = theory.mean_field_log_moments(400, 0.0, 1.0)
    k = np.arange(401)
    np.testing.assert_allclose(lm, gammaln(k + 2) - k * np.log(2.0), rtol=1e-10, atol=1e-10)
    assert abs(theory.moment_beta(lm, 300) - 1.0) < 1e-4


@pytest.mark.parametrize("q_M", [0.8, 0.65])
def test_limit_law_moments_give_E3(q_M):
    """Bounded q: m_2 is the recursion's deep limit, and the moments grow as k^(k/beta) with E3's
    beta = log 2 / log(2 q_M) (to 1e-4 by order 1500; the estimate converges towards it)."""
    lm = theory.mean_field_log_moments(1520, 1 - q_M, q_M)
    assert np.exp(lm[2]) == pytest.approx(theory.mean_field_v2_limit(0.5, (2 * q_M - 1) ** 2 / 12), rel=1e-12)
    e3 = float(theory.qmodel_beta(q_M))
    b = [theory.moment_beta(lm, k) for k in (300, 1500)]
    assert abs(b[1] - e3) < 1e-4 * e3 and abs(b[1] - e3) < abs(b[0] - e3)


@pytest.mark.parametrize("q_M", [0.8, 0.65])
def test_limit_density_has_the_exact_moments(q_M):
    """The numerical fixed point of V = s1 V1 + s2 V2 has the exact moments m_1 .. m_4 of the
    moment recursion to 1e-4 (so its survival function, and the local exponents drawn from it,
    can serve as the tree's deep limit)."""
    v, f = theory.mean_field_limit_density(1 - q_M, q_M)
    h = v[1] - v[0]
    m = np.array([(f * v**k).sum() * h for k in range(5)])
    np.testing.assert_allclose(m, np.exp(theory.mean_field_log_moments(4, 1 - q_M, q_M)), rtol=1e-4)
    S = theory.mean_field_limit_survival(np.array([0.0, 1.0, 3.0]), 1 - q_M, q_M)
    assert S[0] == pytest.approx(1.0, abs=1e-3) and 1 > S[1] > S[2] > 0
