"""Checks of the sandpile: the BCC wedge at the slip plane against its exact statements (the base
load, the plastic edge on the apex ray; docs/physics.md 7.4, 7.8), and the IFE limit states
(7.9): the passive solution's own exact statements and where the simulated BCC profile lies
outside the band between active and passive."""
import math

import numpy as np

from .core import Row, _common_validity, _section, dims_table

PILE_DIMS = dims_table({("xi",): "xi szz ife_active ife_passive"})
LOAD_ROUNDOFF = 1e-12     # relative: the march's load identity holds to round-off
SOLVER_TOL = 1e-10        # the IFE solver's tolerance on its exact identities


def _scenes_pile(mode):
    return [("pile_bcc", "pile_bcc.toml", {})]


def _analyse_pile(runs, mode):
    from ..theory.pile_ife import ife_bounds, ife_passive_profile, ife_passive_similarity, yield_residual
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
    rows += [Row("pile", "IFE passive: base load 2 int szz dx / (rho c z^2)", sim["load"] / sim["c"], 0.0, 1.0,
                 f"{ife}, exact", se_theory=SOLVER_TOL),
             Row("pile", "IFE passive: max |Y - 1| (Mohr-Coulomb everywhere)", yield_residual(sim, phi), 0.0, 0.0,
                 f"{ife}, exact", se_theory=SOLVER_TOL),
             Row("pile", "IFE passive: traction jump on the matching plane", sim["traction_mismatch"], 0.0, 0.0,
                 f"{ife}, exact", se_theory=SOLVER_TOL)]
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
