"""Checks of the lattice models and of correlations: the three-leg lattice's c_R (E5,
E6), correlation side peaks and the q-model's absence of one (E11, E12), the q-model's
P(v), <v^2>, beta and response (E1, E3, E4), and negative forces against disorder."""
import math

import numpy as np

from .. import tails
from ..errors import RunError
from .core import (TRUNCATION_FRACTION, Z_AGREE, Row, _common_validity, _eps_label, _fake, _obs, _section,
                   jackknife, look_elsewhere_z)


# ---- three-leg lattice, E5/E6

def _scenes_threeleg(mode):
    return [("threeleg_cR", "threeleg_cR.toml", {})]


def _analyse_threeleg(runs, mode):
    from .. import theory as T

    run = runs["threeleg_cR"]
    ok, why = _common_validity(run)
    m, resp = run.plan.model, _obs(run.plan, "response")
    p = run.plan.scene.model.p.mean
    pure = [T.threeleg_pure_response(p, n, m.L, run.plan.scene.model.tan_psi) for n in run.plan.depths]
    c_pure = resp.ray_speed(_fake("G", pure))
    sec = _section(run.sections, "response").quantities
    rows = [Row("threeleg", f"c_R (peaks), p ~ U[{m.p_lo:g}, {m.p_hi:g}]", float(sec["c_R"].data[0]),
                float(sec["c_R"].stderr[0]), float(c_pure), "E6: pure lattice at <p>, same estimator",
                valid=ok, reason=why)]
    i2 = (np.arange(m.L) - m.centre).astype(float) ** 2
    n = run.plan.depths[-1]
    v, e = jackknife(run.result, "response", lambda t: np.array([i2 @ t[f"G@{len(run.plan.depths) - 1}"].mean / n**2]))
    rows.append(Row("threeleg", f"sum_i i^2 <G> / n^2, n={n}", float(v[0]), float(e[0]),
                    float(T.threeleg_second_moment(p, n) / n**2), "E5+E6: 1 - <p>", valid=ok, reason=why))
    data = {"depth": np.asarray(run.plan.depths), "G": sec["G"].data[-1], "G_se": sec["G"].stderr[-1],
            "G_pure": pure[-1], "x": sec["x"].data}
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

def _scenes_qmodel(mode):
    return [("qmodel_uniform", "qmodel_histogram.toml", {}), ("qmodel_bounded", "qmodel_bounded.toml", {}),
            ("qmodel_response", "qmodel_response.toml", {})]



def beta_fit(centres, counts, total, width, lo, hi, prefactor=0):
    """Tail exponent beta of log(P(v)/v^prefactor) = c - a v^beta (mcwave.tails)."""
    return tails.tail_exponent(centres, counts, total, width, lo, hi, prefactor)


def _hist_estimator(plan, prefactor):
    h = plan.scene.observables.histogram
    edges = np.linspace(h.lo, h.hi, h.bins + 1)
    c = 0.5 * (edges[1:] + edges[:-1])
    wd = edges[1] - edges[0]
    nd = len(plan.depths)

    def est(t):
        out = []
        for di in range(nd):
            k = t[f"counts@{di}"].counts
            tot = k.sum()
            v2 = (k[1:-1] * c**2).sum() / tot - wd * wd / 12.0   # Sheppard's correction
            out += [v2, beta_fit(c, k[1:-1], tot, wd, h.tail_lo, h.tail_hi, prefactor), (k[0] + k[-1]) / tot]
        return np.array(out)
    return est


def _binned_E1(edges):
    """4 v exp(-2v) averaged over each bin: the CDF is 1 - (1 + 2v) exp(-2v)."""
    e = np.clip(np.asarray(edges, float), 0, None)
    F = 1.0 - (1.0 + 2.0 * e) * np.exp(-2.0 * e)
    return np.diff(F) / np.diff(np.asarray(edges, float))


def _analyse_qmodel(runs, mode):
    from .. import theory as T

    rows, data = [], {}
    for name, prefactor in (("qmodel_uniform", 1), ("qmodel_bounded", 0)):
        run = runs[name]
        ok, why = _common_validity(run)
        plan, m = run.plan, run.plan.model
        q = plan.scene.model.q
        val, err = jackknife(run.result, "histogram", _hist_estimator(plan, prefactor))
        v2, v2e = val[0::3], err[0::3]
        beta, betae = val[1::3], err[1::3]
        outside = val[2::3]
        depths = list(plan.depths)
        W = T.qmodel_two_point(depths[-1], m.L, q.variance)
        v2x = np.array([W[n][0] / n**2 for n in depths])
        hi2 = plan.scene.observables.histogram.hi ** 2
        for di, n in enumerate(depths):
            # samples beyond the range are missing from the binned moment: each adds > hi^2/total
            inr = ok and hi2 * outside[di] <= v2e[di]
            rows.append(Row("qmodel", f"<v^2>, q ~ U[{q.a:g}, {q.b:g}], n={n}", float(v2[di]), float(v2e[di]),
                            float(v2x[di]), "exact two-point recursion", valid=inr,
                            reason=why or ("" if inr else f"a fraction {outside[di]:.2g} of the samples lies outside "
                                           f"the histogram range")))
        j, j4 = depths[0], depths[-1]
        if j4 != 4 * j:
            raise RunError(f"check: {name} needs depths j and 4j for the Richardson extrapolation")
        hv = plan.scene.observables.histogram
        sec = _section(run.sections, "histogram").quantities
        if name == "qmodel_uniform":
            edges = sec["edges"].data
            exact_bins = _binned_E1(edges)
            est = _hist_estimator(plan, prefactor)
            wd = edges[1] - edges[0]

            def rich(t):
                x = est(t)
                P = [t[f"counts@{di}"].counts[1:-1] / (t[f"counts@{di}"].counts.sum() * wd) for di in (0, 1)]
                return np.concatenate([[2 * x[4] - x[1]], 2 * P[1] - P[0]])
            rv, re = jackknife(run.result, "histogram", rich)
            rows.append(Row("qmodel", f"beta of P(v)/v on [{hv.tail_lo:g}, {hv.tail_hi:g}], Richardson {j}->{j4}",
                            float(rv[0]), float(re[0]), 1.0, "E1 (E3 at q_M = 1): P/v ~ exp(-2v)",
                            valid=ok, reason=why))
            Pr, Pre = rv[1:], re[1:]
            tot = run.result.merged()["histogram"]
            # bins with >= 100 samples at both depths: the errors of sparser ones are not Gaussian
            use = (tot["counts@0"].counts[1:-1] >= 100) & (tot["counts@1"].counts[1:-1] >= 100) & (Pre > 0)
            zb = (Pr[use] - exact_bins[use]) / Pre[use]
            zmax = float(np.abs(zb).max())
            rows.append(Row("qmodel", f"P(v) Richardson 2 P({j4}) - P({j}): max |z| over {use.sum()} bins",
                            zmax, math.nan, 0.0, "E1: 4 v exp(-2v) (look-elsewhere z)",
                            z=look_elsewhere_z(zmax, int(use.sum())), valid=ok, reason=why))
            data[name] = {"depth": np.asarray(depths), "edges": sec["edges"].data, "P": sec["P"].data,
                          "P_se": sec["P"].stderr, "P_limit": T.qmodel_P(0.5 * (sec["edges"].data[1:] +
                                                                              sec["edges"].data[:-1])),
                          "v2": v2, "v2_se": v2e, "v2_exact": v2x, "beta": beta, "beta_se": betae,
                          "P_richardson": Pr, "P_richardson_se": Pre, "P_limit_binned": exact_bins,
                          "bins_used": use}
            v2curve = T.qmodel_two_point(4 * j4, 4096, q.variance)
            nn = np.unique(np.geomspace(10, 4 * j4, 60).astype(int))
            data[name]["curve_depth"], data[name]["curve_v2"] = nn, v2curve[nn, 0] / nn**2
        else:
            qM = q.b
            conv = abs(beta[-1] - beta[0]) < Z_AGREE * math.hypot(betae[-1], betae[0])
            rows.append(Row("qmodel", f"beta of P(v) on [{hv.tail_lo:g}, {hv.tail_hi:g}], q_M={qM:g}, n={j4}",
                            float(beta[-1]), float(betae[-1]), float(T.qmodel_beta(qM)),
                            "E3 log 2/log(2 q_M) (asymptotic, mean-field)", valid=ok and conv,
                            reason=why or ("" if conv else f"not converged in depth: beta = {beta[0]:.3f} at n={j}, "
                                           f"{beta[-1]:.3f} at n={j4}")))
            data[name] = {"depth": np.asarray(depths), "edges": sec["edges"].data, "P": sec["P"].data,
                          "P_se": sec["P"].stderr, "v2": v2, "v2_se": v2e, "v2_exact": v2x, "beta": beta,
                          "beta_se": betae, "beta_E3": T.qmodel_beta(qM)}
    run = runs["qmodel_response"]
    ok, why = _common_validity(run)
    sec = _section(run.sections, "response").quantities
    w, we = sec["width"].data, sec["width"].stderr
    n = run.plan.depths[-1]
    rows.append(Row("qmodel", f"response variance, n={n}", float(w[-1] ** 2), float(2 * w[-1] * we[-1]), float(n),
                    "E4: binomial walk, variance n", valid=ok, reason=why))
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
        for key, what in (("point_tensile_legs", "tensile legs, point load, light cone"),
                          ("body_tensile_legs", "tensile legs, gravity"),
                          ("body_stress", "grains pulled upward, gravity")):
            rows.append(Row("negative", f"{what}, p_M={pM:g}, n={n}", float(q[key].data[-1]),
                            float(q[key].stderr[-1]), role="measurement", scene=label))
        data["p_M"].append(pM)
        for key, short in (("point_tensile_legs", "point_legs"), ("body_tensile_legs", "body_legs"),
                           ("body_stress", "body_stress")):
            data[short].append(float(q[key].data[-1]))
            data[short + "_se"].append(float(q[key].stderr[-1]))
    return rows, data
