"""Checks of the lattice models and of correlations: the three-leg lattice's c_R (E5,
E6), correlation side peaks and the q-model's absence of one (E11, E12), the q-model's
P(v), <v^2>, beta and response (E1, E3, E4), and negative forces against disorder."""
import math

import numpy as np

from ..errors import RunError
from ..observables.base import key
from .core import (
    TRUNCATION_FRACTION,
    Z_AGREE,
    Row,
    _common_validity,
    _eps_label,
    _fake,
    _obs,
    _section,
    dims_table,
    jackknife,
    look_elsewhere_z,
    ray_speeds,
    resolved_depths,
)
from .wave import WINDOWS

THREELEG_DIMS = dims_table({("depth",): "depth", ("x",): "x G G_se G_pure", ("window",): "window_c window_c_se",
                            **WINDOWS})
CORRELATION_DIMS = dims_table({("D",): "D", ("depth", "D"): "C C_se C_pred",
                               ("depth",): "depth side side_se side_pred side_bare"})
QMODEL_DIMS = dims_table({("depth",): "depth v2 v2_se v2_exact beta beta_se", ("edge",): "edges",
                          ("depth", "bin"): "P P_se",
                          ("bin",): "P_richardson P_richardson_se P_residual P_limit_binned P_limit bins_used",
                          ("curve_depth",): "curve_depth curve_v2"})
NEGATIVE_DIMS = dims_table({("point",): "p_M point_legs point_legs_se body_legs body_legs_se body_stress "
                                        "body_stress_se"})

# ---- three-leg lattice, E5/E6

# p in {0, 1} (docs/physics.md 9.6): E6 holds for any distribution of p, so the same rows
BIMODAL_P = {"model.p": {"dist": "bimodal", "values": [0.0, 1.0], "weights": [0.5, 0.5]},
             "ensemble.seed": 331}


def _scenes_threeleg(mode):
    return [("threeleg_cR", "threeleg_cR.toml", {}), ("threeleg_cR_bimodal", "threeleg_cR.toml", BIMODAL_P)]


def _ray_rows(run, name):
    """c_R (second moments) against c0(<p>) and the peak speed against the pure lattice at
    <p> through the same estimator (E6), for the run of scene `name`."""
    from .. import theory as T

    ok, why = _common_validity(run)
    plan, m, resp = run.plan, run.plan.model, _obs(run.plan, "response")
    sc = plan.scene.model
    windows, val, err, headline = ray_speeds(run)
    a, b = windows[-1]
    tag = f"p ~ {sc.p.label}"
    rows = [Row("threeleg", f"c_R/c0 (second moments, layers {a}-{b - 1}), {tag}", float(val[-1]), float(err[-1]),
                1.0, "E6: c_R = c0(<p>) exactly", valid=ok and headline, scene=name,
                reason=why or ("" if headline else resp.c_window[1]))]
    # the peak speed of the pure lattice at <p> (E5), through the same estimator and depths
    pure = [T.threeleg_pure_response(sc.p.mean, n, m.L, sc.tan_psi) for n in plan.depths]
    use, note = resolved_depths(run)
    q = _section(run.sections, "response").quantities
    depths = ", ".join(str(plan.depths[i]) for i in use)
    rows.append(Row("threeleg", f"peak speed (depths {depths}), {tag}", float(q["peak_speed"].data[()]),
                    float(q["peak_speed"].stderr[()]), float(resp.peak_speed(_fake("G", pure), use)),
                    "E6: pure lattice at <p>, same estimator", valid=ok and not note, reason=why or note,
                    scene=name))
    return rows, (windows, val, err, pure, q)


def _analyse_threeleg(runs, mode):
    from .. import theory as T

    run = runs["threeleg_cR"]
    ok, why = _common_validity(run)
    plan, m = run.plan, run.plan.model
    p = plan.scene.model.p.mean
    rows, (windows, val, err, pure, q) = _ray_rows(run, "threeleg_cR")
    rows += _ray_rows(runs["threeleg_cR_bimodal"], "threeleg_cR_bimodal")[0]
    i2 = (np.arange(m.L) - m.centre).astype(float) ** 2
    n, last = plan.depths[-1], len(plan.depths) - 1
    v, e = jackknife(run.result, "response", lambda t: np.array([i2 @ t[key("G", last)].mean / n**2]))
    rows.append(Row("threeleg", f"sum_i i^2 <G> / n^2, n={n}", float(v[0]), float(e[0]),
                    float(T.threeleg_second_moment(p, n) / n**2), "E5+E6: 1 - <p>", valid=ok, reason=why,
                    scene="threeleg_cR"))
    data = {"depth": np.asarray(plan.depths), "G": q["G"].data[-1], "G_se": q["G"].stderr[-1],
            "G_pure": pure[-1], "x": q["x"].data, "windows": np.array(windows), "window_c": val,
            "window_c_se": err}
    return rows, data


# ---- correlation

def _scenes_correlation(mode):
    return [("corr_wave", "wave_correlation.toml", {}), ("corr_threeleg", "threeleg_correlation.toml", {}),
            ("corr_qmodel", "qmodel_correlation.toml", {})]


def _autocorr(G):
    f = np.fft.rfft(G)
    return np.fft.fftshift(np.fft.irfft(f.real**2 + f.imag**2, n=len(G)))


def _analyse_correlation(runs, mode):
    from .. import theory as T

    rows, data = [], {}
    # models with rays: factorised prediction C = s2 <G> * <G> near the side peak
    for name in ("corr_wave", "corr_threeleg"):
        run = runs[name]
        ok, why = _common_validity(run)
        plan, m = run.plan, run.plan.model
        obs = _obs(plan, "correlation")
        s2 = plan.scene.load.overload.variance
        delta = np.zeros(m.L)
        delta[m.centre] = 1.0
        sc = plan.scene.model
        if name == "corr_wave":
            vb = T.vbar2_uniform(sc.noise)
            G = T.bourret_mean_response(sc.courant, delta, plan.depths, vb, sc.ell, sc.tau)
            Gh = T.bourret_mean_response(sc.courant, delta, plan.depths, 1 - T.cR_homogenised(sc.noise) ** 2,
                                         sc.ell, sc.tau)
            theory = "<G>*<G>, lattice Bourret <G>"
        else:
            G = np.stack([T.threeleg_pure_response(sc.p.mean, n, m.L, sc.tan_psi) for n in plan.depths])
            Gh, theory = G, "<G>*<G>, pure lattice at <p> (E6)"
        C = s2 * np.stack([_autocorr(g) for g in G])
        Ch = s2 * np.stack([_autocorr(g) for g in Gh])
        pred = obs.side_peaks(_fake("C", C))
        pred_h = obs.side_peaks(_fake("C", Ch))
        tab, err = jackknife(run.result, "correlation", obs.side_peaks)
        n = plan.depths[-1]
        trunc = abs(pred_h[-1, 0] - pred[-1, 0])
        inr = ok and trunc <= TRUNCATION_FRACTION * err[-1, 0]
        rows.append(Row("correlation", f"{m.kind} side peak D, n={n} (2 c0 n = {2 * m.c0 * n * plan.model.dz:g})",
                        float(tab[-1, 0]), float(err[-1, 0]), float(pred[-1, 0]), theory, valid=inr,
                        reason=why or ("" if inr else f"next order (k->0 resummation moves it by {trunc:.2g}) "
                                       f"exceeds half the error")))
        sec = _section(run.sections, "correlation").quantities
        data[name] = {"D": sec["D"].data, "C": sec["C"].data, "C_se": sec["C"].stderr, "C_pred": C,
                      "depth": np.asarray(plan.depths), "side": tab[:, 0], "side_se": err[:, 0],
                      "side_pred": pred[:, 0], "side_bare": sec["side_bare"].data}
    # q-model: exact C(D) at every depth, no side peak
    run = runs["corr_qmodel"]
    ok, why = _common_validity(run)
    plan, m = run.plan, run.plan.model
    obs = _obs(plan, "correlation")
    q = plan.scene.model.q
    s2 = plan.scene.load.overload.variance
    init = np.zeros(m.L)
    init[0] = s2
    W = T.qmodel_two_point(plan.depths[-1], m.L, q.variance, w_g=0.0, initial=init)
    idx = (np.arange(m.L) - m.centre) % m.L
    C_exact = np.stack([W[n][idx] for n in plan.depths])
    sec = _section(run.sections, "correlation").quantities
    Cm, Ce = sec["C"].data, sec["C"].stderr
    n, di = plan.depths[-1], len(plan.depths) - 1
    rows.append(Row("correlation", f"qmodel C(0), n={n}", float(Cm[di, m.centre]), float(Ce[di, m.centre]),
                    float(C_exact[di, m.centre]), "exact two-point recursion", valid=ok, reason=why))
    lo, hi = obs.side_region(n)
    sl = slice(m.centre + lo, m.centre + hi)
    zs = (Cm[di, sl] - C_exact[di, sl]) / Ce[di, sl]
    zmax = float(np.nanmax(np.abs(zs)))
    rows.append(Row("correlation", f"qmodel side region D>={lo}: max |C - C_exact|/se over {zs.size} sites",
                    zmax, math.nan, 0.0, "E12: no side peak (look-elsewhere z)", z=look_elsewhere_z(zmax, zs.size),
                    valid=ok, reason=why))
    data["corr_qmodel"] = {"D": sec["D"].data, "C": Cm, "C_se": Ce, "C_pred": C_exact,
                           "depth": np.asarray(plan.depths), "side_lo": lo}
    return rows, data


# ---- q-model histograms and response

MIN_BIN_COUNT = 100   # a bin's z is near-Gaussian only with this many samples (10% Poisson error) at every depth
NEIGHBOURS = 3        # bins on each side whose residuals estimate a bin's truncation residual
MIN_BINS = 10         # the fewest bins the P(v) row may test; with fewer it is outside range


def _scenes_qmodel(mode):
    return [("qmodel_uniform", "qmodel_histogram.toml", {}), ("qmodel_bounded", "qmodel_bounded.toml", {}),
            ("qmodel_response", "qmodel_response.toml", {})]


def richardson(x1, x4, x16):
    """Richardson extrapolation of x(j) = x_inf + A j^-1/2 + B j^-1 + O(j^-3/2), known at
    depths j, 4j and 16j, with the estimate of what it leaves out.

    R(j, 4j) = 2 x(4j) - x(j) = x_inf - B/(2j) + O(j^-3/2) removes the j^-1/2 term, and
    R(4j, 16j) = x_inf - B/(8j) + O(j^-3/2), so (R(j, 4j) - R(4j, 16j))/3 = -B/(8j) estimates
    the residual R(4j, 16j) - x_inf. Returns (R(4j, 16j), residual)."""
    shallow = 2.0 * np.asarray(x4) - np.asarray(x1)
    deep = 2.0 * np.asarray(x16) - np.asarray(x4)
    return deep, (shallow - deep) / 3.0


def neighbour_mean(x, h):
    """Per bin k, the mean of x over the bins k-h .. k+h other than k itself (those that
    exist). A bin's estimated residual comes from its neighbours so that the gate does not
    see the bin's own fluctuation: the residual of one bin is ~0.85 correlated with its
    Richardson value, so a gate on it would remove exactly the bins that deviate."""
    x = np.asarray(x, float)
    out = np.empty_like(x)
    for k in range(x.size):
        nb = np.r_[x[max(k - h, 0):k], x[k + 1:k + h + 1]]
        out[k] = nb.mean() if nb.size else np.nan
    return out


def _binned_E1(edges):
    """4 v exp(-2v) averaged over each bin: the CDF is 1 - (1 + 2v) exp(-2v)."""
    e = np.clip(np.asarray(edges, float), 0, None)
    F = 1.0 - (1.0 + 2.0 * e) * np.exp(-2.0 * e)
    return np.diff(F) / np.diff(np.asarray(edges, float))


def _poisson_floor(counts, width):
    """The histogram's floor on the error of P per bin: sqrt(counts + 1) / (samples x width)."""
    return np.sqrt(counts[1:-1] + 1.0) / (counts.sum() * width)


def _v2_rows(run, name, q, tag):
    """<v^2> from the field (histogram/v2) at every depth against the exact recursion."""
    from .. import theory as T

    ok, why = _common_validity(run)
    plan = run.plan
    sec = _section(run.sections, "histogram").quantities
    depths = list(plan.depths)
    W = T.qmodel_two_point(depths[-1], plan.model.L, q.variance)
    exact = np.array([W[n][0] / plan.model.mean_body_stress(n) ** 2 for n in depths])
    v2, v2e = sec["v2"].data, sec["v2"].stderr
    rows = [Row("qmodel", f"<v^2>, {tag}, n={n}", float(v2[di]), float(v2e[di]), float(exact[di]),
                "exact two-point recursion", valid=ok, reason=why, scene=name) for di, n in enumerate(depths)]
    return rows, {"v2": v2, "v2_se": v2e, "v2_exact": exact}


def _richardson_rows(run, name):
    """P(v) and beta of P(v)/v at depths j, 4j, 16j, Richardson-extrapolated to E1, each
    gated by its estimated residual (TRUNCATION_FRACTION of its standard error)."""
    from .. import theory as T

    ok, why = _common_validity(run)
    plan = run.plan
    depths = list(plan.depths)
    j = depths[0]
    if depths != [j, 4 * j, 16 * j]:
        raise RunError(f"check: {name} needs depths j, 4j, 16j for the Richardson extrapolation (has {depths})")
    hist = _obs(plan, "histogram")
    total = run.result.merged()["histogram"]
    starts = hist.tail_fits(total)

    def est(t):
        P = [t[key("P", di)].mean[1:-1] for di in range(3)]
        R, res = richardson(*P)
        Rb, resb = richardson(*hist.betas(t, starts))
        return {"P": R, "P_residual": res, "beta": np.array([Rb, resb])}
    val, err = jackknife(run.result, "histogram", est)
    h = plan.scene.observables.histogram
    tf = TRUNCATION_FRACTION
    rows = []
    # beta: a single number, so its residual is its own (a fluctuation can make it outside range)
    b, res_b = val["beta"]
    b_se = err["beta"][0]
    inb = ok and abs(res_b) <= tf * b_se
    rows.append(Row("qmodel", f"beta of P(v)/v on [{h.tail_lo:g}, {h.tail_hi:g}], Richardson {4 * j}->{16 * j}",
                    float(b), float(b_se), 1.0, "E1 (E3 at q_M = 1): P/v ~ exp(-2v)", valid=inb, scene=name,
                    reason=why or ("" if inb else f"estimated residual {res_b:+.2g} (from n={j}) exceeds "
                                   f"{tf:g} x the error")))
    # P(v), bin by bin
    edges = hist.edges
    counts = np.stack([total[key("counts", di)].counts for di in range(3)])
    floor = np.hypot(2.0 * _poisson_floor(counts[2], hist.width), _poisson_floor(counts[1], hist.width))
    se = np.maximum(np.nan_to_num(err["P"], nan=np.inf), floor)
    residual = neighbour_mean(val["P_residual"], NEIGHBOURS)
    enough = (counts[:, 1:-1] >= MIN_BIN_COUNT).all(axis=0)
    small = np.abs(residual) <= tf * se
    use = enough & small
    exact = _binned_E1(edges)
    z = (val["P"] - exact) / se
    nb = int(use.sum())
    zmax = float(np.abs(z[use]).max()) if nb else math.nan
    inp = ok and nb >= MIN_BINS
    rows.append(Row("qmodel", f"P(v) Richardson 2 P({16 * j}) - P({4 * j}): max |z| over {nb} of {z.size} bins "
                    f"({int((~enough).sum())} with < {MIN_BIN_COUNT} counts, {int((enough & ~small).sum())} with "
                    f"residual > {tf:g} se)", zmax, math.nan, 0.0, "E1: 4 v exp(-2v) (look-elsewhere z)",
                    z=look_elsewhere_z(zmax, nb), valid=inp, scene=name,
                    reason=why or ("" if inp else f"only {nb} bins with >= {MIN_BIN_COUNT} counts and an estimated "
                                   f"residual <= {tf:g} se (need {MIN_BINS})")))
    centres = 0.5 * (edges[1:] + edges[:-1])
    data = {"P_richardson": val["P"], "P_richardson_se": se, "P_residual": residual, "P_limit_binned": exact,
            "P_limit": T.qmodel_P(centres), "bins_used": use, "beta_richardson": b, "beta_richardson_se": b_se,
            "beta_residual": res_b}
    return rows, data


def _analyse_qmodel(runs, mode):
    from .. import theory as T

    rows, data = [], {}
    for name in ("qmodel_uniform", "qmodel_bounded"):
        run = runs[name]
        ok, why = _common_validity(run)
        plan = run.plan
        q = plan.scene.model.q
        depths = list(plan.depths)
        sec = _section(run.sections, "histogram").quantities
        beta, betae = sec["beta"].data, sec["beta"].stderr
        new, d = _v2_rows(run, name, q, f"q ~ {q.label}")
        rows += new
        d.update({"depth": np.asarray(depths), "edges": sec["edges"].data, "P": sec["P"].data,
                  "P_se": sec["P"].stderr, "beta": beta, "beta_se": betae})
        if name == "qmodel_uniform":
            new, more = _richardson_rows(run, name)
            rows += new
            d.update(more)
            nn = np.unique(np.geomspace(10, 4 * depths[-1], 60).astype(int))
            v2curve = T.qmodel_two_point(nn[-1], 4096, q.variance)
            d["curve_depth"], d["curve_v2"] = nn, v2curve[nn, 0] / nn**2
        else:
            qM, hv = q.b, plan.scene.observables.histogram
            j, j4 = depths[0], depths[-1]
            conv = abs(beta[-1] - beta[0]) < Z_AGREE * math.hypot(betae[-1], betae[0])
            rows.append(Row("qmodel", f"beta of P(v) on [{hv.tail_lo:g}, {hv.tail_hi:g}], q_M={qM:g}, n={j4}",
                            float(beta[-1]), float(betae[-1]), float(T.qmodel_beta(qM)),
                            "E3 log 2/log(2 q_M) (asymptotic, mean-field)", valid=ok and conv, scene=name,
                            reason=why or ("" if conv else f"not converged in depth: beta = {beta[0]:.3f} at n={j}, "
                                           f"{beta[-1]:.3f} at n={j4}")))
            d["beta_E3"] = T.qmodel_beta(qM)
        data[name] = d
    run = runs["qmodel_response"]
    ok, why = _common_validity(run)
    sec = _section(run.sections, "response").quantities
    w, we = sec["width"].data, sec["width"].stderr
    n = run.plan.depths[-1]
    rows.append(Row("qmodel", f"response variance, n={n}", float(w[-1] ** 2), float(2 * w[-1] * we[-1]), float(n),
                    "E4: binomial walk, variance n", valid=ok, reason=why, scene="qmodel_response"))
    return rows, data


# ---- negative forces against disorder

NEG_PM = {"quick": [0.25, 0.5, 1.0], "full": [0.1, 0.25, 0.5, 0.75, 1.0]}


def _scenes_negative(mode):
    return [(f"negative_pM{_eps_label(p)}", "threeleg_negative.toml",
             {"model.p": {"dist": "uniform", "lo": 0.0, "hi": p}, "ensemble.seed": 1130 + k})
            for k, p in enumerate(NEG_PM[mode])]


def _analyse_negative(runs, mode):
    rows, data = [], {"p_M": [], "point_legs": [], "point_legs_se": [], "body_legs": [], "body_legs_se": [],
                      "body_stress": [], "body_stress_se": []}
    for label, run in runs.items():
        pM = run.plan.scene.model.p.b
        q = _section(run.sections, "negative").quantities
        n = run.plan.depths[-1]
        for name, what in (("point_tensile_legs", "tensile legs, point load, light cone"),
                           ("body_tensile_legs", "tensile legs, gravity"),
                           ("body_stress", "grains pulled upward, gravity")):
            rows.append(Row("negative", f"{what}, p_M={pM:g}, n={n}", float(q[name].data[-1]),
                            float(q[name].stderr[-1]), role="measurement", scene=label))
        data["p_M"].append(pM)
        for name, short in (("point_tensile_legs", "point_legs"), ("body_tensile_legs", "body_legs"),
                            ("body_stress", "body_stress")):
            data[short].append(float(q[name].data[-1]))
            data[short + "_se"].append(float(q[name].stderr[-1]))
    return rows, data
