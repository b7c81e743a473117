"""The differential response on top of the body load, observables.response.background =
"body" (docs/physics.md section 3.8): G = (F[body + point] - F[body]) / point, both
channels through the same medium in one pass. The linear lattice's G equals the plain point
response to round-off (the exact oracle) and its mean the pure lattice's (E6); under
drop_tensile it tends to the rule's exact point solution for a point load far above gravity,
and it depends on the point load's size (rank invariance and resume: test_mpi.py,
test_resume.py)."""
import numpy as np
import pytest
from conftest import run_in_process, scene_text

from mcwave import rng
from mcwave.models import threeleg
from mcwave.scene import parse_scene

DROP = threeleg.REARRANGE.index("drop_tensile")
EPS = np.finfo(np.float64).eps


def three_channels(L, B, n, P, g, rule, overload=True, seed=5):
    """F (3, L, B) of the channels point, body, perturbed after n layers, p ~ U[0, 1]."""
    top = np.zeros((3, L, B))
    if overload:
        top[1] = top[2] = np.random.default_rng(seed).uniform(0.0, 2.0, (L, B))
    top[0, L // 2] += P
    top[2, L // 2] += P
    F, X = top.copy(), np.zeros((3, L, B))
    m = threeleg.Medium(rng.stream_key(seed, rng.STREAM_MEDIUM), 0.0, 1.0, rearrange=rule)
    threeleg.advance((F, X, np.full((max(L, 5), B), np.nan), np.full((8, B), np.nan)),
                     np.array([0.0, g, g]), m, 0, 0, n)
    return F


@pytest.mark.parametrize("P", [1.0, 1e-3])
def test_linear_lattice_differential_is_point_response_to_round_off(P):
    """Rule "none": per realisation and site, (F[perturbed] - F[body]) / P equals F[point] / P
    up to the round-off of the difference of two numbers of size ~ the body stress n g: each of
    the n layers rounds every stress once or twice (relative eps), and the maps of the later
    layers carry those errors on without growing them on average, so the error is below
    n eps max F[body] / P (they add like a random walk, so the bound is loose by ~20). It is not zero:
    the difference is not computed bit for bit like the point channel."""
    L, B, n, g = 96, 8, 40, 1.0
    F = three_channels(L, B, n, P, g, 0)
    G = (F[2] - F[1]) / P
    err = np.abs(G - F[0] / P).max()
    bound = n * EPS * np.abs(F[1]).max() / P
    assert 0 < err < bound, (err, bound)


def test_rule_differential_tends_to_exact_point_response():
    """drop_tensile: the rule is continuous and homogeneous of degree one, so for a point load P
    far above the body load, G = F[g + P delta]/P - F[g]/P -> F[delta], the rule's exact point
    solution (the point channel), with an error O(n g / P) (plus the round-off ~ n eps); the
    error falls with P in proportion to 1/P. At P ~ g the two differ at order one: the
    differential response depends on the perturbation's size."""
    L, B, n, g = 96, 8, 30, 1.0
    errs = []
    for P in (1e2, 1e4, 1e6):
        F = three_channels(L, B, n, P, g, DROP, overload=False)
        errs.append(np.abs((F[2] - F[1]) / P - F[0] / P).max())
    assert errs[0] < 10 * n * g / 1e2
    assert errs[1] < errs[0] / 20 and errs[2] < errs[1] / 50       # O(1/P) once P >> n g: x100 per step
    F = three_channels(L, B, n, 1.0, g, DROP, overload=False)
    assert np.abs((F[2] - F[1]) - F[0]).max() > 0.1


def engine(tmp_path, name, rule, background, point=1.0, overload=True, seed=13):
    load = f"point = {point}\ngravity = 1.0" + ("\noverload = {dist = \"uniform\", lo = 0.0, hi = 2.0}" if overload
                                                 else "")
    resp = "response = true" if background == "none" else f'response = {{ background = "{background}" }}'
    text = scene_text(f'kind = "threeleg"\np = {{dist = "uniform", lo = 0.0, hi = 1.0}}\nrearrange = "{rule}"',
                      lattice="width = 160\ndepth = 40", load=load,
                      observables=f"depths = [10, 20, 40]\n{resp}\nnegative = true",
                      ensemble=f"realisations = 512\nblock = 32\nseed = {seed}", output=str(tmp_path / f"{name}.h5"))
    _, _, sections = run_in_process(parse_scene(text))
    return sections[0].quantities, sections[0].attrs, sections[1].quantities


def test_engine_linear_differential_equals_point_response_and_E6(tmp_path):
    """Through the engine (gravity plus a random overload, random p): the stored <G>, c_R and
    peaks of the differential response equal those of the plain point response to round-off,
    and <G> is the pure lattice's (G_clean, E6) within 5 standard errors at every site."""
    a, _, na = engine(tmp_path, "point", "none", "none")
    b, attrs, nb = engine(tmp_path, "diff", "none", "body")
    assert attrs["background"] == "body"
    # round-off of the difference per realisation: n eps max F[body], F[body] <= 2 + n g (overload <= 2)
    np.testing.assert_allclose(b["G"].data, a["G"].data, rtol=0, atol=40 * EPS * (2 + 40))
    assert float(b["c_R"].data) == pytest.approx(float(a["c_R"].data), rel=1e-10)
    assert float(b["c_R"].stderr) == pytest.approx(float(a["c_R"].stderr), rel=1e-6)
    np.testing.assert_allclose(b["peak_right"].data, a["peak_right"].data, rtol=1e-9)
    ok = b["G"].stderr > 0
    z = np.abs(b["G"].data - b["G_clean"].data)[ok] / b["G"].stderr[ok]
    assert z.max() < 5.0
    assert abs(float(b["c_R"].data) - float(b["c0"].data)) < 4 * float(b["c_R"].stderr)
    # the sign of G is the point response's wherever |G| exceeds the difference's round-off
    for s in ("", "_1pc", "_10pc"):
        np.testing.assert_allclose(nb["perturbed_stress" + s].data, na["point_stress" + s].data, rtol=0, atol=1e-4)
    assert na["point_stress"].data[-1] > 0.05


def test_engine_rule_differential_depends_on_size(tmp_path):
    """drop_tensile, gravity alone: the differential c_R for point = 1 and point = 30 grains'
    weight differ by many standard errors (the response is not linear in the perturbation), and
    neither is the plain point response's front speed (c_R near 1)."""
    small, _, neg = engine(tmp_path, "small", "drop_tensile", "body", point=1.0, overload=False)
    large, _, _ = engine(tmp_path, "large", "drop_tensile", "body", point=30.0, overload=False)
    c1, e1 = float(small["c_R"].data), float(small["c_R"].stderr)
    c2, e2 = float(large["c_R"].data), float(large["c_R"].stderr)
    assert 0 < e1 < 0.01 and 0 < e2 < 0.01
    assert abs(c2 - c1) > 6 * np.hypot(e1, e2)
    assert max(c1, c2) < 0.95
    assert (neg["perturbed_tensile_legs"].data == 0).all() and (neg["body_tensile_legs"].data == 0).all()
    assert neg["perturbed_rearranged"].data[-1] > 0.1


def test_rule_differential_tangent_limit():
    """drop_tensile, gravity plus an overload: each grain is linear on either side of its switch,
    so once P is too small to move any grain of the background across it, G no longer depends on
    P (the tangent lattice, docs/physics.md 3.8): G at P = 1e-3 and 1e-5 agree within the round-off
    bound of the smaller one. A point load of one grain's weight does move grains: its G differs."""
    L, B, n, g = 96, 8, 30, 1.0
    G = {}
    for P in (1.0, 1e-3, 1e-5):
        F = three_channels(L, B, n, P, g, DROP)
        G[P] = (F[2] - F[1]) / P
        bound = n * EPS * np.abs(F[1]).max() / P
    assert np.abs(G[1e-3] - G[1e-5]).max() < bound
    assert np.abs(G[1.0] - G[1e-5]).max() > 1e3 * bound
