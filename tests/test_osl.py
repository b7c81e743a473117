"""The three-leg lattice with a leaning middle leg, model.mu (docs/physics.md section 3.7):
the kernel against the lattice written independently in (Ft, Fx), the exact moments, the
OSL closure's rays and weights in the continuum limit, E6 through the engine, the stability
bound |mu| <= <p> that validation enforces (the twins: test_twins.py; rank invariance:
test_mpi.py; resume: test_resume.py)."""
import numpy as np
import pytest
from conftest import run_in_process, scene_text

from mcwave import rng, theory
from mcwave.models import threeleg
from mcwave.scene import parse_scene


def run_kernel(L, B, n, p_lo, p_hi, mu, seed=3):
    """Ft (L, B) after n layers from a unit point load at L // 2, no gravity."""
    F, X = np.zeros((1, L, B)), np.zeros((1, L, B))
    F[0, L // 2] = 1.0
    m = threeleg.Medium(rng.stream_key(seed, rng.STREAM_MEDIUM), p_lo, p_hi, mu=mu)
    threeleg.advance((F, X, np.full((max(L, 5), B), np.nan), np.full((8, B), np.nan)), np.zeros(1), m, 0, 0, n)
    return F[0]


@pytest.mark.parametrize("mu", [0.3, -0.2, 0.5])
def test_pure_lattice_against_the_Ft_Fx_form_and_exact_moments(mu):
    """Fixed p: the kernel (X = Fx / tan psi, the split of docs 3.7) and theory's lattice in
    (Ft, Fx) agree to round-off; sum_i Ft = 1, sum_i i Ft = 0, sum_i i^2 Ft = (1 - p) n^2 and
    sum_i i^3 Ft = mu (1 - p) (n - 1) n (2n - 1) / 2 to round-off (|mu| = p included: the
    faster ray on the lattice's light cone)."""
    L, n, p = 1024, 300, 0.5
    G = run_kernel(L, 1, n, p, p, mu)[:, 0]
    assert np.abs(G - theory.threeleg_pure_response(p, n, L, 0.7, mu)).max() < 1e-15
    x = (np.arange(L) - L // 2).astype(float)
    assert G.sum() == pytest.approx(1.0, abs=1e-13)
    assert abs(x @ G) < 1e-10
    assert x**2 @ G == pytest.approx(float(theory.threeleg_second_moment(p, n)), rel=1e-13)
    assert x**3 @ G == pytest.approx(float(theory.threeleg_third_moment(p, mu, n)), rel=1e-12)


def test_rays_tend_to_the_osl_closure():
    """Deep in the pure lattice the load splits into two rays of slopes l+- (the closure's
    l^2 - mu l - c0^2 = 0, c0^2 = 1 - p) and weights -l-/(l+ - l-), l+/(l+ - l-); the
    peaks' positions move at the closure's slopes (their offsets are O(1), so the slope
    between depths 200 and 400 is within 2e-3 of it)."""
    from mcwave.peaks import two_peaks

    L, p, mu = 2048, 0.5, 0.3
    lp, lm, wp, wm = theory.threeleg_osl_rays(p, mu)
    assert lp * lm == pytest.approx(-(1 - p)) and wp * lp + wm * lm == pytest.approx(0.0, abs=1e-15)
    pos = []
    for n in (200, 400):
        G = theory.threeleg_pure_response(p, n, L, 1.0, mu)
        c = L // 2
        assert G[c + 1:].sum() + 0.5 * G[c] == pytest.approx(wp, abs=1e-8)
        pos.append(two_peaks(G, c)[:2])
    slopes = (np.array(pos[1]) - np.array(pos[0])) / 200.0
    assert slopes == pytest.approx([lp, lm], abs=2e-3)


def test_stability_bound_is_where_validation_puts_it():
    """|mu| <= <p> keeps the pure lattice bounded (at |mu| = p the faster ray runs on the
    lattice's light cone); beyond it the recursion amplifies the short waves
    by orders of magnitude in 400 layers, which is why validation refuses |mu| > <p>."""
    L, n, p = 512, 400, 0.5
    assert np.abs(run_kernel(L, 1, n, p, p, 0.5)).max() <= 1.0
    assert np.abs(run_kernel(L, 1, n, p, p, 0.55)).max() > 1e3
    with pytest.raises(Exception, match=r"model.mu: \|mu\| = 0.55 exceeds <p> = 0.5"):
        from mcwave.plan import prepare

        prepare(parse_scene(osl_text(0.55, "fixed", 0.5)))


def osl_text(mu, kind="uniform", p=1.0, out="osl.h5"):
    pdist = f'{{dist = "fixed", value = {p}}}' if kind == "fixed" else f'{{dist = "uniform", lo = 0.0, hi = {p}}}'
    return scene_text(f'kind = "threeleg"\ntan_psi = 0.8\nmu = {mu}\np = {pdist}',
                      lattice="width = 512\ndepth = 160", observables="depths = [40, 80, 120, 160]\nresponse = true",
                      ensemble="realisations = 2048\nblock = 64\nseed = 17", output=out)


def test_E6_and_the_rays_through_the_engine(tmp_path):
    """Random p ~ U[0, 1], mu = 0.3: linear in p, so <G> is the pure lattice's at <p> with
    the same mu (E6) within its error bars at every site; the stored ray slopes and weights
    agree with the pure lattice's through the same estimator within 4 standard errors."""
    scene = parse_scene(osl_text(0.3, out=str(tmp_path / "osl.h5")))
    plan, _, sections = run_in_process(scene)
    q = next(s for s in sections if s.name == "response").quantities
    L, tan_psi = scene.lattice.width, 0.8
    pure = [theory.threeleg_pure_response(0.5, n, L, tan_psi, 0.3) for n in plan.depths]
    for di in range(len(plan.depths)):
        ok = q["G"].stderr[di] > 1e-6
        z = (q["G"].data[di][ok] - pure[di][ok]) / q["G"].stderr[di][ok]
        assert np.abs(z).max() < 5.0
    from mcwave.check.core import _fake

    resp = next(o for o in plan.observables if o.name == "response")
    used = next(s for s in sections if s.name == "response").attrs["peak_speed_depths"]
    use = np.array([plan.depths.index(d) for d in used])
    assert use.size >= 2
    ref = resp._ray_slopes_and_weights(_fake("G", pure), use)
    for j, side in enumerate(("right", "left")):
        s = q[f"ray_slope_{side}"]
        assert abs(float(s.data) - ref["slopes"][j]) < 4 * float(s.stderr), side
        w = q[f"weight_{side}"]
        assert np.all(np.abs(w.data - ref["weights"][j]) < 4 * w.stderr + 1e-12), side
    lp, lm, wp, _ = theory.threeleg_osl_rays(0.5, 0.3)
    assert float(q["ray_slope_right"].data) == pytest.approx(lp * tan_psi, abs=0.01)
    assert float(q["ray_slope_left"].data) == pytest.approx(lm * tan_psi, abs=0.01)


@pytest.mark.parametrize("mu", [0.0, 0.3])
def test_model_state_at_a_large_batch_gives_the_pure_lattice(mu):
    """Through the model's own state (new_state, whose scratch the leaning split needs three more
    rows of) and a batch of 1024: fixed p gives the pure lattice of theory to round-off, with
    and without a lean (mu = 0: the fused linear kernels)."""
    from mcwave.models import model_for

    m = model_for(parse_scene(osl_text(mu, kind="fixed", p=0.5)))
    assert m.leaning == (mu != 0.0)
    B, n = 1024, 40
    state = m.new_state(1, B)
    top = np.zeros((m.L, B))
    top[m.centre] = 1.0
    m.set_top(state, 0, top)
    m.advance(state, np.zeros(1), 0, 0, n)
    ref = theory.threeleg_pure_response(0.5, n, m.L, 0.8, mu)
    assert np.abs(state[0][0] - ref[:, None]).max() < 1e-15
