"""Checks of the stochastic wave equation: c_R against eps for frozen and block noise
(E10 estimator), white noise (E9), ray peaks and their broadening against the
same-scheme noiseless run."""
import math

import numpy as np

from .core import (TRUNCATION_FRACTION, Row, _common_validity, _e10_measure, _eps_label, _fake, _obs,
                   _section, clean_changes, jackknife, slope, widths)


# ---- c_R from E10, frozen noise

FROZEN_EPS = {"quick": [0.1, 0.3, 0.5, 0.7, 0.9],
              "full": [0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9]}


def _scenes_cR_frozen(mode):
    return [(f"cR_frozen_eps{_eps_label(e)}", "wave_cR_frozen.toml",
             {"model.noise.amplitude": e, "ensemble.seed": 1010 + k}) for k, e in enumerate(FROZEN_EPS[mode])]



def _analyse_cR_frozen(runs, mode):
    from .. import theory as T

    rows, data = [], {"eps": [], "shift": [], "shift_se": [], "hom": [], "second": [], "negative": [],
                      "negative_se": [], "window_shift": [], "window_se": []}
    for label, run in runs.items():
        w = run.plan.scene.model
        eps, ell, r = w.noise, w.ell, w.courant
        vb = T.vbar2_uniform(eps)
        windows, val, err = _e10_measure(run)
        n0, n1 = windows[-1]
        shift, se = float(val[-1]), float(err[-1])
        hom = 1.0 - T.cR_homogenised(eps) ** 2
        second = T.e10_window(T.e10_shift_lattice(vb, r, ell, 0, n1), n0, n1)
        ok, why = _common_validity(run)
        c0_cells = r
        transient = n0 >= 4 * ell / c0_cells
        q = f"c_R/c0 (E10, layers {n0 + 1}-{n1}), eps={eps:g}"
        meas, mse = math.sqrt(1 - shift), 0.5 * se / math.sqrt(1 - shift)
        rows.append(Row("cR_frozen", q, meas, mse, math.sqrt(1 - hom), "homogenised 1/<(1+v)^-1> (exact, k->0)",
                        valid=ok and transient, scene=label,
                        reason=why or ("" if transient else f"window starts before 4 ell/c0 = {4 * ell / c0_cells:g} layers")))
        trunc = abs(hom - second)
        in2 = ok and 0.5 * trunc / math.sqrt(1 - shift) <= TRUNCATION_FRACTION * mse
        rows.append(Row("cR_frozen", q, meas, mse, math.sqrt(1 - second), "second order on the grid",
                        valid=in2, scene=label, reason=why or ("" if in2 else
                        f"next order (exact: homogenised - 2nd = {hom - second:.2g} in 1-c^2/c0^2) exceeds half the error")))
        neg = _section(run.sections, "negative").quantities["point_stress"]
        rows.append(Row("cR_frozen", f"negative stress in light cone, n={run.plan.depths[-1]}, eps={eps:g}",
                        float(neg.data[-1]), float(neg.stderr[-1]), role="measurement", scene=label))
        for k, v in (("eps", eps), ("shift", shift), ("shift_se", se), ("hom", hom), ("second", second),
                     ("negative", float(neg.data[-1])), ("negative_se", float(neg.stderr[-1])),
                     ("window_shift", val), ("window_se", err)):
            data[k].append(v)
    e = np.linspace(0.0, 0.95, 96)
    data["curve_eps"] = e
    data["curve_hom"] = 1.0 - T.cR_homogenised(e) ** 2
    data["curve_second"] = T.vbar2_uniform(e)
    data["windows"] = np.array(windows)
    return rows, data


# ---- c_R from E10, block noise

BLOCK_POINTS = {"quick": [(0.1, 4), (0.2, 4), (0.3, 4), (0.5, 4), (0.7, 4), (0.3, 2), (0.1, 16), (0.3, 16)],
                "full": [(e, t) for t in (2, 4, 16) for e in (0.05, 0.1, 0.2, 0.3, 0.5, 0.7)]}


def _scenes_cR_block(mode):
    return [(f"cR_block_tau{t}_eps{_eps_label(e)}", "wave_cR_block.toml",
             {"model.noise.amplitude": e, "model.noise.tau": t, "ensemble.seed": 1020 + k})
            for k, (e, t) in enumerate(BLOCK_POINTS[mode])]


def block_truncation(eps, r, ell, tau):
    """Estimated next-order term of the second-order block shift: the exact frozen one
    (homogenised - vbar2) times the square of the block-to-frozen ratio at second order
    (assumed; it bounds the measured fourth order by a factor ~2 at tau = 4 and 16)."""
    from .. import theory as T

    vb = T.vbar2_uniform(eps)
    if vb == 0:
        return 0.0
    ratio = T.e10_shift_stationary(vb, r, ell, tau) / vb
    return abs(1.0 - T.cR_homogenised(eps) ** 2 - vb) * ratio**2


def _analyse_cR_block(runs, mode):
    from .. import theory as T

    rows = []
    data = {"eps": [], "tau": [], "shift": [], "shift_se": [], "second": [], "si": [], "cells": [],
            "continuum_lattice": []}
    for label, run in runs.items():
        w = run.plan.scene.model
        eps, ell, tau, r = w.noise, w.ell, w.tau, w.courant
        vb = T.vbar2_uniform(eps)
        windows, val, err = _e10_measure(run)
        n0, n1 = windows[-1]
        shift, se = float(val[-1]), float(err[-1])
        second = T.e10_window(T.e10_shift_lattice(vb, r, ell, tau, n1), n0, n1)
        ok, why = _common_validity(run)
        trunc = block_truncation(eps, r, ell, tau)
        meas, mse = math.sqrt(1 - shift), 0.5 * se / math.sqrt(1 - shift)
        in2 = ok and 0.5 * trunc / meas <= TRUNCATION_FRACTION * mse
        q = f"c_R/c0 (E10, layers {n0 + 1}-{n1}), eps={eps:g} tau={tau}"
        rows.append(Row("cR_block", q, meas, mse, math.sqrt(1 - second), "second order on the grid",
                        valid=in2, scene=label, reason=why or ("" if in2 else f"estimated next order {trunc:.2g} in "
                                                  f"1-c^2/c0^2 exceeds half the error")))
        si = T.cR_block(vb, r, ell, tau)
        cells = T.cR_cells_block(vb, r, ell, tau)
        cont = T.cR_bourret(r, T.spectrum_lattice_cells(vb, ell), T.time_block(tau))
        if (eps, tau) in ((0.2, 4), (0.3, 2)):
            for name, pred in (("PHYSICS.md 1 - vbar2[1 - Si(A)/A] (flat spectrum)", si),
                               ("continuum cells (1-|t|/tau)(1-|x|/ell)", cells),
                               ("continuum time, lattice cells spectrum", cont)):
                rows.append(Row("cR_block", q, meas, mse, pred, name, valid=in2, role="reference", scene=label,
                                reason="" if in2 else "second order out of range"))
        for k, v in (("eps", eps), ("tau", tau), ("shift", shift), ("shift_se", se), ("second", second),
                     ("si", 1 - si**2), ("cells", 1 - cells**2), ("continuum_lattice", 1 - cont**2)):
            data[k].append(v)
    e = np.linspace(0.0, 0.8, 81)
    data["curve_eps"] = e
    taus = sorted(set(data["tau"]))
    data["curve_tau"] = np.array(taus)
    data["curve_second"] = np.array([[T.e10_shift_stationary(T.vbar2_uniform(x), 0.5, 4, t) for x in e]
                                     for t in taus])
    data["curve_si"] = np.array([[1 - T.cR_block(T.vbar2_uniform(x), 0.5, 4, t) ** 2 for x in e] for t in taus])
    data["curve_cells"] = np.array([[1 - T.cR_cells_block(T.vbar2_uniform(x), 0.5, 4, t) ** 2 for x in e]
                                    for t in taus])
    return rows, data


# ---- white noise, E9

def _scenes_white(mode):
    return [("white", "wave_white.toml", {}), ("white_clean", "wave_white.toml", clean_changes("wave_white.toml"))]


def _analyse_white(runs, mode):
    run, clean = runs["white"], runs["white_clean"]
    rows = []
    ok, why = _common_validity(run)
    windows, val, err = _e10_measure(run)
    n0, n1 = windows[-1]
    rows.append(Row("white", f"1 - c_R^2/c0^2 (E10, layers {n0 + 1}-{n1})", float(val[-1]), float(err[-1]),
                    0.0, "E9: <sum v s> = 0 exactly", valid=ok, reason=why))
    resp, resp0 = _obs(run.plan, "response"), _obs(clean.plan, "response")
    c, ce = jackknife(run.result, "response", lambda t: np.array([resp.ray_speed(t)]))
    c0 = resp0.ray_speed(clean.result.merged()["response"])
    rows.append(Row("white", "c_R(peaks) / c_R(same scheme, no noise)", float(c[0] / c0), float(ce[0] / c0),
                    1.0, "E9: <G> is the noiseless scheme's", valid=ok, reason=why))
    g = _section(run.sections, "response").quantities
    data = {"growth_rate": float(g["variance_growth_rate"].data[0]), "snr": g["snr"].data,
            "depth": np.asarray(run.plan.depths), "window_shift": val, "window_se": err,
            "windows": np.array(windows), "c_ratio": float(c[0] / c0), "c_ratio_se": float(ce[0] / c0)}
    return rows, data



# ---- peaks and broadening

def _scenes_peaks(mode):
    return [("peaks", "wave_peaks.toml", {}), ("peaks_clean", "wave_peaks.toml", clean_changes("wave_peaks.toml")),
            ("broadening", "wave_broadening.toml", {}),
            ("broadening_clean", "wave_broadening.toml", clean_changes("wave_broadening.toml"))]


def _peak_predictions(run, vbar2):
    """Peak table and c_R of the lattice Bourret mean response for this scene."""
    from .. import theory as T

    w, plan = run.plan.scene.model, run.plan
    G = T.bourret_mean_response(w.courant, plan.point_profile() / plan.scene.load.point, plan.depths,
                                vbar2, w.ell, w.tau, cells="fixed")
    resp = _obs(plan, "response")
    fake = _fake("G", G)
    return resp.peak_table(fake), resp.ray_speed(fake), G


def _analyse_peaks(runs, mode):
    from .. import theory as T

    rows, data = [], {}
    for name in ("peaks", "broadening"):
        run, clean = runs[name], runs[name + "_clean"]
        ok, why = _common_validity(run)
        w = run.plan.scene.model
        vb = T.vbar2_uniform(w.noise)
        vb_hom = 1.0 - T.cR_homogenised(w.noise) ** 2   # k -> 0 resummed (frozen only)
        resp, resp0 = _obs(run.plan, "response"), _obs(clean.plan, "response")
        depths = np.asarray(run.plan.depths, float)
        t0 = resp0.peak_table(clean.result.merged()["response"])
        c0 = resp0.ray_speed(clean.result.merged()["response"])
        w0sq = widths(t0) ** 2

        def est(t):
            tab = resp.peak_table(t)
            dw2 = widths(tab) ** 2 - w0sq
            return np.concatenate([[resp.ray_speed(t) / c0, slope(depths, dw2)], dw2, widths(tab)])
        val, err = jackknife(run.result, "response", est)
        tab_b, c_b, G_b = _peak_predictions(run, vb)
        tab_h, c_h, _ = _peak_predictions(run, vb_hom)
        dw2_b, dw2_h = widths(tab_b) ** 2 - w0sq, widths(tab_h) ** 2 - w0sq
        pred_c, trunc_c = c_b / c0, abs(c_h - c_b) / c0
        pred_s, trunc_s = slope(depths, dw2_b), abs(slope(depths, dw2_h) - slope(depths, dw2_b))
        gamma_formula = T.gamma_bourret(w.courant, T.spectrum_lattice_cells(vb, w.ell),
                                        T.time_frozen() if w.frozen else T.time_block(w.tau))
        wl = run.plan.scene.load.point_width
        tag = f"eps={w.noise:g} ell={w.ell} w={wl:g}"
        if name == "peaks":
            inc = ok and trunc_c <= TRUNCATION_FRACTION * err[0]
            rows.append(Row("peaks", f"c_R(peaks)/c_R(no noise), {tag}", float(val[0]), float(err[0]), pred_c,
                            "lattice Bourret, engine cells", valid=inc, reason=why or ("" if inc else
                            f"next order (k->0 resummation moves it by {trunc_c:.2g}) exceeds half the error")))
            rows.append(Row("peaks", f"c_R(peaks)/c_R(no noise), {tag}", float(val[0]), float(err[0]),
                            T.cR_frozen(vb), "PHYSICS.md sqrt(1 - vbar2) (k->0)", role="reference",
                            valid=ok, reason=why))
        ins = ok and trunc_s <= TRUNCATION_FRACTION * err[1]
        rows.append(Row(name, f"broadening 2 Gamma: w^2 - w0^2 = 2 Gamma n, {tag}", float(val[1]), float(err[1]), pred_s,
                        "lattice Bourret, engine cells", valid=ins, reason=why or ("" if ins else
                        f"next order (k->0 resummation moves it by {trunc_s:.2g}) exceeds half the error")))
        # PHYSICS.md's Gamma is the k -> 0 limit: meant for loads much wider than the cells
        wide = wl >= 4 * w.ell
        rows.append(Row(name, f"broadening 2 Gamma: w^2 - w0^2 = 2 Gamma n, {tag}", float(val[1]), float(err[1]),
                        2 * gamma_formula, "PHYSICS.md 2 Gamma, Gamma = c0 vbar2 ell/4 (k->0)",
                        role="check" if wide else "reference", valid=ok,
                        reason=why or ("" if wide else "k->0 formula; the load is not wider than 4 cells")))
        nd = len(depths)
        data[name] = {"title": f"{name}: {tag}", "depth": depths, "dw2": val[2:2 + nd], "dw2_se": err[2:2 + nd], "dw2_bourret": dw2_b,
                      "dw2_hom": dw2_h, "dw2_formula": 2 * gamma_formula * depths, "width": val[2 + nd:],
                      "width_se": err[2 + nd:], "width_clean": widths(t0), "c_ratio": val[0],
                      "c_ratio_se": err[0], "c_ratio_bourret": pred_c,
                      "G": _section(run.sections, "response").quantities["G"].data,
                      "G_se": _section(run.sections, "response").quantities["G"].stderr, "G_bourret": G_b,
                      "G_clean": _section(clean.sections, "response").quantities["G"].data,
                      "x": _section(run.sections, "response").quantities["x"].data}
        if name == "peaks":
            neg = _section(run.sections, "negative").quantities["point_stress"]
            rows.append(Row("peaks", f"negative stress in light cone, n={int(depths[-1])}, {tag}",
                            float(neg.data[-1]), float(neg.stderr[-1]), role="measurement"))
    return rows, data
