"""Checks of the lattice models and of correlations: the three-leg lattice's c_R (E5,
E6), correlation side peaks, their widths and the q-model's absence of one (E11, E12), the
q-model's full correlation C_total under gravity (docs/physics.md 9.8), the q-model's
P(v), <v^2>, beta and response (E1, E3, E4), and negative forces against disorder."""
import math

import numpy as np

from .. import peaks, tails
from ..errors import RunError
from ..observables.base import key
from ..stats import merge_all
from .core import (
    TRUNCATION_FRACTION,
    Z_AGREE,
    Row,
    _common_validity,
    _eps_label,
    _fake,
    _groups,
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
                               ("depth",): "depth side side_se side_pred side_bare width2 width2_se width2_pred "
                                           "width2_rays"})
QMODEL_DIMS = dims_table({("depth",): "depth v2 v2_se v2_exact beta beta_se", ("edge",): "edges",
                          ("depth", "bin"): "P P_se",
                          ("bin",): "P_richardson P_richardson_se P_residual P_limit_binned P_limit bins_used",
                          ("curve_depth",): "curve_depth curve_v2"})
TAILS_DIMS = dims_table({("point",): "p_M", ("prefactor",): "prefactor",
                         ("point", "prefactor"): "beta beta_se beta_residual",
                         ("point", "depth"): "beta_depth beta_depth_se", ("depth",): "depth"})
OSL_DIMS = dims_table({("depth",): "depth weight_right weight_right_se M3 M3_se M3_exact", ("x",): "x G G_pure",
                       ("ray",): "slope slope_se slope_pure slope_closure"})
NEGATIVE_DIMS = dims_table({("point",): "p_M point_legs point_legs_se body_legs body_legs_se body_stress "
                                        "body_stress_se"})

# ---- three-leg lattice, E5/E6

# p in {0, 1} (docs/physics.md 9.5): E6 holds for any distribution of p, so the same rows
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


def _response_run(runs, label):
    """The run `label`, its common validity (ok, why), plan, model and Response."""
    run = runs[label]
    return (run, *_common_validity(run), run.plan, run.plan.model, _obs(run.plan, "response"))


def _moments(run, k):
    """sum_i i^k <G>(i) (cells^k) at every recorded depth of the run's response, with its
    jackknife error over groups."""
    m, nd = run.plan.model, len(run.plan.depths)
    ik = (np.arange(m.L) - m.centre).astype(float) ** k
    return jackknife(run.result, "response", lambda t: np.array([ik @ t[key("G", di)].mean for di in range(nd)]))


def _analyse_threeleg(runs, mode):
    from .. import theory as T

    run = runs["threeleg_cR"]
    ok, why = _common_validity(run)
    plan = run.plan
    p = plan.scene.model.p.mean
    rows, (windows, val, err, pure, q) = _ray_rows(run, "threeleg_cR")
    rows += _ray_rows(runs["threeleg_cR_bimodal"], "threeleg_cR_bimodal")[0]
    n = plan.depths[-1]
    v, e = _moments(run, 2)
    rows.append(Row("threeleg", f"sum_i i^2 <G> / n^2, n={n}", float(v[-1] / n**2), float(e[-1] / n**2),
                    float(T.threeleg_second_moment(p, n) / n**2), "E5+E6: 1 - <p>", valid=ok, reason=why,
                    scene="threeleg_cR"))
    data = {"depth": np.asarray(plan.depths), "G": q["G"].data[-1], "G_se": q["G"].stderr[-1],
            "G_pure": pure[-1], "x": q["x"].data, "windows": np.array(windows), "window_c": val,
            "window_c_se": err}
    return rows, data


# ---- three-leg lattice with rearrangement of tensile contacts (docs/physics.md section 3.6)

REARRANGE_DIMS = dims_table({("x",): "x G G_exact G_se"})


def _scenes_rearrange(mode):
    return [("threeleg_rearrange", "threeleg_rearrange.toml", {})]


def _analyse_rearrange(runs, mode):
    from .. import theory as T

    run, ok, why, plan, m, resp = _response_run(runs, "threeleg_rearrange")
    p, n = plan.scene.model.p.mean, plan.depths[-1]
    tag = f"p ~ {plan.scene.model.p.label}, drop_tensile"
    windows, val, err, headline = ray_speeds(run)
    a, b = windows[-1]
    exact = math.sqrt(float(T.threeleg_dropped_c2(p, a, b))) / math.sqrt(1.0 - p)
    rows = [Row("rearrange", f"c_R/c0 (second moments, layers {a}-{b - 1}), {tag}", float(val[-1]), float(err[-1]),
                exact, "3.6: c_R^2 = 1 - sum_{m<n} <p>^(m+1) / n, exact", valid=ok and headline,
                scene="threeleg_rearrange", reason=why or ("" if headline else resp.c_window[1]))]
    G_exact = T.threeleg_dropped_response(p, n, m.L)
    i = np.abs(np.arange(m.L) - m.centre)
    last = len(plan.depths) - 1
    for what, w in (("front <G(+-n, n)>", (i == n) / 2.0), ("next to it <G(+-(n-1), n)>", (i == n - 1) / 2.0),
                    ("wake sum_{0<|i|<n} <G>", ((i > 0) & (i < n)) * 1.0)):
        v, e = jackknife(run.result, "response", lambda t, w=w: np.array([w @ t[key("G", last)].mean]))
        rows.append(Row("rearrange", f"{what}, n={n}, {tag}", float(v[0]), float(e[0]), float(w @ G_exact),
                        "3.6: exact, multilinear in distinct p's", valid=ok, reason=why, scene="threeleg_rearrange"))
    q = _section(run.sections, "negative").quantities
    rows.append(Row("rearrange", f"tensile legs after the rule, point load, n={n}",
                    float(q["point_tensile_legs"].data[-1]), 0.0, 0.0, "3.6: none under compressive loads",
                    scene="threeleg_rearrange"))
    rq = _section(run.sections, "response").quantities
    data = {"x": rq["x"].data, "G": rq["G"].data[-1], "G_se": rq["G"].stderr[-1], "G_exact": G_exact}
    return rows, data


# ---- the differential response on top of gravity (docs/physics.md section 3.8)

DIFFERENTIAL_DIMS = dims_table({("x",): "x G G_se G_clean"})


def _scenes_differential(mode):
    return [("threeleg_differential", "threeleg_differential.toml", {})]


def _analyse_differential(runs, mode):
    from .. import theory as T

    run, ok, why, plan, m, resp = _response_run(runs, "threeleg_differential")
    p, n = plan.scene.model.p.mean, plan.depths[-1]
    tag = f"p ~ {plan.scene.model.p.label}, on gravity + overload"
    windows, val, err, headline = ray_speeds(run)
    a, b = windows[-1]
    rows = [Row("differential", f"c_R/c0 (second moments, layers {a}-{b - 1}), {tag}", float(val[-1]),
                float(err[-1]), 1.0, "3.8: linear lattice, the point response; E6: c_R = c0 exactly",
                valid=ok and headline, scene="threeleg_differential",
                reason=why or ("" if headline else resp.c_window[1]))]
    v, e = _moments(run, 2)
    rows.append(Row("differential", f"sum_i i^2 <G> / n^2, n={n}, {tag}", float(v[-1] / n**2), float(e[-1] / n**2),
                    float(T.threeleg_second_moment(p, n) / n**2), "3.8 + E5 + E6: 1 - <p>", valid=ok,
                    reason=why, scene="threeleg_differential"))
    q = _section(run.sections, "response").quantities
    data = {"x": q["x"].data, "G": q["G"].data[-1], "G_se": q["G"].stderr[-1], "G_clean": q["G_clean"].data[-1]}
    return rows, data


# ---- correlation

def _scenes_correlation(mode):
    return [("corr_wave", "wave_correlation.toml", {}), ("corr_threeleg", "threeleg_correlation.toml", {}),
            ("corr_qmodel", "qmodel_correlation.toml", {}), ("corr_qmodel_total", "qmodel_total_correlation.toml", {})]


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
        new, width = _side_width_rows(run, obs, sec, G, C, Ch, theory, ok, why)
        rows += new
        data[name] = {"D": sec["D"].data, "C": sec["C"].data, "C_se": sec["C"].stderr, "C_pred": C,
                      "depth": np.asarray(plan.depths), "side": tab[:, 0], "side_se": err[:, 0],
                      "side_pred": pred[:, 0], "side_bare": sec["side_bare"].data, **width}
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
    new, data["corr_qmodel_total"] = _qmodel_total_rows(runs["corr_qmodel_total"])
    return rows + new, data


def _side_width_rows(run, obs, sec, G, C, Ch, theory, ok, why):
    """The side peak's width^2 at the deepest depth against the sum of the two rays' variances
    (width_right^2 + width_left^2 of the predicted <G>, the same Gaussian fit), valid where the
    fit on the predicted C = s2 <G>*<G> agrees with that sum (Gaussian rays); and against the
    fit on the predicted C itself, valid where the next order moves it by less than the error."""
    plan, m = run.plan, run.plan.model
    n, di = plan.depths[-1], len(plan.depths) - 1
    every = np.ones(len(plan.depths), bool)
    w, w_se = sec["side_width"].data, sec["side_width"].stderr
    w2, w2_se = w**2, 2 * w * w_se
    fit2 = obs.side_peaks(_fake("C", C), "C", every)[:, 3] ** 2
    fit2_h = obs.side_peaks(_fake("C", Ch), "C", every)[:, 3] ** 2
    rays2 = np.array([wr**2 + wl**2 for _, _, wr, wl in (peaks.two_peaks(g, m.centre) for g in G)]) * m.dx**2
    resolved = bool(sec["side_resolved"].data[di])
    reason = why or ("" if resolved else _section(run.sections, "correlation").attrs["side_note"])
    tf, se = TRUNCATION_FRACTION, float(w2_se[di])
    gauss = abs(fit2[di] - rays2[di])
    in_rays = ok and resolved and gauss <= tf * se
    rows = [Row("correlation", f"{m.kind} side peak width^2, n={n}", float(w2[di]), se, float(rays2[di]),
                "w_R^2 + w_L^2 of the rays of " + theory.split(", ", 1)[1], valid=in_rays,
                reason=reason or ("" if in_rays else f"the rays are not Gaussian: on the predicted C the side "
                                  f"peak's fitted width^2 differs from the sum by {gauss:.2g} (> {tf:g} x the error)"))]
    trunc = abs(fit2_h[di] - fit2[di])
    in_fit = ok and resolved and trunc <= tf * se
    rows.append(Row("correlation", f"{m.kind} side peak width^2 on {theory.split(', ', 1)[0]}, n={n}", float(w2[di]),
                    se, float(fit2[di]), theory + ", same fit", valid=in_fit,
                    reason=reason or ("" if in_fit else f"next order (k->0 resummation moves it by {trunc:.2g}) "
                                      f"exceeds {tf:g} x the error")))
    return rows, {"width2": w2, "width2_se": w2_se, "width2_pred": fit2, "width2_rays": rays2}


def _qmodel_total_rows(run):
    """q-model under gravity and a mean load: C_total(0) and every C_total(D) against the exact
    two-point recursion with the mean load, W_n(D) - <w>^2."""
    from .. import theory as T

    ok, why = _common_validity(run)
    plan, m = run.plan, run.plan.model
    load = plan.scene.load
    o = load.overload
    init = np.full(m.L, o.mean**2)
    init[0] += o.variance
    W = T.qmodel_two_point(plan.depths[-1], m.L, plan.scene.model.q.variance, w_g=load.gravity, initial=init,
                           mean0=o.mean)
    idx = (np.arange(m.L) - m.centre) % m.L
    exact = np.stack([W[n][idx] - m.mean_body_stress(n) ** 2 for n in plan.depths])
    sec = _section(run.sections, "correlation").quantities
    Cm, Ce = sec["C_total"].data, sec["C_total"].stderr
    n, di = plan.depths[-1], len(plan.depths) - 1
    tag = f"gravity {load.gravity:g}, overload mean {o.mean:g}"
    rows = [Row("correlation", f"qmodel C_total(0), {tag}, n={n}", float(Cm[di, m.centre]), float(Ce[di, m.centre]),
                float(exact[di, m.centre]), "exact two-point recursion with the mean load", valid=ok, reason=why,
                scene="corr_qmodel_total")]
    zs = ((Cm - exact) / Ce).ravel()
    zmax = float(np.nanmax(np.abs(zs)))
    rows.append(Row("correlation", f"qmodel C_total(D), {tag}: max |C_total - exact|/se over {zs.size} values "
                    f"(every D, depths {', '.join(map(str, plan.depths))})", zmax, math.nan, 0.0,
                    "exact two-point recursion (look-elsewhere z)", z=look_elsewhere_z(zmax, zs.size), valid=ok,
                    reason=why, scene="corr_qmodel_total"))
    return rows, {"D": sec["D"].data, "C": Cm, "C_se": Ce, "C_pred": exact, "depth": np.asarray(plan.depths)}


# ---- q-model histograms and response

MIN_BIN_COUNT = 100   # a bin's z is near-Gaussian only with this many samples (10% Poisson error) at every depth
NEIGHBOURS = 3        # bins on each side whose residuals estimate a bin's truncation residual
MIN_BINS = 10         # the fewest bins the P(v) row may test; with fewer it is outside range


def _scenes_qmodel(mode):
    return [("qmodel_uniform", "qmodel_histogram.toml", {}), ("qmodel_bounded", "qmodel_bounded.toml", {}),
            ("qmodel_response", "qmodel_response.toml", {})]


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


def _beta_extrapolated(run, prefactor=None):
    """(beta at infinite depth, error, residual, reason it is refused or "") of a run whose
    depths are j, 4j, 16j, by the histogram's own estimator, for the scene's prefactor or
    another."""
    hist = _obs(run.plan, "histogram")
    b, se, res, note = hist.beta_extrapolated(run.result.merged()["histogram"], _groups(run.result, "histogram"),
                                              prefactor)
    return float(b), float(se), float(res), note[len("REFUSED: "):]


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

    def est(t):
        R, res = tails.richardson(*[t[key("P", di)].mean[1:-1] for di in range(3)])
        return {"P": R, "P_residual": res}
    val, err = jackknife(run.result, "histogram", est)
    h = plan.scene.observables.histogram
    tf = TRUNCATION_FRACTION
    rows = []
    # beta: the run's own extrapolation (Histogram.beta_extrapolated), refused by its residual
    b, b_se, res_b, b_note = _beta_extrapolated(run)
    rows.append(Row("qmodel", f"beta of P(v)/v on [{h.tail_lo:g}, {h.tail_hi:g}], Richardson {4 * j}->{16 * j}",
                    b, b_se, 1.0, "E1 (E3 at q_M = 1): P/v ~ exp(-2v)", valid=ok and not b_note, scene=name,
                    reason=why or b_note))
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


# ---- q-model on the mean-field tree (docs/physics.md section 2.5)

MEAN_FIELD_DIMS = dims_table({("depth",): "depth v2 v2_se v2_exact beta_tree beta_tree_se beta_lattice "
                                          "beta_lattice_se",
                              ("local",): "v_local local_limit",
                              ("depth", "local"): "local_tree local_tree_se local_lattice local_lattice_se",
                              (): "beta_e3"})
MOMENT_ORDER = 1020  # the exact moments of the tree's limit law used for its exponent
FLAT_RATIO = 2.0     # E3's row needs the tree's local exponent flat over a factor FLAT_RATIO in v


def _scenes_mean_field(mode):
    return [("tree", "qmodel_mean_field.toml", {}),
            ("tree_lattice", "qmodel_mean_field.toml", {"model.mean_field": False, "ensemble.seed": 118})]


def _tails(run):
    """(fitted beta, its se, local exponents, their se) of a run: the estimators histogram stores,
    by the jackknife over groups."""
    h = _obs(run.plan, "histogram")
    starts = h.tail_fits(merge_all(_groups(run.result, "histogram")))
    b, be = jackknife(run.result, "histogram", lambda t: h.betas(t, starts))
    loc, loce = jackknife(run.result, "histogram", h.local_exponents)
    return b, be, loc, np.where(np.isfinite(loc), loce, np.nan)


def e3_convergence(run):
    """Whether the tree's local exponent has converged, in v and in depth, and where: (ok, index
    of the largest v with a local exponent at the two deepest depths, why not). Converged means:
    at the deepest depth every valid point from v_k / FLAT_RATIO to v_k (the largest such v)
    agrees with the one at v_k within Z_AGREE jackknife s.e. of their difference, over a range
    that does reach down to v_k / FLAT_RATIO (flat in v: a criterion that a few noisy points at
    the end of the range cannot pass), and the point at v_k agrees with the next shallower
    depth's within Z_AGREE s.e. of the difference (converged in depth)."""
    h = _obs(run.plan, "histogram")
    v = _section(run.sections, "histogram").quantities["v_local"].data
    loc = jackknife(run.result, "histogram", h.local_exponents)[0]
    both = np.flatnonzero(np.isfinite(loc[-1]) & np.isfinite(loc[-2]))
    if both.size < 2:
        return False, (both[-1] if both.size else None), "fewer than 2 local exponents in the tail range"
    k = both[-1]
    pts = both[v[both] >= v[k] / FLAT_RATIO * (1 - 1e-9)]
    if v[k] / v[pts[0]] < FLAT_RATIO / (1.0 + tails.LOCAL_DLOGV * 2):
        return False, k, (f"local exponents span only v = {v[pts[0]]:.2f} to {v[k]:.2f}, less than a factor "
                          f"{FLAT_RATIO:g}")

    def est(t):
        loc = h.local_exponents(t)
        return np.concatenate([loc[-1, pts] - loc[-1, k], [loc[-1, k] - loc[-2, k]]])

    d, de = jackknife(run.result, "histogram", est)
    flat = np.abs(d[:-1]) <= Z_AGREE * np.where(de[:-1] > 0, de[:-1], np.inf)   # the last point: 0 <= inf
    deep = abs(d[-1]) <= Z_AGREE * de[-1]
    why = []
    if not flat.all():
        j = pts[np.flatnonzero(~flat)[0]]
        why.append(f"still changing with v: {loc[-1, j]:.3f} at v={v[j]:.2f}, {loc[-1, k]:.3f} at v={v[k]:.2f}")
    if not deep:
        why.append(f"still changing with depth at v={v[k]:.2f}: {loc[-2, k]:.3f} -> {loc[-1, k]:.3f}")
    return not why, k, "; ".join(why)


def limit_law_local_exponents(obs, q_M):
    """The local exponents of the tree's deep limit law (theory.mean_field_limit_survival) on the
    histogram's grid, through the estimator's own differences (tails.local_exponent)."""
    from .. import theory as T

    grid = tails.local_grid(obs.edges, obs.h.tail_lo)
    v = obs.edges[grid]
    S = T.mean_field_limit_survival(v, 1.0 - q_M, q_M)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.diff(np.log(-np.log(S))) / np.diff(np.log(v))


def _limit_law_row(run, q_M, ok, why):
    """The tree's local exponents, extrapolated in depth as b + A/n + B/n^2 (R = 2 b(n) - b(n/2),
    residual (R(n/2) - R(n))/3 from n/4), against the deep limit law's on the same grid: max |z|
    over the points with a residual <= TRUNCATION_FRACTION x their error (look-elsewhere z)."""
    obs = _obs(run.plan, "histogram")

    def est(t):
        # depths n/4, n/2, n in 1/n: the same arithmetic as j, 4j, 16j in j^-1/2
        R, residual = tails.richardson(*obs.local_exponents(t)[-3:])
        return {"R": R, "residual": residual}

    val, err = jackknife(run.result, "histogram", est)
    pred = limit_law_local_exponents(obs, q_M)
    se = err["R"]
    use = np.isfinite(val["R"]) & (se > 0) & (np.abs(val["residual"]) <= TRUNCATION_FRACTION * se)
    n_total = int(np.isfinite(val["R"]).sum())
    v = _section(run.sections, "histogram").quantities["v_local"].data
    label = f"tree local exponent, 1/n-extrapolated, against the limit law: max |z| over {int(use.sum())} of " \
            f"{n_total} points"
    if use.sum() < 2:
        return Row("mean_field", label, math.nan, math.nan, 0.0, "deep limit law (2.5), look-elsewhere z",
                   valid=False, reason=why or "fewer than 2 points with a small enough extrapolation residual",
                   scene="tree")
    zs = (val["R"][use] - pred[use]) / se[use]
    zmax = float(np.max(np.abs(zs)))
    return Row("mean_field", label + f" (v={v[use][0]:.2f}-{v[use][-1]:.2f})", zmax, math.nan, 0.0,
               "deep limit law (2.5), look-elsewhere z", z=look_elsewhere_z(zmax, zs.size), valid=ok, reason=why,
               scene="tree")


def _analyse_mean_field(runs, mode):
    from .. import theory as T

    tree, lat = runs["tree"], runs["tree_lattice"]
    ok, why = _common_validity(tree)
    ok_l, why_l = _common_validity(lat)
    plan, q = tree.plan, tree.plan.scene.model.q
    depths, n = plan.depths, plan.depths[-1]
    h = _section(tree.sections, "histogram").quantities
    v2, v2e = h["v2"].data, h["v2"].stderr
    exact = plan.model.exact_v2(depths)
    tag = f"q ~ U[{q.a:g}, {q.b:g}]"
    rows = [Row("mean_field", f"tree <v^2>, {tag}, n={n}", float(v2[-1]), float(v2e[-1]), float(exact[-1]),
                "exact mean-field recursion (2.5)", valid=ok, reason=why, scene="tree")]
    bt, bte, lt, lte = _tails(tree)
    bl, ble, ll, lle = _tails(lat)
    hopt = _obs(plan, "histogram").h
    win = f"[{hopt.tail_lo:g}, {hopt.tail_hi:g}]"
    for name, b, be, r, sc in (("tree", bt, bte, ok, "tree"), ("lattice", bl, ble, ok_l, "tree_lattice")):
        rows.append(Row("mean_field", f"{name} beta fitted on {win}, n={n}", float(b[-1]), float(be[-1]),
                        role="measurement", valid=r, reason=why if sc == "tree" else why_l, scene=sc))
    rows.append(Row("mean_field", f"lattice - tree, beta fitted on {win}, n={n}", float(bl[-1] - bt[-1]),
                    float(math.hypot(ble[-1], bte[-1])), role="measurement", valid=ok and ok_l,
                    reason=why or why_l))
    v = h["v_local"].data
    common = np.flatnonzero(np.isfinite(lt[-1]) & np.isfinite(ll[-1]))
    if common.size:
        k = common[-1]
        rows.append(Row("mean_field", f"lattice - tree, local exponent at v={v[k]:.2f}, n={n}",
                        float(ll[-1, k] - lt[-1, k]), float(math.hypot(lle[-1, k], lte[-1, k])), role="measurement",
                        valid=ok and ok_l, reason=why or why_l))
    conv, k, note = e3_convergence(tree)
    qM = max(q.b, 1.0 - q.a)
    symmetric = q.kind == "uniform" and abs(q.a + q.b - 1.0) < 1e-12 and qM < 1.0
    if k is not None:
        reason = why or ("" if symmetric else "E3 is for q ~ U[1 - q_M, q_M], q_M < 1") or (
            "" if conv else f"not converged: {note}")
        rows.append(Row("mean_field", f"tree local exponent at v={v[k]:.2f}, n={n}", float(lt[-1, k]),
                        float(lte[-1, k]), float(T.qmodel_beta(qM)) if symmetric else math.nan,
                        "E3: log 2 / log(2 q_M) (asymptotic)", valid=ok and symmetric and conv, reason=reason,
                        scene="tree"))
    if symmetric and len(depths) >= 3 and depths[-1] == 2 * depths[-2] == 4 * depths[-3]:
        rows.append(_limit_law_row(tree, qM, ok, why))
    if symmetric:       # the tree's limit law: the exponent its exact moments grow with (2.5)
        lm = T.mean_field_log_moments(MOMENT_ORDER, 1.0 - qM, qM)
        b_hi, b_lo = T.moment_beta(lm, MOMENT_ORDER - 20), T.moment_beta(lm, (MOMENT_ORDER - 20) // 2)
        rows.append(Row("mean_field", f"tree limit law: beta from the moments' growth at order {MOMENT_ORDER - 20}",
                        float(b_hi), abs(b_hi - b_lo), float(T.qmodel_beta(qM)),
                        "E3 (se: the change from half the order)", scene="tree"))
    if symmetric:
        data_local = {"local_limit": limit_law_local_exponents(_obs(plan, "histogram"), qM),
                      "beta_e3": np.float64(T.qmodel_beta(qM))}
    else:
        data_local = {"local_limit": np.full(v.shape, np.nan), "beta_e3": np.float64(math.nan)}
    data = {**data_local, "depth": np.asarray(depths), "v2": v2, "v2_se": v2e, "v2_exact": exact, "beta_tree": bt,
            "beta_tree_se": bte, "beta_lattice": bl, "beta_lattice_se": ble, "v_local": v, "local_tree": lt,
            "local_tree_se": lte, "local_lattice": ll, "local_lattice_se": lle}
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


# ---- three-leg stress histograms against the seed's claims (no derivation)

TAILS_PM = {"quick": [0.5, 1.0], "full": [0.25, 0.5, 0.75, 1.0]}
TAILS_PREFACTORS = (0.0, 1.0, 2.0)   # a in log(P / v^a) = c - b v^beta


def _scenes_tails(mode):
    return [(f"tails_pM{_eps_label(p)}", "threeleg_tails.toml",
             {"model.p": {"dist": "uniform", "lo": 0.0, "hi": p}, "ensemble.seed": 1170 + k})
            for k, p in enumerate(TAILS_PM[mode])]


def _analyse_tails(runs, mode):
    """beta at infinite depth per p_M and prefactor, measurement rows beside the seed's
    claims (beta ~ 1 at p_M = 1, beta > 1 below), which no derivation backs."""
    rows, data = [], {"p_M": [], "prefactor": np.array(TAILS_PREFACTORS), "beta": [], "beta_se": [],
                      "beta_residual": [], "beta_depth": [], "beta_depth_se": []}
    for label, run in runs.items():
        ok, why = _common_validity(run)
        pM = run.plan.scene.model.p.b
        h = run.plan.scene.observables.histogram
        depths = run.plan.depths
        sec = _section(run.sections, "histogram").quantities
        per = [_beta_extrapolated(run, a) for a in TAILS_PREFACTORS]
        for a, (b, se, _res, note) in zip(TAILS_PREFACTORS, per):
            what = (f"beta of P(v)/v^{a:g} on [{h.tail_lo:g}, {h.tail_hi:g}], p_M={pM:g}, "
                    f"Richardson {depths[-2]}->{depths[-1]}")
            claim = "seed: beta ~ 1 at p_M = 1" if pM == 1.0 else "seed: beta > 1 for p_M < 1"
            rows.append(Row("tails", what, b, se, theory=claim, role="measurement", valid=ok and not note,
                            reason=why or note, scene=label))
        data["p_M"].append(pM)
        for k, name in enumerate(("beta", "beta_se", "beta_residual")):
            data[name].append([x[k] for x in per])
        data["beta_depth"].append(sec["beta"].data)
        data["beta_depth_se"].append(sec["beta"].stderr)
        data["depth"] = np.asarray(depths)
    return rows, data


# ---- three-leg lattice with a leaning middle leg: the OSL closure's rays (docs/physics.md 3.7)

def _scenes_osl(mode):
    return [("threeleg_osl", "threeleg_osl.toml", {})]


def _analyse_osl(runs, mode):
    """Slopes and weights of the two rays against the pure lattice at <p> through the same
    estimator (E6: exact) and the OSL closure (continuum, reference rows); the exact third
    moment of <G>."""
    from .. import theory as T

    run = runs["threeleg_osl"]
    ok, why = _common_validity(run)
    plan, m = run.plan, run.plan.model
    resp = _obs(plan, "response")
    p, mu = plan.scene.model.p.mean, plan.scene.model.mu
    lp, lm, wp, _ = T.threeleg_osl_rays(p, mu)
    q = _section(run.sections, "response").quantities
    use, note = resolved_depths(run)
    pure = [T.threeleg_pure_response(p, n, m.L, m.dx, mu) for n in plan.depths]
    ref = resp._ray_slopes_and_weights(_fake("G", pure), use)
    tag = f"mu={mu:g}, p ~ {plan.scene.model.p.label}"
    rows = []
    for j, (side, closure) in enumerate((("right", lp), ("left", lm))):
        v, e = float(q[f"ray_slope_{side}"].data), float(q[f"ray_slope_{side}"].stderr)
        rows.append(Row("osl", f"{side} ray slope, {tag}", v, e, float(ref["slopes"][j]),
                        "E6: pure lattice at <p>, same estimator", valid=ok and not note, reason=why or note,
                        scene="threeleg_osl"))
        rows.append(Row("osl", f"{side} ray slope, {tag}", v, e, closure * m.dx / m.dz,
                        "OSL closure l^2 - mu l - c0^2 = 0 (continuum)", role="reference", valid=ok and not note,
                        reason=why or note, scene="threeleg_osl"))
    n, last = plan.depths[-1], len(plan.depths) - 1
    w, we = q["weight_right"].data, q["weight_right"].stderr
    rows.append(Row("osl", f"right ray weight, n={n}, {tag}", float(w[-1]), float(we[-1]), float(ref["weights"][0, -1]),
                    "E6: pure lattice at <p>", valid=ok, reason=why, scene="threeleg_osl"))
    rows.append(Row("osl", f"right ray weight, n={n}, {tag}", float(w[-1]), float(we[-1]), wp,
                    "OSL closure -l-/(l+ - l-) (continuum)", role="reference", valid=ok, reason=why,
                    scene="threeleg_osl"))
    M3, M3e = _moments(run, 3)
    M3x = np.array([float(T.threeleg_third_moment(p, mu, d)) for d in plan.depths])
    rows.append(Row("osl", f"sum_i i^3 <G> / n^3, n={n}, {tag}", float(M3[-1] / n**3), float(M3e[-1] / n**3),
                    float(M3x[-1] / n**3), "exact: mu (1 - <p>) (n - 1) n (2n - 1) / (2 n^3)", valid=ok, reason=why,
                    scene="threeleg_osl"))
    data = {"depth": np.asarray(plan.depths), "weight_right": w, "weight_right_se": we, "M3": M3, "M3_se": M3e,
            "M3_exact": M3x, "x": q["x"].data, "G": q["G"].data[last], "G_pure": pure[last],
            "slope": np.array([float(q["ray_slope_right"].data), float(q["ray_slope_left"].data)]),
            "slope_se": np.array([float(q["ray_slope_right"].stderr), float(q["ray_slope_left"].stderr)]),
            "slope_pure": ref["slopes"], "slope_closure": np.array([lp, lm]) * m.dx / m.dz}
    return rows, data
