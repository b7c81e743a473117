"""A point force on a wedge (docs/physics.md section 7.10). At the apex: the kernel against its
numpy twin, the force conserved per realisation (E7), the two apex rays at x = +-l+ z against
the closure under grid refinement (first order in dx; exact on the grid for BCC without a
limiter), the mirror symmetry, linear superposition on the weight for the linear (first-order)
scheme, and c_R of a frozen disordered OSL wedge against the homogenised closure. On the flank:
the kernel against its twin, the closure's two rays and their exact weights before the inward
ray reaches the axis, c_R -> c0 = sqrt(-l+ l-), and the scenes refused."""
import dataclasses
import math

import numpy as np
import pytest
from conftest import run_in_process, scene_text
from test_pile_engine import min_width

from mcwave.errors import SceneError
from mcwave.models import model_for
from mcwave.models import pile as pm
from mcwave.plan import Plan, prepare
from mcwave.reference.pile import march_wedge
from mcwave.scene import parse_scene
from mcwave.theory.pile import characteristic_slopes_c0sq, osl_homogenised_slopes

OSL_DIP = 'closure = "osl"\nmu = -0.5\nslip_plane = true'
OSL_PEAK = 'closure = "osl"\nmu = 0.4\nslip_plane = true'
BCC = 'closure = "bcc"\nslip_plane = true'
ROUNDOFF = 1e-13


def point_scene(model, depth, path, depths=None, observables="response = true", ensemble="realisations = 1",
                dx=1.0, limiter="mc", courant=0.9, rho=1.0, point=1.0):
    model = f'kind = "pile"\nphi = 30.0\n{model}\nlimiter = "{limiter}"\ncourant = {courant}\ndx = {dx}'
    return parse_scene(scene_text(model, lattice=f"width = {min_width(model, depth)}\ndepth = {depth}",
                                  load=f"gravity = {rho}\npoint = {point}",
                                  observables=f"depths = {list(depths or [depth])}\n{observables}",
                                  ensemble=ensemble, output=str(path)))


def response(scene):
    sections = run_in_process(scene)[2]
    return {s.name: s for s in sections}


def assert_kernel_equals_twin(s, m, B, rid0, bounds):
    """The engine's point channel (no weight) advanced in the segments `bounds` and
    reference/pile.py's march with the same load row at the model's injection layer and the
    same medium: the same bits; and the force conserved per realisation (E7 with F = 1)."""
    state = m.new_state(1, B)
    m.set_top(state, 0, np.repeat(m.point_row(s.load)[:, None], B, axis=1))
    for a, b in zip(bounds[:-1], bounds[1:]):
        m.advance(state, np.array([0.0]), rid0, a, b)
    w = s.model
    c0sq_at = None
    if w.noise > 0:
        def c0sq_at(step):
            return w.c0sq * pm.noise_np(m.medium_key, step // w.tau if w.tau else 0, m.L, w.ell, rid0, B, w.noise)
    Pn, Sn, _ = march_wedge(w.c, w.c0sq, w.mu, 0.0, m.dx, m.dz, bounds[-1], m.L, c0sq_at=c0sq_at,
                            top=m.point_row(s.load), top_layer=m.inject_layer)
    if c0sq_at is None:
        Pn, Sn = np.repeat(Pn, B, axis=1), np.repeat(Sn, B, axis=1)
    assert np.array_equal(state[0][0], Pn) and np.array_equal(state[1][0], Sn)
    np.testing.assert_allclose(state[0][0].sum(axis=0) * m.dx + state[2][0], 1.0, rtol=0, atol=ROUNDOFF)


@pytest.mark.parametrize("closure", [OSL_DIP, OSL_PEAK, BCC])
@pytest.mark.parametrize("noise", ["", 'noise = {amplitude = 0.3, ell = 3, tau = 5}'])
def test_kernel_equals_numpy_march_with_the_apex_force(closure, noise, tmp_path):
    """The engine's point channel (the force F / 2 dx in the two cells beside the axis, no
    weight) and reference/pile.py's march started from the same row: the same bits."""
    s = point_scene(closure + "\n" + noise, 40, tmp_path / "p.h5", courant=0.8)
    assert_kernel_equals_twin(s, Plan(s).model, 3, 7, (0, 11, 40))


def test_point_row_puts_the_force_beside_the_axis(tmp_path):
    s = point_scene(OSL_DIP, 20, tmp_path / "p.h5", dx=0.5, point=3.0)
    m = Plan(s).model
    row = m.point_row(s.load)
    assert row.sum() * m.dx == pytest.approx(3.0, rel=1e-15)
    assert np.flatnonzero(row).tolist() == [m.centre - 1, m.centre]
    assert m.x()[m.centre - 1] == -0.5 * m.dx and m.x()[m.centre] == 0.5 * m.dx


@pytest.mark.parametrize("closure,limiter", [(OSL_DIP, "mc"), (OSL_PEAK, "mc"), (OSL_DIP, "none"), (BCC, "mc")])
def test_apex_rays_converge_to_the_closure_at_first_order(closure, limiter, tmp_path):
    """c_R from the growth of J = sum x sxz dx tends to l+ as dx -> 0 at fixed physical depth,
    halving with dx (first order: the last ratio of successive errors is 2 within 10%; BCC's
    error, the limiter's alone, is still pre-asymptotic on the first pair), and the
    peaks sit at +-l+ z to within the coarse grid's c_R error."""
    errs, peak = [], []
    for k in (1, 2, 4):
        s = point_scene(closure, 40 * k, tmp_path / f"p{k}.h5", depths=[20 * k, 40 * k], dx=1.0 / k,
                        limiter=limiter)
        m = Plan(s).model
        q = response(s)["response"].quantities
        errs.append(float(q["c_R"].data) - m.lp)
        peak.append(float(q["peak_speed"].data) - m.lp)
    errs = np.abs(errs)
    assert errs[2] < errs[1] < errs[0] < 0.01 * m.lp
    assert errs[0] / errs[1] > 1.5 and 1.8 < errs[1] / errs[2] < 2.2, errs
    assert abs(peak[-1]) < errs[0]


def test_bcc_first_order_scheme_keeps_the_moment_identity_exactly(tmp_path):
    """mu = 0 without a limiter: the f-waves' slopes are +-c0 in every cell, the dissipative
    part of the fluctuations telescopes, and J grows by dz sum_i sxx_i dx exactly, so c_R = c0
    to round-off on any grid (7.10)."""
    s = point_scene(BCC, 60, tmp_path / "p.h5", depths=[10, 30, 60], limiter="none", dx=0.7)
    m = Plan(s).model
    q = response(s)["response"].quantities
    np.testing.assert_allclose(q["c_R_windows"].data, m.lp, rtol=1e-13)


@pytest.mark.parametrize("closure", [OSL_DIP, OSL_PEAK])
def test_response_is_mirror_symmetric_with_half_the_force_each_side(closure, tmp_path):
    s = point_scene(closure, 60, tmp_path / "p.h5", depths=[30, 60])
    m = Plan(s).model
    q = response(s)["response"].quantities
    G = q["G"].data
    np.testing.assert_allclose(G, G[:, ::-1], rtol=0, atol=1e-13 * np.abs(G).max())
    right = G[:, m.centre:].sum(axis=1) * m.dx
    np.testing.assert_allclose(right, 0.5, atol=1e-13)
    np.testing.assert_allclose(q["peak_right"].data, -q["peak_left"].data, rtol=1e-12)


def test_first_order_response_superposes_on_the_weight(tmp_path):
    """Without a limiter the scheme is linear: the differential response on top of the pile's
    weight equals the point response to round-off (the limited scheme is not: 7.10)."""
    G = {}
    for bg in ("none", "body"):
        obs = "response = true" if bg == "none" else 'response = { background = "body" }'
        s = point_scene(OSL_DIP, 80, tmp_path / f"{bg}.h5", depths=[40, 80], observables=obs, limiter="none")
        G[bg] = response(s)["response"].quantities["G"].data
    rho_z = 80 * Plan(s).model.dz
    np.testing.assert_allclose(G["body"], G["none"], rtol=0, atol=1e-12 * rho_z)


def test_frozen_disorder_apex_rays_follow_the_homogenised_closure(tmp_path):
    """c_R of the apex rays in a frozen x-layered OSL wedge against the homogenised closure
    c0^2 / <(1+v)^-1> with the same mu: within 4 standard errors plus the scheme's own error
    without noise on the same grid and window (seeded)."""
    noise = 'noise = {amplitude = 0.4, ell = 4, tau = "frozen"}'
    s = point_scene(OSL_DIP + "\n" + noise, 200, tmp_path / "p.h5", depths=[25, 50, 100, 150, 200],
                    ensemble="realisations = 512\nblock = 16\nseed = 11", courant=0.8)
    plan = Plan(s)
    sections = response(s)
    q = sections["response"]
    assert sections["diagnostics"].quantities["conservation"].data.max() < ROUNDOFF
    c, se = float(q.quantities["c_R"].data), float(q.quantities["c_R"].stderr)
    resp = plan.observable("response")
    clean = float(resp.speeds(plan.baseline()["response"], [resp.c_window])[0])
    hom = osl_homogenised_slopes(s.model.c0sq, s.model.mu, 0.4)[0]
    lp = characteristic_slopes_c0sq(s.model.c0sq, s.model.mu)[0]
    assert resp.c_window[0] >= plan.model.ray_transient() > 0
    assert abs(c - hom) < 4 * se + abs(clean - lp), (c, se, hom, clean, lp)
    assert lp - hom > 10 * se          # the disorder's shift is resolved
    theory = [r for r in q.rows if r.label.startswith("c_R theory: homogenised OSL")]
    assert len(theory) == 1 and theory[0].value == pytest.approx(hom, rel=1e-14)


def test_homogenised_closure_of_uniform_cells():
    """c0^2 / <(1+v)^-1> for v ~ U[-eps, eps] by quadrature, and the slopes' root property."""
    from scipy.integrate import quad

    eps, c0sq, mu = 0.4, 0.7, -0.5
    inv = quad(lambda v: 1.0 / (1.0 + v), -eps, eps)[0] / (2 * eps)
    lp, lm = osl_homogenised_slopes(c0sq, mu, eps)
    c2 = c0sq / inv
    assert lp * lp - mu * lp - c2 == pytest.approx(0.0, abs=1e-14)
    assert lm * lm - mu * lm - c2 == pytest.approx(0.0, abs=1e-14)
    assert osl_homogenised_slopes(c0sq, mu, 0.0) == characteristic_slopes_c0sq(c0sq, mu)


# ----------------------------------------------------------------------------- a force on the flank

def flank_scene(model, depth, depths, path, x0, **kw):
    s = point_scene(model, depth, path, depths=depths, **kw)
    return s.replace(load=dataclasses.replace(s.load, point_x=x0))


@pytest.mark.parametrize("noise", ["", 'noise = {amplitude = 0.3, ell = 3, tau = 5}'])
@pytest.mark.parametrize("x0", [40.0, -33.3])
def test_kernel_equals_numpy_march_with_a_flank_force(noise, x0, tmp_path):
    """The force enters the cell holding x0 at the first layer with that cell wholly inside the
    pile; the numpy march with the same row at the same layer gives the same bits."""
    s = flank_scene(OSL_DIP + "\n" + noise, 60, [60], tmp_path / "f.h5", x0, courant=0.8)
    m = model_for(s)       # the kernel only: past the axis too
    j, n0 = m.load_site, m.inject_layer
    assert m.x()[j] - 0.5 * m.dx <= x0 < m.x()[j] + 0.5 * m.dx
    outer = abs(m.x()[j]) + 0.5 * m.dx
    assert outer <= s.model.c * n0 * m.dz + 1e-12 and outer > s.model.c * (n0 - 1) * m.dz
    assert_kernel_equals_twin(s, m, 2, 3, (0, n0, n0 + 1, 60))


@pytest.mark.parametrize("closure", [OSL_DIP, OSL_PEAK])
@pytest.mark.parametrize("x0", [60.0, -60.0])
def test_flank_force_splits_with_the_closure_weights_and_rays(closure, x0, tmp_path):
    """Before its inward ray reaches the axis, a flank force's response is the bulk OSL's:
    rays of slopes l+ and l- (mirrored left of the axis) with weights -l-/(l+ - l-) and
    l+/(l+ - l-). The f-waves split the force exactly along the closure's eigenvectors and
    each family moves only its own way, so the weights hold to round-off at every depth (the
    force's cell counted half); the slopes and c_R from the growth of J (c0 = sqrt(-l+ l-)) to
    the grid's error."""
    m = model_for(flank_scene(closure, 400, [400], tmp_path / "probe.h5", x0))     # unchecked: for its layers
    n0, na = m.inject_layer, m.axis_layer()
    depths = [int(n0 + (na - n0) * f) for f in (0.4, 0.6, 0.8, 1.0)]
    s = flank_scene(closure, na + 5, depths, tmp_path / "f.h5", x0)
    m = Plan(s).model
    assert m.axis_layer() == na and m.inject_layer == n0
    q = response(s)["response"].quantities
    rp, rm, wp, wm = m.osl_rays()
    np.testing.assert_allclose(q["weight_right"].data, wp, rtol=0, atol=1e-12)
    np.testing.assert_allclose(q["weight_left"].data, wm, rtol=0, atol=1e-12)
    scale = m.dx / m.dz
    assert float(q["ray_slope_right"].data) == pytest.approx(rp * scale, abs=0.02)
    assert float(q["ray_slope_left"].data) == pytest.approx(rm * scale, abs=0.02)
    assert float(q["c_R"].data) == pytest.approx(math.sqrt(s.model.c0sq), abs=0.01)
    assert (x0 > 0) == (abs(rp) < abs(rm)) if closure == OSL_DIP else True


def test_flank_c_R_converges_to_c0(tmp_path):
    """Away from the axis the limited scheme's c_R error falls faster than first order
    (observed orders 2.1 and 1.6 on dx = 1, 1/2, 1/4 at fixed physical x0 and depths)."""
    errs = []
    for k in (1, 2, 4):
        s = flank_scene(OSL_DIP, 100 * k, [70 * k, 100 * k], tmp_path / f"f{k}.h5", 60.0, dx=1.0 / k)
        errs.append(abs(float(response(s)["response"].quantities["c_R"].data) - math.sqrt(s.model.c0sq)))
    assert errs[0] < 1e-3 and errs[0] / errs[1] > 2.5 and errs[1] / errs[2] > 2.5, errs


@pytest.mark.parametrize("load,observables,key", [
    ("point = 1.0\npoint_x = 60.0", "depths = [30, 80]\nresponse = true", "observables.depths: the force at x"),
    ("point = 1.0\npoint_x = 60.0", "depths = [60, 200]\nresponse = true", "cells of the axis at layer"),
    ("point = 1.0\npoint_x = 60.0", "depths = [60, 80]\nresponse = true\nnegative = true", "observables.negative"),
    ("point = 1.0\npoint_x = 500.0", "depths = [199]\nresponse = true", "load.point_x: the force"),
    ("point_x = 60.0", "depths = [60, 80]\nprofile = true", "load.point_x: places a point force"),
])
def test_bad_flank_scenes_name_the_key(load, observables, key):
    text = scene_text(f'kind = "pile"\nphi = 30.0\n{OSL_DIP}\ncourant = 0.9', lattice="width = 600\ndepth = 200",
                      load=f"gravity = 1.0\n{load}", observables=observables)
    with pytest.raises(SceneError) as e:
        prepare(parse_scene(text, source="bad.toml"))
    assert key in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_point_x_is_only_for_piles():
    with pytest.raises(SceneError, match="load.point_x: places a point force on a pile's flank"):
        parse_scene(scene_text('kind = "wave"', load="point = 1.0\npoint_x = 3.0"))


def test_light_cone_of_the_apex_force_is_symmetric_and_its_levels_are_per_length(tmp_path):
    """negative = true with an apex force counts the cells whose centres lie in |x| <= l+ z, as
    many each side of the axis, and its -10% level is of F spread over the cone's length."""
    s = point_scene(OSL_DIP, 60, tmp_path / "p.h5", depths=[30, 60], observables="response = true\nnegative = true",
                    dx=0.5)
    plan = Plan(s)
    m, neg = plan.model, plan.observable("negative")
    x = m.x()
    for n in (1, 30, 60):
        i0, i1 = m.light_cone(n)
        assert m.centre - i0 == i1 - m.centre
        inside = np.abs(x) <= m.lp * n * m.dz + 1e-12
        assert np.flatnonzero(inside).tolist() == list(range(i0, i1))
        assert neg.mean_stress("point", n) * (i1 - i0) * m.dx == pytest.approx(1.0, rel=1e-15)
    q = response(s)["negative"].quantities
    assert np.all(q["point_stress"].data == 0.0)        # no noise: the response is positive
