"""Checks of the stochastic wave equation: c_R against eps for frozen and block noise and
under white noise (E9), from second moments on the response's own windows against
theory.wave_ray_speed on the same layers; ray peaks and their broadening against the
same scheme without noise (the baseline every run stores)."""
import math

import numpy as np

from .core import (
    TRUNCATION_FRACTION,
    Row,
    _common_validity,
    _eps_label,
    _fake,
    _obs,
    _section,
    dims_table,
    jackknife,
    ray_speeds,
    resolved_depths,
    slope,
    widths,
)

WINDOWS = {("window", "bound"): "windows"}       # (a, b] of each window of the response
CR_FROZEN_DIMS = dims_table({("point",): "eps shift shift_se hom second negative negative_se",
                             ("point", "window"): "window_c window_c_se", **WINDOWS,
                             ("curve_eps",): "curve_eps curve_hom curve_second"})
CR_BLOCK_DIMS = dims_table({("point",): "eps tau shift shift_se second si cells continuum_lattice",
                            ("curve_eps",): "curve_eps", ("curve_tau",): "curve_tau",
                            ("curve_tau", "curve_eps"): "curve_second curve_si curve_cells"})
WHITE_DIMS = dims_table({("depth",): "depth snr", ("window",): "window_c window_c_se", **WINDOWS})
# peaks: depth, dw2, ... at the resolved depths only; G at every recorded depth
PEAKS_DIMS = dims_table({("depth",): "depth dw2 dw2_se dw2_bourret dw2_hom dw2_formula width width_se width_clean",
                         ("recorded_depth", "x"): "G G_se G_bourret G_clean", ("x",): "x"})


def _cR_rows(check, label, run, what):
    """c_R/c0 on the headline window of the run's response, against every prediction of
    theory.wave_ray_speed for the same layers, each with its own validity gate. Returns
    (rows, measurement): measurement holds the windows, c_R/c0 on each, and the predictions
    {name: (value, valid)}."""
    from ..theory import wave_ray_speed

    w = run.plan.scene.model
    windows, val, err, headline = ray_speeds(run)
    ok, why = _common_validity(run)
    meas = {"windows": np.array(windows), "window_c": val, "window_c_se": err, "predictions": {}}
    if not headline:
        reason = _obs(run.plan, "response").c_window[1]
        return [Row(check, f"c_R/c0 (second moments), {what}", math.nan, math.nan, math.nan, "no window",
                    valid=False, reason=reason, scene=label)], meas
    a, b = windows[-1]
    c, se = float(val[-1]), float(err[-1])
    q = f"c_R/c0 (second moments, layers {a}-{b - 1}), {what}"
    rows = []
    for name, pred, _, valid, reason in wave_ray_speed(w.law, w.courant, w.ell, w.tau, a, b, se):
        rows.append(Row(check, q, c, se, pred, name, valid=ok and valid, reason=why or reason, scene=label))
        meas["predictions"][name] = (pred, valid)
    meas.update(c=c, c_se=se)
    return rows, meas


def _prediction(meas, start):
    """(value, valid) of the prediction whose name starts with `start`, (nan, False) if none."""
    return next((v for k, v in meas["predictions"].items() if k.startswith(start)), (math.nan, False))


def _shift(c):
    """1 - c^2/c0^2 from c/c0."""
    return 1.0 - np.asarray(c, float) ** 2


def _negative_row(check, run, label, tag):
    neg = _section(run.sections, "negative").quantities["point_stress"]
    row = Row(check, f"negative stress in light cone, n={run.plan.depths[-1]}, {tag}", float(neg.data[-1]),
              float(neg.stderr[-1]), role="measurement", scene=label)
    return row, float(neg.data[-1]), float(neg.stderr[-1])


# ---- frozen noise

FROZEN_EPS = {"quick": [0.1, 0.3, 0.5, 0.7, 0.9],
              "full": [0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9]}


def _scenes_cR_frozen(mode):
    return [(f"cR_frozen_eps{_eps_label(e)}", "wave_cR_frozen.toml",
             {"model.noise.amplitude": e, "ensemble.seed": 1010 + k}) for k, e in enumerate(FROZEN_EPS[mode])]


def _analyse_cR_frozen(runs, mode):
    from .. import theory as T

    rows = []
    data = {k: [] for k in ("eps", "shift", "shift_se", "hom", "second", "negative", "negative_se",
                            "window_c", "window_c_se")}
    for label, run in runs.items():
        eps = run.plan.scene.model.noise
        new, m = _cR_rows("cR_frozen", label, run, f"eps={eps:g}")
        rows += new
        neg, f, fe = _negative_row("cR_frozen", run, label, f"eps={eps:g}")
        rows.append(neg)
        for k, v in (("eps", eps), ("shift", _shift(m.get("c", math.nan))),
                     ("shift_se", 2 * m.get("c", math.nan) * m.get("c_se", math.nan)),
                     ("hom", _shift(_prediction(m, "homogenised")[0])), ("second", _shift(_prediction(m, "second")[0])),
                     ("negative", f), ("negative_se", fe), ("window_c", m["window_c"]),
                     ("window_c_se", m["window_c_se"])):
            data[k].append(v)
        data["windows"] = m["windows"]
    e = np.linspace(0.0, 0.95, 96)
    data["curve_eps"] = e
    data["curve_hom"] = 1.0 - T.cR_homogenised(e) ** 2
    data["curve_second"] = T.vbar2_uniform(e)
    return rows, data


# ---- block noise

BLOCK_POINTS = {"quick": [(0.1, 4), (0.2, 4), (0.3, 4), (0.5, 4), (0.7, 4), (0.3, 2), (0.1, 16), (0.3, 16)],
                "full": [(e, t) for t in (2, 4, 16) for e in (0.05, 0.1, 0.2, 0.3, 0.5, 0.7)]}
# where the continuum formulas of docs/physics.md (6.4) are set beside the grid theory (reference rows)
REFERENCE_POINTS = ((0.2, 4), (0.3, 2))


def _continuum_block(eps, r, ell, tau):
    """c_R/c0 of the continuum formulas for block noise: (name, value) pairs."""
    from .. import theory as T

    vb = T.vbar2_uniform(eps)
    return (("docs/physics.md 6.4: 1 - vbar2[1 - Si(A)/A] (flat spectrum)", T.cR_block(vb, r, ell, tau)),
            ("continuum cells (1-|t|/tau)(1-|x|/ell)", T.cR_cells_block(vb, r, ell, tau)),
            ("continuum time, lattice cells spectrum",
             T.cR_bourret(r, T.spectrum_lattice_cells(vb, ell), T.time_block(tau))))


def _scenes_cR_block(mode):
    return [(f"cR_block_tau{t}_eps{_eps_label(e)}", "wave_cR_block.toml",
             {"model.noise.amplitude": e, "model.noise.tau": t, "ensemble.seed": 1020 + k})
            for k, (e, t) in enumerate(BLOCK_POINTS[mode])]


def _analyse_cR_block(runs, mode):
    from .. import theory as T

    rows = []
    data = {k: [] for k in ("eps", "tau", "shift", "shift_se", "second", "si", "cells", "continuum_lattice")}
    for label, run in runs.items():
        w = run.plan.scene.model
        eps, tau = w.noise, w.tau
        new, m = _cR_rows("cR_block", label, run, f"eps={eps:g} tau={tau}")
        rows += new
        second, in2 = _prediction(m, "second")
        continuum = _continuum_block(eps, w.courant, w.ell, tau)
        if (eps, tau) in REFERENCE_POINTS and "c" in m:
            ok, why = _common_validity(run)
            for name, pred in continuum:
                rows.append(Row("cR_block", new[0].quantity, m["c"], m["c_se"], pred, name, valid=ok and in2,
                                role="reference", scene=label,
                                reason=why or ("" if in2 else "second order out of range")))
        for k, v in (("eps", eps), ("tau", tau), ("shift", _shift(m.get("c", math.nan))),
                     ("shift_se", 2 * m.get("c", math.nan) * m.get("c_se", math.nan)), ("second", _shift(second)),
                     ("si", _shift(continuum[0][1])), ("cells", _shift(continuum[1][1])),
                     ("continuum_lattice", _shift(continuum[2][1]))):
            data[k].append(v)
    e = np.linspace(0.0, 0.8, 81)
    data["curve_eps"] = e
    taus = sorted(set(data["tau"]))
    data["curve_tau"] = np.array(taus)
    data["curve_second"] = np.array([[T.e10_shift_stationary(T.vbar2_uniform(x), 0.5, 4, t) for x in e]
                                     for t in taus])
    data["curve_si"] = np.array([[_shift(T.cR_block(T.vbar2_uniform(x), 0.5, 4, t)) for x in e] for t in taus])
    data["curve_cells"] = np.array([[_shift(T.cR_cells_block(T.vbar2_uniform(x), 0.5, 4, t)) for x in e]
                                    for t in taus])
    return rows, data


# ---- truncated gaussian noise (docs/physics.md 9.5): the same theory with the sampled table's moments

GAUSSIAN = {"frozen": {"dist": "gaussian", "sigma": 0.2, "margin": 0.3, "ell": 4, "tau": "frozen"},
            "block": {"dist": "gaussian", "sigma": 0.06, "margin": 0.5, "ell": 4, "tau": 4}}
GAUSSIAN_DIMS = dims_table({("window",): "window_c window_c_se", **WINDOWS})


def _scenes_cR_gaussian(mode):
    return [("cR_gaussian_frozen", "wave_cR_frozen.toml", {"model.noise": GAUSSIAN["frozen"], "ensemble.seed": 1041}),
            ("cR_gaussian_block", "wave_cR_block.toml", {"model.noise": GAUSSIAN["block"], "ensemble.seed": 1042})]


def _analyse_cR_gaussian(runs, mode):
    rows, data = [], {}
    for name, noise in GAUSSIAN.items():
        label = f"cR_gaussian_{name}"
        tau = "frozen" if noise["tau"] == "frozen" else f"tau={noise['tau']}"
        new, m = _cR_rows("cR_gaussian", label, runs[label], f"gaussian sigma={noise['sigma']:g} "
                          f"|v| < {1 - noise['margin']:g}, ell={noise['ell']} {tau}")
        rows += new
        data[name] = {"windows": m["windows"], "window_c": m["window_c"], "window_c_se": m["window_c_se"]}
    return rows, data


# ---- white noise, E9

# white telegraph noise v = +-0.17, about the uniform scene's <v^2> = 0.03 (docs/physics.md 9.5): E9
# holds for any law of v
TELEGRAPH_WHITE = {"model.noise": {"dist": "bimodal", "values": [-0.17, 0.17], "ell": 1, "tau": 1},
                   "ensemble.seed": 1031}


def _scenes_white(mode):
    return [("white", "wave_white.toml", {}), ("white_telegraph", "wave_white.toml", TELEGRAPH_WHITE)]


def _analyse_white(runs, mode):
    run = runs["white"]
    rows, m = _cR_rows("white", "white", run, "white noise")
    rows += _cR_rows("white", "white_telegraph", runs["white_telegraph"], "white telegraph noise v = +-0.17")[0]
    ok, why = _common_validity(run)
    sec = _section(run.sections, "response").quantities
    ps, ps_err = float(sec["peak_speed"].data[()]), float(sec["peak_speed"].stderr[()])
    ps0 = float(sec["peak_speed_clean"].data[()])
    use, note = resolved_depths(run)
    depths = ", ".join(str(run.plan.depths[i]) for i in use)
    rows.append(Row("white", f"peak speed (depths {depths}) / the same scheme's without noise", ps / ps0, ps_err / ps0,
                    1.0, "E9: <G> is the noiseless scheme's", valid=ok and not note, reason=why or note,
                    scene="white"))
    data = {"growth_rate": float(sec["variance_growth_rate"].data[()]), "snr": sec["snr"].data,
            "depth": np.asarray(run.plan.depths), "window_c": m["window_c"], "window_c_se": m["window_c_se"],
            "windows": m["windows"], "c_ratio": ps / ps0, "c_ratio_se": ps_err / ps0}
    return rows, data


# ---- peaks and broadening

def _scenes_peaks(mode):
    return [("peaks", "wave_peaks.toml", {}), ("broadening", "wave_broadening.toml", {})]


def _peak_predictions(run, vbar2, use):
    """Peak table, peak speed (depth indices `use`) and mean response of the lattice
    Bourret theory for this scene, through the engine's own peak estimators."""
    from .. import theory as T

    w, plan = run.plan.scene.model, run.plan
    G = T.bourret_mean_response(w.courant, plan.model.point_row(plan.scene.load) / plan.scene.load.point, plan.depths,
                                vbar2, w.ell, w.tau, cells="fixed")
    resp = _obs(plan, "response")
    fake = _fake("G", G)
    return resp.peak_table(fake), resp.peak_speed(fake, use), G


def _analyse_peaks(runs, mode):
    from .. import theory as T

    rows, data = [], {}
    for name in ("peaks", "broadening"):
        run = runs[name]
        ok, why = _common_validity(run)
        w = run.plan.scene.model
        vb, hom = T.noise_moments(w.law)          # the sampled law's moments (uniform: the formulas)
        vb_hom = 1.0 - hom**2                     # k -> 0 resummed (frozen only)
        resp = _obs(run.plan, "response")
        sec = _section(run.sections, "response")
        use, refused = resolved_depths(run)
        if refused:      # the response refused its peak speed: so do the peak rows
            ok, why = False, why or refused
        depths = np.asarray(run.plan.depths, float)
        c0 = float(sec.quantities["peak_speed_clean"].data[()])
        w0sq = sec.quantities["width_clean"].data ** 2

        def est(t):
            dw2 = widths(resp.peak_table(t))[use] ** 2 - w0sq[use]
            return np.concatenate([[resp.peak_speed(t, use) / c0, slope(depths[use], dw2)], dw2,
                                   np.sqrt(dw2 + w0sq[use])])
        val, err = jackknife(run.result, "response", est)
        tab_b, c_b, G_b = _peak_predictions(run, vb, use)
        tab_h, c_h, _ = _peak_predictions(run, vb_hom, use)
        dw2_b, dw2_h = widths(tab_b)[use] ** 2 - w0sq[use], widths(tab_h)[use] ** 2 - w0sq[use]
        pred_c, trunc_c = c_b / c0, abs(c_h - c_b) / c0
        pred_s, trunc_s = slope(depths[use], dw2_b), abs(slope(depths[use], dw2_h) - slope(depths[use], dw2_b))
        gamma_formula = T.gamma_bourret(w.courant, T.spectrum_lattice_cells(vb, w.ell),
                                        T.time_frozen() if w.frozen else T.time_block(w.tau))
        wl = run.plan.scene.load.point_width
        tag = f"eps={w.noise:g} ell={w.ell} w={wl:g}, depths {', '.join(str(int(d)) for d in depths[use])}"
        if name == "peaks":
            inc = ok and trunc_c <= TRUNCATION_FRACTION * err[0]
            rows.append(Row("peaks", f"peak speed / no noise, {tag}", float(val[0]), float(err[0]), pred_c,
                            "lattice Bourret, engine cells", valid=inc, scene=name, reason=why or ("" if inc else
                            f"next order (k->0 resummation moves it by {trunc_c:.2g}) exceeds half the error")))
            rows.append(Row("peaks", f"peak speed / no noise, {tag}", float(val[0]), float(err[0]),
                            T.cR_frozen(vb), "docs/physics.md 6.2: sqrt(1 - vbar2) (k->0)", role="reference",
                            valid=ok, reason=why, scene=name))
        ins = ok and trunc_s <= TRUNCATION_FRACTION * err[1]
        q = f"broadening 2 Gamma: w^2 - w0^2 = 2 Gamma n, {tag}"
        rows.append(Row(name, q, float(val[1]), float(err[1]), pred_s, "lattice Bourret, engine cells", valid=ins,
                        scene=name, reason=why or ("" if ins else
                        f"next order (k->0 resummation moves it by {trunc_s:.2g}) exceeds half the error")))
        # the Gamma of docs/physics.md 6.5 is the k -> 0 limit: meant for loads much wider than the cells
        wide = wl >= 4 * w.ell
        rows.append(Row(name, q, float(val[1]), float(err[1]), 2 * gamma_formula,
                        "docs/physics.md 6.5: 2 Gamma, Gamma = c0 vbar2 ell/4 (k->0)",
                        role="check" if wide else "reference",
                        valid=ok, scene=name, reason=why or ("" if wide else "k->0 formula; the load is not wider "
                                                             "than 4 cells")))
        nd = use.size
        g = sec.quantities
        data[name] = {"title": f"{name}: {tag}", "depth": depths[use], "dw2": val[2:2 + nd], "dw2_se": err[2:2 + nd],
                      "dw2_bourret": dw2_b, "dw2_hom": dw2_h, "dw2_formula": 2 * gamma_formula * depths[use],
                      "width": val[2 + nd:], "width_se": err[2 + nd:], "width_clean": np.sqrt(w0sq[use]),
                      "c_ratio": val[0], "c_ratio_se": err[0], "c_ratio_bourret": pred_c,
                      "G": g["G"].data, "G_se": g["G"].stderr, "G_bourret": G_b, "G_clean": g["G_clean"].data,
                      "x": g["x"].data}
        if name == "peaks":
            rows.append(_negative_row("peaks", run, name, tag)[0])
    return rows, data
