"""Scalar q-model: the exact results E1, E2, E4, E7, E12 of docs/physics.md (the kernel
against its numpy twin: test_twins.py)."""
import numpy as np
import pytest
from conftest import run_in_process, scene_text
from scipy.special import gammaln

from mcwave import rng
from mcwave.models import qmodel
from mcwave.scene import parse_scene


def kernel(top, n, q_lo, q_hi, gravity=0.0, seed=4, rid0=0):
    L, B = top.shape
    W = top[None].copy()
    key = rng.stream_key(seed, rng.STREAM_MEDIUM)
    qmodel.advance((W, np.empty((max(L, 5), B)), np.empty((5, B))), np.array([gravity]),
                   qmodel.Medium(key, q_lo, q_hi),
                   rid0, 0, n)
    return W[0], key


def test_E7_and_E2_conservation():
    """Row sums: load + n w_g L per realisation (E7); with w(., 0) = 0 the mean weight per
    site is n w_g (E2) and every realisation's ensemble of sites averages to it."""
    L, B, wg = 128, 16, 0.7
    top = np.zeros((L, B))
    for n in (1, 50, 333):
        W, _ = kernel(top, n, 0.0, 1.0, gravity=wg)
        np.testing.assert_allclose(W.sum(axis=0), n * wg * L, rtol=1e-12)
        assert (W >= 0).all()   # no tensile forces in the scalar model


def binomial_walk(n, L):
    """E4: C(n, (n+i)/2) / 2^n on sites i = j - L//2 with n + i even."""
    i = np.arange(L) - L // 2
    k = (n + i) // 2
    ok = ((n + i) % 2 == 0) & (np.abs(i) <= n)
    out = np.zeros(L)
    kk = k[ok]
    out[ok] = np.exp(gammaln(n + 1) - gammaln(kk + 1) - gammaln(n - kk + 1) - n * np.log(2.0))
    return out


@pytest.mark.parametrize("lo,hi", [(0.0, 1.0), (0.25, 0.75)])
def test_E4_mean_response_is_binomial_walk(tmp_path, lo, hi):
    depths = [16, 64, 144]
    s = parse_scene(scene_text(f'kind = "qmodel"\nq = {{dist = "uniform", lo = {lo}, hi = {hi}}}',
                               lattice="width = 160\ndepth = 144",
                               observables=f"depths = {depths}\nresponse = true",
                               ensemble="realisations = 2048\nblock = 64\nseed = 8",
                               output=str(tmp_path / "q.h5")))
    _, _, sections = run_in_process(s)
    q = sections[0].quantities
    z, z_wrong = [], []
    for di, n in enumerate(depths):
        exact = binomial_walk(n, 160)
        other_sublattice = (np.arange(160) - 80 + n) % 2 == 1
        assert np.all(q["G"].data[di][other_sublattice] == 0.0)   # parity of i + n is conserved
        # the bulk of the walk: in the far tails the per-realisation weights are products
        # of many q's, so heavy-tailed that the mean is far from Gaussian at this sample size;
        # where a few realisations carry the variance the run refuses the error (nan), and
        # only there
        refused = np.isnan(q["G"].stderr[di])
        assert not refused[exact > 0.05 * exact.max()].any()
        ok = (exact > 1e-3 * exact.max()) & ~refused
        err = q["G"].stderr[di][ok]
        z.append((q["G"].data[di][ok] - exact[ok]) / err)
        z_wrong.append((q["G"].data[di][ok] - binomial_walk(n + 2, 160)[ok]) / err)
    # Neighbouring sites are strongly correlated (each realisation conserves the load), so
    # <z^2> over sites scatters from 0.45 to 2.2 between seeds: only the per-site bound
    # is a sharp test. Its power: the walk two layers deeper (variance n + 2) is rejected.
    assert np.abs(np.concatenate(z)).max() < 5
    assert np.abs(np.concatenate(z_wrong)).max() > 8
    # the run's summary says how many sites of the deepest depth have no error
    said = [r.value for r in sections[0].rows if r.label.startswith("sites of <G> without an error")]
    assert said == ([np.isnan(q["G"].stderr[-1]).sum()] if np.isnan(q["G"].stderr[-1]).any() else [])
    assert lo > 0 or said                  # q ~ U[0, 1]: products of many q's near the light cone
    # variance n: the width is sqrt(n) within its jackknife error
    w, werr = q["width"].data, q["width"].stderr
    assert np.all(np.abs(w**2 - np.array(depths)) < 4 * 2 * w * werr)


def v2_per_realisation(depth, L=256, B=1024, seed=0):
    W, _ = kernel(np.zeros((L, B)), depth, 0.0, 1.0, gravity=1.0, seed=seed)
    v = W / depth
    return (v * v).mean(axis=0), v


def test_E1_weight_distribution_deep_lattice():
    """P(v) -> 4 v exp(-2v) (E1), approached like j^(-1/2) (docs/physics.md section 5).

    The tolerance follows from that approach: with v2(j) = 3/2 - a j^(-1/2), the
    Richardson combination 2 v2(4j) - v2(j) removes the leading correction, and must
    equal <v^2> = 3/2 of the limit law within 4 standard errors; the deficit itself must
    halve from j to 4j. The same combination of histograms matches 4 v e^(-2v) bin by bin."""
    j = 300
    a, va = v2_per_realisation(j, seed=1)
    b, vb = v2_per_realisation(4 * j, seed=2)
    def_a, def_b = 1.5 - a.mean(), 1.5 - b.mean()
    se_a, se_b = a.std(ddof=1) / np.sqrt(a.size), b.std(ddof=1) / np.sqrt(b.size)
    assert def_a > 6 * se_a                           # the finite-depth deficit is real ...
    assert 0.5 * def_a - 4 * np.hypot(0.5 * se_a, se_b) < def_b < 0.5 * def_a + 4 * np.hypot(0.5 * se_a, se_b)
    extrapolated = 2 * b.mean() - a.mean()
    assert abs(extrapolated - 1.5) < 4 * np.hypot(2 * se_b, se_a)   # ... and extrapolates away
    edges = np.linspace(0, 5, 26)
    width = edges[1] - edges[0]
    ha = np.stack([np.histogram(va[:, k], edges)[0] for k in range(va.shape[1])]) / (va.shape[0] * width)
    hb = np.stack([np.histogram(vb[:, k], edges)[0] for k in range(vb.shape[1])]) / (vb.shape[0] * width)
    rich = 2 * hb.mean(axis=0) - ha.mean(axis=0)
    se = np.hypot(2 * hb.std(axis=0, ddof=1) / np.sqrt(hb.shape[0]), ha.std(axis=0, ddof=1) / np.sqrt(ha.shape[0]))
    centres = 0.5 * (edges[1:] + edges[:-1])
    exact = (np.exp(-2 * edges[:-1]) * (1 + 2 * edges[:-1]) - np.exp(-2 * edges[1:]) * (1 + 2 * edges[1:])) / width
    z = (rich - exact) / se
    assert np.abs(z).max() < 5, (centres, z)


def test_E12_correlation_has_no_side_peak(tmp_path):
    s = parse_scene(scene_text('kind = "qmodel"', lattice="width = 256\ndepth = 100",
                               load="overload = {dist = \"uniform\", lo = 0.0, hi = 2.0}",
                               observables="depths = [100]\ncorrelation = true",
                               ensemble="realisations = 1024\nblock = 64\nseed = 3",
                               output=str(tmp_path / "c.h5")))
    _, _, sections = run_in_process(s)
    q = sections[0].quantities
    C, err = q["C"].data[0], q["C"].stderr[0]
    c = 128
    assert C[c] > 20 * err[c]                         # the central peak ...
    assert q["side_max_z"].data[0] < 4.5              # ... and nothing standing out beyond 4 sqrt(n)
    odd = (np.arange(256) - c) % 2 == 1
    assert np.abs(C[odd] / err[odd]).max() < 5        # odd separations: independent sublattices


def test_v2_of_a_plain_run_matches_the_exact_recursion(tmp_path):
    """histogram/v2 of `mcwave run` (mean of v^2 over sites and realisations, from the
    field) equals <v^2> of the exact two-point recursion at finite depth, within 3 standard
    errors, also with an overload on top and for bounded disorder; the summary marks the
    reference as exact."""
    from mcwave import theory

    for q, load, depths in (("lo = 0.0, hi = 1.0", "gravity = 1.0", [50, 200]),
                            ("lo = 0.2, hi = 0.8", 'gravity = 1.0\noverload = {dist = "uniform", lo = 0.0, hi = 4.0}',
                             [30, 120])):
        s = parse_scene(scene_text(f'kind = "qmodel"\nq = {{dist = "uniform", {q}}}',
                                   lattice="width = 256\ndepth = 200",
                                   load=load, observables=f"depths = {depths}\nhistogram = true",
                                   ensemble="realisations = 1024\nblock = 32\nseed = 8",
                                   output=str(tmp_path / "v2.h5")))
        _, _, sections = run_in_process(s)
        sec = {x.name: x for x in sections}["histogram"]
        v2, err = sec.quantities["v2"].data, sec.quantities["v2"].stderr
        a, b = map(float, q.replace("lo = ", "").replace("hi = ", "").split(","))
        mean0 = 2.0 if "overload" in load else 0.0
        s2 = 16.0 / 12.0 if "overload" in load else 0.0
        initial = np.full(256, mean0**2)
        initial[0] += s2
        W = theory.qmodel_two_point(depths[-1], 256, (b - a) ** 2 / 12.0, w_g=1.0, initial=initial, mean0=mean0)
        exact = np.array([W[n][0] / (n + mean0) ** 2 for n in depths])
        assert np.all(np.abs(v2 - exact) < 3 * err), (v2, exact, err)
        np.testing.assert_allclose(sec.quantities["v2_exact"].data, exact, rtol=1e-12)
        row = next(r for r in sec.rows if r.label.startswith("<v^2>"))
        assert row.exact and row.reference == pytest.approx(exact[-1])


def test_histogram_errors_have_a_poisson_floor(tmp_path):
    """A bin with no counts has an error of 1/(samples x bin width), not 0."""
    s = parse_scene(scene_text('kind = "qmodel"', lattice="width = 64\ndepth = 20", load="gravity = 1.0",
                               observables="depths = [20]\nhistogram = { bins = 40, range = [0.0, 20.0] }",
                               ensemble="realisations = 64\nblock = 16\nseed = 1", output=str(tmp_path / "p.h5")))
    _, _, sections = run_in_process(s)
    q = {x.name: x for x in sections}["histogram"].quantities
    counts = q["counts"].data[0, 1:-1]
    err = q["P"].stderr[0]
    empty = counts == 0
    assert empty.any() and (~empty).any()
    np.testing.assert_allclose(err[empty], 1.0 / (64 * 64 * 0.5))
    assert np.all(err[~empty] >= np.sqrt(counts[~empty] + 1.0) / (64 * 64 * 0.5) * (1 - 1e-12))
