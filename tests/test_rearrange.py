"""model.rearrange = "drop_tensile" on the three-leg lattice (docs/physics.md section 3.6):
the exact point-load solution, no tension and conservation under compressive loads,
tension-free configurations untouched to the bit, homogeneity, c_R against its exact value
(the kernels against their numpy twins: test_twins.py; rank invariance and resume:
test_mpi.py, test_resume.py)."""
import numpy as np
import pytest
from conftest import run_in_process, scene_text

from mcwave import rng, theory
from mcwave.errors import RunError
from mcwave.models import threeleg
from mcwave.scene import parse_scene

DROP = threeleg.REARRANGE.index("drop_tensile")


def run_kernel(top, n, p_lo, p_hi, gravity, rule, seed=3, rid0=0):
    """F, X (K, L, B) after n layers from the top rows `top` (K, L, B)."""
    K, L, B = top.shape
    F, X = top.astype(np.float64).copy(), np.zeros((K, L, B))
    m = threeleg.Medium(rng.stream_key(seed, rng.STREAM_MEDIUM), p_lo, p_hi, rearrange=rule)
    threeleg.advance((F, X, np.full((max(L, 5), B), np.nan), np.full((8, B), np.nan)),
                     np.asarray(gravity, float), m, rid0, 0, n)
    return F, X, m


def point_top(L, B, F=1.0):
    top = np.zeros((1, L, B))
    top[0, L // 2] = F
    return top


def test_point_load_exact_solution_bit_for_bit():
    """A one-site point load, random p: the centre keeps prod_k p_k, every other grain is fed
    from one side and passes it on, so G(+-j, n) = (1 - p_{n-j}) / 2 prod_{k<n-j} p_k, each p
    that of the central grain of layer k. The kernel gives these numbers to the bit."""
    L, B, n, rid0 = 61, 7, 24, 13
    F, X, m = run_kernel(point_top(L, B), n, 0.0, 1.0, [0.0], DROP, rid0=rid0)
    c = L // 2
    p = rng.draw_np(m.key, np.arange(n)[:, None], c, rid0 + np.arange(B)[None, :], *rng.affine_np(0.0, 1.0))
    want = np.zeros((L, B))
    centre = np.ones(B)
    for k in range(n):                       # the kernel's operations: 0.5 (1 - p) Ft, then 0 + p Ft + 0 + 0
        sent = 0.5 * ((1.0 - p[k]) * centre)
        centre = p[k] * centre
        want[c + n - k] = want[c - (n - k)] = sent
    want[c] = centre
    assert np.array_equal(F[0], want)
    assert np.array_equal(np.abs(X[0]), np.where(np.arange(L)[:, None] == c, 0.0, want))


def test_point_load_mean_is_pure_lattice_at_mean_p():
    """The same solution at fixed p is threeleg_dropped_response, to round-off."""
    L, n = 81, 30
    F, _, _ = run_kernel(point_top(L, 1), n, 0.3, 0.3, [0.0], DROP)
    np.testing.assert_allclose(F[0, :, 0], theory.threeleg_dropped_response(0.3, n, L), rtol=1e-13, atol=0)


def test_compressive_loads_no_tension_cone_and_conservation():
    """Gravity, a nonnegative random overload and a point load, random p: every grain stays in
    the cone |X| <= Ft (exactly, in floating point), no leg is sent tensile, and sum_i Ft =
    load + w0 L n per realisation (E7)."""
    L, B, w0 = 48, 6, 0.7
    rs = np.random.default_rng(4)
    top = rs.uniform(0.0, 2.0, (1, L, B)) + point_top(L, B, 3.0)
    n_rearranged = 0
    for n in (1, 9, 40):
        F, X, m = run_kernel(top, n, 0.0, 1.0, [w0], DROP)
        assert (np.abs(X[0]) <= F[0]).all()
        levels = threeleg.tensile_levels(F[0], X[0], m, 0, n, 0, L, np.zeros(0))
        assert (levels[0] == 0).all()
        n_rearranged += levels[1].sum()
        np.testing.assert_allclose(F[0].sum(axis=0), top[0].sum(axis=0) + w0 * L * n, rtol=1e-13)
    assert n_rearranged > 0          # the rule did act


@pytest.mark.parametrize("K", [1, 2])
@pytest.mark.parametrize("p", [(0.5, 0.5), (0.3, 0.36)], ids=["fixed", "narrow"])
def test_tension_free_configurations_untouched(K, p):
    """Gravity and uniform overloads with fixed p keep X = 0; p ~ U[0.3, 0.36] under gravity
    keeps every leg compressive too (asserted on the plain run): there the rule gives the plain
    lattice's numbers to the bit, the one-channel fused path included."""
    L, B, n = 40, 5, 60
    top = np.broadcast_to(np.array([1.0, 0.0])[:K, None, None], (K, L, B))
    g = [0.8, 1.3][:K]
    F0, X0, m0 = run_kernel(top, n, *p, g, 0)
    for k in range(K):
        assert (threeleg.tensile_levels(F0[k], X0[k], m0, 0, n, 0, L, np.zeros(0))[0] == 0).all()
    F1, X1, m1 = run_kernel(top, n, *p, g, DROP)
    assert F0.tobytes() == F1.tobytes() and X0.tobytes() == X1.tobytes()
    assert (threeleg.tensile_levels(F1[0], X1[0], m1, 0, n, 0, L, np.zeros(0))[1] == 0).all()


def test_degree_one_homogeneous():
    """Four times the load gives four times every force, to the bit (the rule's test is
    scale-free and every operation is exact under a power of two)."""
    L, B, n = 50, 4, 30
    top = np.random.default_rng(2).exponential(size=(1, L, B))
    F1, X1, _ = run_kernel(top, n, 0.0, 1.0, [0.5], DROP)
    F4, X4, _ = run_kernel(4.0 * top, n, 0.0, 1.0, [2.0], DROP)
    assert np.array_equal(4.0 * F1, F4) and np.array_equal(4.0 * X1, X4)


def test_rule_acts_where_the_plain_lattice_pulls():
    """Under gravity with p ~ U[0, 1] the plain lattice has tensile legs; with the rule the
    grains the rule rearranges at a layer are exactly those whose plain split pulls."""
    L, B, n = 64, 8, 30
    top = np.zeros((1, L, B))
    F, X, m = run_kernel(top, n, 0.0, 1.0, [1.0], DROP)
    plain = threeleg.Medium(m.key, m.p_lo, m.p_hi, rearrange=0)
    p = rng.draw_np(m.key, n, np.arange(L)[:, None], np.arange(B)[None, :], *rng.affine_np(0.0, 1.0))
    a = (1.0 - p) * F[0]
    pulls = np.minimum(0.5 * (a + X[0]), 0.5 * (a - X[0])) < 0
    levels = threeleg.tensile_levels(F[0], X[0], m, 0, n, 0, L, np.zeros(0))
    assert np.array_equal(levels[1][0], pulls.mean(axis=0)) and pulls.any()
    # the plain count of the same state: one tensile leg per such grain
    assert np.array_equal(threeleg.tensile_levels(F[0], X[0], plain, 0, n, 0, L, np.zeros(0))[0][0] * 2,
                          pulls.mean(axis=0))


def test_c_R_and_mean_response_against_exact(tmp_path):
    """Through the engine: c_R from second moments agrees with threeleg_dropped_c2 within 4
    standard errors, and the baseline G_clean (pure lattice at <p> with the rule) with the
    exact mean; the rule's grains-rearranged fraction inside the cone is all but the centre."""
    text = scene_text('kind = "threeleg"\np = {dist = "uniform", lo = 0.0, hi = 1.0}\nrearrange = "drop_tensile"',
                      lattice="width = 160\ndepth = 40",
                      observables="depths = [10, 20, 40]\nresponse = true\nnegative = true",
                      ensemble="realisations = 512\nblock = 32\nseed = 21", output=str(tmp_path / "r.h5"))
    scene = parse_scene(text)
    _, _, sections = run_in_process(scene)
    resp, neg = sections[0].quantities, sections[1].quantities
    c2 = float(theory.threeleg_dropped_c2(0.5, 0, 40))
    c, se = float(resp["c_R"].data), float(resp["c_R"].stderr)
    assert 0 < se < 0.01 and abs(c - np.sqrt(c2)) < 4 * se
    np.testing.assert_allclose(resp["G_clean"].data[-1], theory.threeleg_dropped_response(0.5, 40, 160),
                               rtol=1e-12, atol=1e-300)
    h = int(np.floor(np.sqrt(0.5) * 40 + 1e-9))
    assert neg["point_rearranged"].data[-1] == pytest.approx(2 * h / (2 * h + 1), rel=1e-12)
    assert (neg["point_tensile_legs"].data == 0).all() and (neg["point_stress"].data == 0).all()


def test_paired_differences_over_common_groups(tmp_path):
    """mcwave.paired on the same media with and without the rule: the estimates are the files'
    own, the difference is theirs, and a file against itself differs by 0 +- 0."""
    import mcwave

    paths = []
    for rule in ("none", "drop_tensile"):
        path = str(tmp_path / f"{rule}.h5")
        text = scene_text(f'kind = "threeleg"\np = {{dist = "uniform", lo = 0.0, hi = 1.0}}\nrearrange = "{rule}"',
                          lattice="width = 64\ndepth = 20", load="gravity = 1.0",
                          observables="depths = [10, 20]\nnegative = true\nhistogram = true",
                          ensemble="realisations = 128\nblock = 8\ngroups = 8\nseed = 9", output=path)
        _, _, sections = run_in_process(parse_scene(text))
        paths.append(path)
        own = next(s for s in sections if s.name == "histogram").quantities["v2"].data[-1]
        est, err = mcwave.paired([path, path], "histogram.v2")
        assert est[0] == est[1] == own and est[2] == 0 and err[2] == 0 and err[0] > 0
    est, err = mcwave.paired(paths, "negative.body_tensile_legs")
    assert est[1] == 0 and est[2] == est[0] > 0 and err[2] == pytest.approx(err[0], rel=1e-12)
    with pytest.raises(RunError, match="paired"):
        mcwave.paired(paths, "negative.no_such_thing")
    with pytest.raises(RunError, match="same ensemble"):
        mcwave.paired(paths[:1], "histogram.v2")


def test_total_correlation_under_the_rule(tmp_path):
    """correlation of the body channel (C_total) runs under the rule: conservation holds per
    realisation, so sum_D C_total(D) = (1/L) (sum_i w_i - L m_n)^2 = 0 under gravity alone (to
    round-off), and C_total(0) / m_n^2 + 1 is the histogram's <v^2> of the same realisations to
    round-off. In the same media the rule lowers C_total(0) (it narrows the distribution), by
    many standard errors."""
    out = {}
    for rule in ("none", "drop_tensile"):
        text = scene_text(f'kind = "threeleg"\np = {{dist = "uniform", lo = 0.0, hi = 1.0}}\nrearrange = "{rule}"',
                          lattice="width = 160\ndepth = 24", load="gravity = 1.0",
                          observables='depths = [12, 24]\ncorrelation = { channels = ["body"] }\nhistogram = true',
                          ensemble="realisations = 256\nblock = 16\nseed = 31", output=str(tmp_path / f"{rule}.h5"))
        _, _, sections = run_in_process(parse_scene(text))
        q = {s.name: s.quantities for s in sections}
        C, v2 = q["correlation"]["C_total"], q["histogram"]["v2"]
        m = np.array([12.0, 24.0])
        # FFT round-off: ~ eps per term of size m_n^2 over 160 offsets
        assert (np.abs(C.data.sum(axis=1)) < 1e-12 * m**2 * 160).all(), C.data.sum(axis=1)
        np.testing.assert_allclose(C.data[:, C.data.shape[1] // 2] / m**2 + 1, v2.data, rtol=1e-12)
        out[rule] = (C.data[-1, 80], C.stderr[-1, 80])
    (a, ea), (b, eb) = out["none"], out["drop_tensile"]
    assert a - b > 5 * np.hypot(ea, eb), (a, ea, b, eb)
