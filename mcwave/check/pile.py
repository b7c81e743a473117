"""Checks of the sandpile: the BCC wedge at the slip plane against its exact statements (the base
load, the plastic edge on the apex ray; docs/physics.md 7.4, 7.8), and the IFE limit states
(7.9): the passive solution's base load and where the simulated BCC profile lies outside the
band between active and passive; a point force on an OSL wedge (7.10)."""
import math

import numpy as np

from .core import Row, _common_validity, _obs, _section, dims_table

PILE_DIMS = dims_table({("xi",): "xi szz ife_active ife_passive"})
LOAD_ROUNDOFF = 1e-12     # relative: the march's load identity holds to round-off
SOLVER_TOL = 1e-10        # the IFE solver's tolerance on its exact identities


def _scenes_pile(mode):
    return [("pile_bcc", "pile_bcc.toml", {})]


def _analyse_pile(runs, mode):
    from ..theory.pile_ife import ife_bounds, ife_passive_profile, ife_passive_similarity
    from ..theory.pile_numerics import ife_active_profile

    run = runs["pile_bcc"]
    ok, why = _common_validity(run)
    sec = _section(run.sections, "profile")
    q, a = sec.quantities, sec.attrs
    n = int(run.plan.depths[-1])
    tag = f"BCC wedge at the slip plane, phi = {a['phi_deg']:.3g} deg, n={n}"
    load = float(q["load"].data[-1] + q["surface_loss"].data[-1])
    exact = float(q["load_exact"].data[-1])
    rows = [Row("pile", f"base load + surface loss / (rho c z^2), {tag}", load / exact, 0.0, 1.0,
                "E7: the weight, exact", se_theory=LOAD_ROUNDOFF, valid=ok, reason=why, scene="pile_bcc")]
    z, c = float(q["z"].data[-1]), float(a["c"])
    cell = float(a["dx"]) / (c * z)
    rows.append(Row("pile", f"plastic edge x/(c z) (Y >= 1 - {a['yield_tolerance']:g} outward), {tag}",
                    float(q["plastic_edge"].data[-1]), 0.0, math.sqrt(float(a["c0sq"])) / c,
                    "7.8: the apex ray |x| = c0 z, exact (to one cell)", se_theory=cell, valid=ok, reason=why,
                    scene="pile_bcc"))
    phi = math.radians(float(a["phi_deg"]))
    sim = ife_passive_similarity(phi)
    ife = "7.9: the passive IFE solution"
    # (Y = 1 holds by construction and the solver refuses a traction jump above 1e-10: the base
    # load, a quadrature of the solution, is the passive state's one independent exact row)
    rows.append(Row("pile", "IFE passive: base load 2 int szz dx / (rho c z^2)", sim["load"] / sim["c"], 0.0, 1.0,
                    f"{ife}, exact", se_theory=SOLVER_TOL))
    # the simulated BCC profile against the band between the IFE states, on x > 0
    xi = q["xi"].data[-1]
    szz = q["szz"].data[-1] / (float(a["rho"]) * z)
    right = (xi > 0.0) & (xi < 1.0)
    x = xi[right] * c
    act = ife_active_profile(x, 1.0, phi, 1.0)[0]
    pas = ife_passive_profile(x, 1.0, phi, 1.0)[0]
    gap = np.minimum(act, pas) - szz[right]
    b = ife_bounds(phi)
    lo, hi = b["outside"][0] if b["outside"] else (math.nan, math.nan)
    rows.append(Row("pile", f"largest distance of BCC below both IFE states / (rho z), {tag}",
                    float(max(gap.max(), 0.0)), 0.0, b["max_excursion"],
                    f"7.9: closed form, below both on |x|/(c z) = {lo:.3f}-{hi:.3f}", role="measurement",
                    valid=ok, reason=why, scene="pile_bcc"))
    data = {"xi": xi[right], "szz": szz[right], "ife_active": act, "ife_passive": pas}
    return rows, data


POINT_DIMS = dims_table({("x",): "x G G_fine"})
RICHARDSON_NEXT = 0.25    # the next order of the two-grid extrapolation, as a fraction of the grids' gap
FLANK_X = 60.0            # the flank force's x on the check's wedge (its inward ray stays clear of the axis)
WEIGHT_ROUNDOFF = 1e-12   # the flank force's split between its two rays is exact (docs/physics.md 7.10)


def _scenes_pile_point(mode):
    fine = {"model.dx": 0.5, "lattice.width": 552, "lattice.depth": 200, "observables.depths": [50, 100, 150, 200],
            "ensemble.realisations": 1}
    flank = {"load.point_x": FLANK_X, "observables.depths": [60, 80, 100], "ensemble.realisations": 1}
    flank_fine = {**fine, **flank, "observables.depths": [120, 160, 200]}
    return [("pile_point", "pile_osl_point.toml", {"ensemble.realisations": 1}),
            ("pile_point_fine", "pile_osl_point.toml", fine),
            ("pile_point_frozen", "pile_osl_point_frozen.toml", {}),
            ("pile_point_flank", "pile_osl_point.toml", flank),
            ("pile_point_flank_fine", "pile_osl_point.toml", flank_fine)]


def _c_R(run):
    q = _section(run.sections, "response").quantities
    return float(q["c_R"].data), float(q["c_R"].stderr)


def _analyse_pile_point(runs, mode):
    """The apex rays of an OSL wedge (docs/physics.md 7.10): without noise, c_R from two grids
    extrapolated to dx -> 0 against l+ of the closure; with frozen noise, c_R against the
    homogenised closure, allowing the scheme's own error on the same grid and window (its
    baseline without noise against l+); the apex force conserved to round-off (E7)."""
    from ..theory.pile import characteristic_slopes_c0sq, osl_homogenised_slopes

    coarse, fine, frozen = runs["pile_point"], runs["pile_point_fine"], runs["pile_point_frozen"]
    s = coarse.plan.scene.model
    lp = characteristic_slopes_c0sq(s.c0sq, s.mu)[0]
    tag = f"OSL wedge mu={s.mu:g}, phi={math.degrees(math.atan(1.0 / s.c)):.3g} deg"
    ok, why = _common_validity(coarse)
    ok_f, why_f = _common_validity(fine)
    c1, c2 = _c_R(coarse)[0], _c_R(fine)[0]
    rich = 2.0 * c2 - c1
    rows = [Row("pile_point", f"c_R of the apex rays, no noise, dx -> 0 from dx = {coarse.plan.model.dx:g} and "
                f"{fine.plan.model.dx:g}, {tag}", rich, 0.0, lp, "7.10: l+ of the closure, exact (continuum)",
                se_theory=RICHARDSON_NEXT * abs(c2 - c1), valid=ok and ok_f, reason=why or why_f, scene="pile_point"),
            Row("pile_point", f"c_R of the apex rays, no noise, dx = {coarse.plan.model.dx:g}, {tag}", c1, 0.0, lp,
                "7.10: l+; se_theory: the gap to dx/2 (first order in dx)", se_theory=abs(c2 - c1),
                role="reference", valid=ok, reason=why, scene="pile_point")]
    q = _section(coarse.sections, "response").quantities
    p1 = float(q["peak_speed"].data)
    p2 = float(_section(fine.sections, "response").quantities["peak_speed"].data)
    rows.append(Row("pile_point", f"peak speed of the apex rays, no noise, dx = {coarse.plan.model.dx:g}, {tag}", p1,
                    0.0, lp, "7.10: l+; se_theory: the gap to dx/2", se_theory=abs(p2 - p1), role="reference",
                    valid=ok, reason=why, scene="pile_point"))
    for label, run in (("pile_point", coarse), ("pile_point_frozen", frozen)):
        worst = float(np.max(_section(run.sections, "diagnostics").quantities["conservation"].data))
        rows.append(Row("pile_point", f"sum_i szz_i dx + surface loss = rho c z^2 + F: worst relative error, {label}",
                        worst, 0.0, 0.0, "E7 with the apex force, exact", se_theory=LOAD_ROUNDOFF, scene=label))
    # frozen noise: the homogenised closure
    f = frozen.plan.scene.model
    ok_n, why_n = _common_validity(frozen)
    resp = _obs(frozen.plan, "response")
    c, se = _c_R(frozen)
    hom = osl_homogenised_slopes(f.c0sq, f.mu, f.noise)[0]
    head = [tuple(resp.c_window)] if resp.c_window[0] is not None else []
    clean = float(resp.speeds(frozen.plan.baseline()["response"], head)[0]) if head else math.nan
    grid = abs(clean - characteristic_slopes_c0sq(f.c0sq, f.mu)[0])
    a, b = resp.c_window if head else (0, 0)
    t = frozen.plan.model.ray_transient()
    valid = ok_n and bool(head) and a >= t
    reason = why_n or ("" if valid else f"the window starts before the transient ({t} layers)")
    ftag = f"{tag}, eps={f.noise:g}, cells of {f.ell} sites, frozen, layers {a}-{b - 1}"
    rows.append(Row("pile_point", f"c_R of the apex rays, {ftag}", c, se, hom,
                    "7.10: homogenised OSL, c0^2 / <(1+v)^-1> (as k -> 0); se_theory: the scheme's own error "
                    "without noise on this grid and window", se_theory=grid, valid=valid, reason=reason,
                    scene="pile_point_frozen"))
    qf = _section(frozen.sections, "response").quantities
    rows.append(Row("pile_point", f"peak speed of the apex rays, {ftag}", float(qf["peak_speed"].data),
                    float(qf["peak_speed"].stderr), hom, "7.10: homogenised OSL (a k -> 0 statement, not the peaks')",
                    role="reference", valid=ok_n, reason=why_n, scene="pile_point_frozen"))
    rows += _flank_rows(runs["pile_point_flank"], runs["pile_point_flank_fine"], tag)
    m, mf = coarse.plan.model, fine.plan.model
    g = q["G"].data[-1]
    gf = np.interp(m.x(), mf.x(), _section(fine.sections, "response").quantities["G"].data[-1])
    return rows, {"x": m.x() / (lp * m.height), "G": g, "G_fine": gf}


def _flank_rows(run, fine, tag):
    """A force on the flank, no noise: the right ray's share against the closure's -l-/(l+ - l-)
    (exact on the grid), c_R on the finer grid against c0 = sqrt(-l+ l-), and the two rays'
    slopes against the closure (reference rows); the grids' gap is the error of both."""
    m = run.plan.model
    ok, why = _common_validity(run)
    q, qf = (_section(r.sections, "response").quantities for r in (run, fine))
    rp, rm, wp, _ = m.osl_rays()
    x, z = m.point_position()
    ftag = f"{tag}, force at x={x:g} z={z:.4g}, no noise"
    n = run.plan.depths[-1]
    rows = [Row("pile_point", f"right ray weight, n={n}, {ftag}", float(q["weight_right"].data[-1]), 0.0, wp,
                "7.10: -l-/(l+ - l-), exact (the f-waves split the force on the closure's eigenvectors)",
                se_theory=WEIGHT_ROUNDOFF, valid=ok, reason=why, scene="pile_point_flank")]
    c0 = m.mean_ray_speed(0, n)
    c1, c2 = float(q["c_R"].data), float(qf["c_R"].data)
    # away from the axis the error falls at order 1.6-2.1 (tests/test_pile_point.py), so the finer
    # grid's error is below its gap to the coarse one
    rows.append(Row("pile_point", f"c_R, dx = {fine.plan.model.dx:g}, {ftag}", c2, 0.0, c0,
                    "7.10: c0 = sqrt(-l+ l-) of the closure (continuum); se_theory: the gap to dx = "
                    f"{m.dx:g} (order >= 1)", se_theory=abs(c2 - c1), valid=ok, reason=why,
                    scene="pile_point_flank_fine"))
    scale = m.dx / m.dz
    for side, closure in (("right", rp), ("left", rm)):
        v, vf = float(q[f"ray_slope_{side}"].data), float(qf[f"ray_slope_{side}"].data)
        rows.append(Row("pile_point", f"{side} ray slope, dx = {m.dx:g}, {ftag}", v, 0.0, closure * scale,
                        "7.10: the OSL closure's l+ and l-; se_theory: the gap to dx/2", se_theory=abs(vf - v),
                        role="reference", valid=ok, reason=why, scene="pile_point_flank"))
    return rows
