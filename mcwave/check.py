"""`mcwave check`: the simulation against theory, side by side, with an honest verdict.

A built-in suite of check scenes (mcwave/scenes/checks, also jobs/checks) is run in turn;
for each, predictions of mcwave.theory are computed for the same parameters and the same
estimator, and a table prints: quantity, theory, prediction, measured +- standard error,
z-score, verdict, and the time each check took. `--quick` (under ~2 minutes on 2 ranks)
uses fewer realisations and sweep points than the full suite (an overnight job).

Verdicts. z = (measured - predicted) / sqrt(se^2 + se_theory^2), se_theory = 0 for the
closed forms and quadratures used here (their errors are < 1e-10). A row

* agrees        when |z| < 3 (Z_AGREE),
* disagrees     when |z| >= 3,
* outside range when a validity condition of its theory fails (the reason is printed):
  a truncated expansion (second order) is only in range while its estimated next term is
  at most half the measurement's standard error (TRUNCATION_FRACTION), so that it moves z
  by at most 1/2 and a 3-sigma disagreement still means something; an
  asymptotic result only when the data have converged to it; and every row only when
  its mean is resolved (not buried in noise) and the run finished,
* measured      when there is no theory (negative-force frequencies): value +- error only.

Rows have a role: "check" rows carry the verdict of the suite (exit code 1 if any
disagrees); "reference" rows put PHYSICS.md's continuum formulas next to the same
measurement where the grid theory supersedes them, to show by how much they fail.

Estimators (all computed here from the per-block tallies of the response, correlation and
histogram observables, errors by the delete-a-group jackknife over blocks):

* E10 ray speed: M2[n] = sum_i i^2 <G>(i, n); with layers n and n+1 recorded,
  1 - c_R^2/c0^2 = 1 - (dM2[n1] - dM2[n0]) / (2 r^2 (n1 - n0)), dM2[n] = M2[n+1] - M2[n],
  is the layer average over n0 < n <= n1 of -<sum_i v s>/F (E10 exactly). It is the k -> 0
  ray speed of the mean field, independent of the load's shape.
* peaks: the engine's own peak estimator (Response.peak_table, ray_speed) is applied to
  the theory's mean response, so prediction and measurement share it.
* correlation side peak: the engine's Correlation.side_peaks on the predicted C(D).
* q-model moments and tail exponent: from the stored integer histogram counts.
"""
import math
import os
import sys
import time
import traceback
from dataclasses import dataclass, field
from importlib import resources
from types import SimpleNamespace

import numpy as np

from .errors import McwaveError, RunError

Z_AGREE = 3.0
TRUNCATION_FRACTION = 0.5  # a truncated theory is in range while its next term <= this x se
AGREES, DISAGREES, OUTSIDE, MEASURED = "agrees", "disagrees", "outside range", "measured"
FORMAT = "mcwave-check"
FORMAT_VERSION = 1
FULL_FACTOR = 16          # full suite: realisations x FULL_FACTOR


# ------------------------------------------------------------------ rows and verdicts


@dataclass
class Row:
    """One line of the check table."""

    check: str
    quantity: str
    measured: float
    se: float
    prediction: float = math.nan
    theory: str = ""
    se_theory: float = 0.0
    valid: bool = True
    reason: str = ""
    role: str = "check"          # "check" | "reference" | "measurement"
    z: float | None = None       # set to override the z-score (e.g. a look-elsewhere z)
    time_s: float = math.nan     # the wall time of its scene (sweeps) or of its whole check
    scene: str = ""              # the scene it comes from, when one scene makes the row

    @property
    def zscore(self):
        if self.z is not None:
            return self.z
        return z_score(self.measured, self.se, self.prediction, self.se_theory)

    @property
    def verdict(self):
        return verdict(self.zscore, self.valid, self.role != "measurement" and math.isfinite(self.prediction))


def z_score(measured, se, prediction, se_theory=0.0):
    """(measured - prediction) / sqrt(se^2 + se_theory^2); nan if undefined, +-inf for an
    exact disagreement without error."""
    if not (math.isfinite(measured) and math.isfinite(prediction)):
        return math.nan
    s = math.hypot(se if math.isfinite(se) else math.nan, se_theory)
    d = measured - prediction
    if not math.isfinite(s):
        return math.nan
    if s == 0:
        return 0.0 if d == 0 else math.copysign(math.inf, d)
    return d / s


def verdict(z, valid=True, has_theory=True):
    """'measured' without theory, 'outside range' if a validity condition fails, else
    'agrees' for |z| < Z_AGREE and 'disagrees' otherwise (a nan z disagrees: the estimate
    or its error could not be formed)."""
    if not has_theory:
        return MEASURED
    if not valid:
        return OUTSIDE
    return AGREES if (math.isfinite(z) and abs(z) < Z_AGREE) or z == 0 else DISAGREES


def look_elsewhere_z(z_abs_max, m):
    """Two-sided single-test z equivalent to the largest |z| of m independent standard
    normal values being z_abs_max: p = 1 - (1 - 2 Phi(-z))^m, z_eq = Phi^-1(1 - p/2),
    clipped at 0 (a maximum smaller than typical is no evidence of anything). Correlated
    values make fewer independent tries than m, so this errs towards 'agrees' only by
    the factor m / m_effective in p."""
    from scipy.stats import norm

    if not math.isfinite(z_abs_max) or m < 1:
        return math.nan
    p = -math.expm1(m * math.log1p(-2.0 * norm.sf(abs(z_abs_max)))) if abs(z_abs_max) < 37 else 0.0
    return max(0.0, float(norm.isf(max(p, 1e-300) / 2.0)))


# ------------------------------------------------------------------ scene templates


def templates_dir():
    """The built-in check scenes (also reachable as jobs/checks in a checkout)."""
    return resources.files("mcwave") / "scenes" / "checks"


def template_names():
    return sorted(p.name for p in templates_dir().iterdir() if p.name.endswith(".toml"))


def load_template(name):
    """A check scene file as a dict (TOML)."""
    try:
        import tomllib
    except ImportError:  # Python 3.10
        import tomli as tomllib
    return tomllib.loads((templates_dir() / name).read_text())


def _set(d, dotted, value):
    keys = dotted.split(".")
    for k in keys[:-1]:
        d = d.setdefault(k, {})
    d[keys[-1]] = value


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"cannot write {v!r} to a scene")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} to a scene")


def dump_scene(d, comment=""):
    """A scene dict (top-level scalars, then tables of scalars and inline tables) as TOML."""
    lines = [f"# {c}" for c in comment.splitlines()] if comment else []
    for k, v in d.items():
        if not isinstance(v, dict):
            lines.append(f"{k} = {_toml_value(v)}")
    for k, v in d.items():
        if isinstance(v, dict):
            lines.append(f"\n[{k}]")
            lines += [f"{kk} = {_toml_value(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


def make_scene(template, label, out_dir, changes=(), scale=1.0):
    """The Scene of a check: a template with dotted-key changes, realisations x scale,
    written to out_dir/label.h5."""
    from .scene import parse_scene

    d = load_template(template)
    for k, v in dict(changes).items():
        _set(d, k, v)
    ens = d.setdefault("ensemble", {})
    if scale != 1.0 and "ensemble.realisations" not in dict(changes):
        block = int(ens.get("block", 64))
        ens["realisations"] = max(block, int(round(ens.get("realisations", 1024) * scale / block)) * block)
    _set(d, "output.path", os.path.join(out_dir, label + ".h5"))
    text = dump_scene(d, f"mcwave check scene {label}, from {template}")
    return parse_scene(text, source=f"checks/{template}[{label}]")


def clean_changes(template):
    """Changes turning a wave check scene into its same-scheme noiseless baseline (one
    realisation: without noise every realisation is the same)."""
    return {"model.noise": {"amplitude": 0.0}, "ensemble.realisations": 1, "ensemble.block": 1,
            "ensemble.batch": 1, "observables.negative": False}


# ------------------------------------------------------------------ estimator helpers


def _obs(plan, name):
    for o in plan.observables:
        if o.name == name:
            return o
    raise RunError(f"check: scene {plan.scene.source} has no {name} observable")


def _blocks(result, name):
    return [b[name] for b in result.ordered()]


def _section(sections, name):
    for s in sections:
        if s.name == name:
            return s
    raise RunError(f"check: no {name} section")


def _fake(name, arrays):
    """A tally whose Moments means are the given per-depth arrays: lets the engine's
    estimators run on a theory's profiles."""
    return {f"{name}@{di}": SimpleNamespace(mean=np.asarray(a, float)) for di, a in enumerate(arrays)}


def jackknife(result, name, estimator):
    from .observables.base import jackknife_groups

    return jackknife_groups(_blocks(result, name), estimator)


def e10_pairs(depths):
    """Layers n recorded together with n+1: (n, index of n, index of n+1)."""
    depths = list(depths)
    return [(n, i, depths.index(n + 1)) for i, n in enumerate(depths) if n + 1 in depths]


def e10_windows(depths):
    """Windows (n0, n1] between recorded pairs: all consecutive ones and the widest."""
    p = [n for n, _, _ in e10_pairs(depths)]
    w = list(zip(p[:-1], p[1:]))
    if len(p) > 2:
        w.append((p[0], p[-1]))
    return w


def e10_estimator(plan):
    """tally -> 1 - c_R^2/c0^2 on each window of e10_windows (E10, per unit load)."""
    m = plan.model
    depths = list(plan.depths)
    x2 = (np.arange(m.L) - m.centre).astype(float) ** 2
    pairs = {n: (i, j) for n, i, j in e10_pairs(depths)}
    windows = e10_windows(depths)
    r2 = m.r**2

    def est(tally):
        M2 = np.array([x2 @ tally[f"G@{di}"].mean for di in range(len(depths))])
        d1 = {n: M2[j] - M2[i] for n, (i, j) in pairs.items()}
        return np.array([1.0 - (d1[b] - d1[a]) / (2.0 * r2 * (b - a)) for a, b in windows])
    return est, windows


def widths(table):
    """Mean of the right and left peak widths per depth."""
    return 0.5 * (table[:, 2] + table[:, 3])


def slope(x, y):
    """Least-squares slope of y = b x through the origin (the diffusive law: the peak
    variance grows by 2 Gamma per layer from the load's own)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    return float((x * y).sum() / (x * x).sum())


# ------------------------------------------------------------------ checks


@dataclass
class Run:
    scene: object
    plan: object
    result: object
    sections: list
    wall_s: float


@dataclass
class Check:
    """A named check: its scenes for a mode, and the analysis of their runs (root)."""

    name: str
    title: str
    scenes: object           # callable(mode) -> [(label, template, changes)]
    analyse: object          # callable(runs {label: Run}, mode) -> (rows, {name: array})
    data: dict = field(default_factory=dict)


def _eps_label(eps):
    return f"{eps:g}".replace(".", "p")


# ---- c_R from E10, frozen noise

FROZEN_EPS = {"quick": [0.1, 0.3, 0.5, 0.7, 0.9],
              "full": [0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9]}


def _scenes_cR_frozen(mode):
    return [(f"cR_frozen_eps{_eps_label(e)}", "wave_cR_frozen.toml",
             {"model.noise.amplitude": e, "ensemble.seed": 1010 + k}) for k, e in enumerate(FROZEN_EPS[mode])]


def _e10_measure(run):
    est, windows = e10_estimator(run.plan)
    val, err = jackknife(run.result, "response", est)
    return windows, val, err


def _buried(run):
    try:
        return bool(_section(run.sections, "response").attrs.get("mean_buried_in_noise", False))
    except RunError:
        return False


def _common_validity(run):
    """Conditions every row of a run needs: complete, mean resolved."""
    if not run.result.complete:
        return False, f"run incomplete ({run.result.stop_reason})"
    if _buried(run):
        return False, "mean response buried in noise"
    return True, ""


def _analyse_cR_frozen(runs, mode):
    from . import theory as T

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
    from . import theory as T

    vb = T.vbar2_uniform(eps)
    if vb == 0:
        return 0.0
    ratio = T.e10_shift_stationary(vb, r, ell, tau) / vb
    return abs(1.0 - T.cR_homogenised(eps) ** 2 - vb) * ratio**2


def _analyse_cR_block(runs, mode):
    from . import theory as T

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


# ---- three-leg lattice, E5/E6

def _scenes_threeleg(mode):
    return [("threeleg_cR", "threeleg_cR.toml", {})]


def _analyse_threeleg(runs, mode):
    from . import theory as T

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


# ---- peaks and broadening

def _scenes_peaks(mode):
    return [("peaks", "wave_peaks.toml", {}), ("peaks_clean", "wave_peaks.toml", clean_changes("wave_peaks.toml")),
            ("broadening", "wave_broadening.toml", {}),
            ("broadening_clean", "wave_broadening.toml", clean_changes("wave_broadening.toml"))]


def _peak_predictions(run, vbar2):
    """Peak table and c_R of the lattice Bourret mean response for this scene."""
    from . import theory as T

    w, plan = run.plan.scene.model, run.plan
    G = T.bourret_mean_response(w.courant, plan.point_profile() / plan.scene.load.point, plan.depths,
                                vbar2, w.ell, w.tau, cells="fixed")
    resp = _obs(plan, "response")
    fake = _fake("G", G)
    return resp.peak_table(fake), resp.ray_speed(fake), G


def _analyse_peaks(runs, mode):
    from . import theory as T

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


# ---- correlation

def _scenes_correlation(mode):
    return [("corr_wave", "wave_correlation.toml", {}), ("corr_threeleg", "threeleg_correlation.toml", {}),
            ("corr_qmodel", "qmodel_correlation.toml", {})]


def _autocorr(G):
    f = np.fft.rfft(G)
    return np.fft.fftshift(np.fft.irfft(f.real**2 + f.imag**2, n=len(G)))


def _analyse_correlation(runs, mode):
    from . import theory as T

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
    """Tail exponent beta of log(P(v)/v^prefactor) = c - a v^beta on [lo, hi] (bins with
    >= 10 counts, Poisson weights); like mcwave.tails.tail_exponent, which is prefactor 0."""
    import warnings

    from scipy.optimize import OptimizeWarning, curve_fit

    centres, counts = np.asarray(centres, float), np.asarray(counts, float)
    sel = (centres >= lo) & (centres <= hi) & (counts >= 10) & (centres > 0)
    if sel.sum() < 4 or total <= 0:
        return math.nan
    v = centres[sel]
    y = np.log(counts[sel] / (total * width)) - prefactor * np.log(v)
    sigma = 1.0 / np.sqrt(counts[sel])
    sl, ic = np.polyfit(v, y, 1, w=1.0 / sigma)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OptimizeWarning)
            popt, _ = curve_fit(lambda x, c, a, b: c - a * x**b, v, y, p0=(ic, max(-sl, 1e-3), 1.0), sigma=sigma,
                                absolute_sigma=True, bounds=([-np.inf, 1e-8, 0.1], [np.inf, np.inf, 20.0]),
                                maxfev=4000)
    except (RuntimeError, ValueError):
        return math.nan
    return float(popt[2])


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
    from . import theory as T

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


SUITE = [
    Check("cR_frozen", "c_R/c0 against eps, frozen noise (E10; homogenised and second order)",
          _scenes_cR_frozen, _analyse_cR_frozen),
    Check("cR_block", "c_R/c0 against eps, block noise (E10; second order on the grid)",
          _scenes_cR_block, _analyse_cR_block),
    Check("white", "white-in-time noise: c_R = c0 (E9)", _scenes_white, _analyse_white),
    Check("threeleg", "three-leg lattice, random p: c_R = c0(<p>) (E5, E6)", _scenes_threeleg, _analyse_threeleg),
    Check("peaks", "ray peaks and their broadening against the same-scheme noiseless run",
          _scenes_peaks, _analyse_peaks),
    Check("correlation", "correlation side peak; none in the q-model (E11, E12)",
          _scenes_correlation, _analyse_correlation),
    Check("qmodel", "q-model P(v), <v^2>, beta, response (E1, E3, E4)", _scenes_qmodel, _analyse_qmodel),
    Check("negative", "negative-force frequency against disorder (no theory)", _scenes_negative, _analyse_negative),
]


# ------------------------------------------------------------------ command line


def configure(parser):
    parser.add_argument("--quick", action="store_true",
                        help="the quick suite (under ~2 minutes on 2 ranks); default: the full suite")
    parser.add_argument("--output", default=os.path.join("results", "check.h5"), metavar="PATH",
                        help="check file (HDF5; default results/check.h5); the scenes' result files go "
                             "to a folder beside it named after it")
    parser.add_argument("--force", action="store_true", help="overwrite an existing check file")
    parser.add_argument("--only", metavar="NAMES", help="comma-separated check names to run (see --list)")
    parser.add_argument("--list", action="store_true", help="list the checks and their scenes, and exit")
    parser.add_argument("--scale", type=float, default=1.0, metavar="F",
                        help="multiply every scene's realisations by F (errors shrink like 1/sqrt(F))")


def _selected(args):
    if not args.only:
        return list(SUITE)
    names = [n.strip() for n in args.only.split(",") if n.strip()]
    known = {c.name for c in SUITE}
    bad = [n for n in names if n not in known]
    if bad:
        raise RunError(f"--only: unknown check {', '.join(bad)} (known: {', '.join(sorted(known))})")
    return [c for c in SUITE if c.name in names]


def scene_dir(output):
    stem = os.path.splitext(output)[0]
    return stem + "_scenes"


def main(args, comm):
    from .ensemble import RunOptions, collective
    from .runner import run_scene
    from .store import check_writable

    root = comm.Get_rank() == 0
    mode = "quick" if args.quick else "full"
    if not args.scale > 0:
        raise RunError(f"--scale: must be > 0, got {args.scale:g}")
    checks = _selected(args)
    scale = args.scale * (1.0 if args.quick else FULL_FACTOR)
    out_dir = scene_dir(args.output)
    plans = collective(comm, lambda: [(c, [(lab, make_scene(t, lab, out_dir, ch, scale))
                                           for lab, t, ch in c.scenes(mode)]) for c in checks])
    if args.list:
        if root:
            for c, scenes in plans:
                print(f"{c.name}: {c.title}")
                for lab, s in scenes:
                    print(f"    {lab:28s} {s.source}  ({s.ensemble.realisations} realisations)")
        return 0
    collective(comm, lambda: check_writable(args.output, overwrite=args.force) if root else None)
    t_all = time.perf_counter()
    rows, data, timing = [], {}, {}
    progress = root and sys.stderr.isatty()
    for c, scenes in plans:
        t0 = time.perf_counter()
        runs = {}
        for lab, s in scenes:
            ts = time.perf_counter()
            if progress:
                sys.stderr.write(f"\rcheck {c.name}: {lab} ...".ljust(60))
                sys.stderr.flush()
            plan, result, sections = run_scene(s, comm, RunOptions(label=lab), force=True)
            runs[lab] = Run(s, plan, result, sections, time.perf_counter() - ts)

        def analyse():
            if not root:
                return None
            try:
                return c.analyse(runs, mode)
            except McwaveError:
                raise
            except Exception:
                traceback.print_exc()
                raise
        out = collective(comm, analyse)
        dt = time.perf_counter() - t0
        if root:
            new, d = out
            for r in new:
                r.time_s = runs[r.scene].wall_s if r.scene in runs else dt
            rows += new
            data[c.name] = d
            timing[c.name] = {"wall_s": dt, "scenes": {lab: r.wall_s for lab, r in runs.items()}}
    if progress:
        sys.stderr.write("\r" + " " * 60 + "\r")
    total = time.perf_counter() - t_all
    code = 0
    if root:
        print(report(rows, timing, total, mode, comm.Get_size()))
        path = write_check(args.output, rows, data, timing, total, mode, plans, comm.Get_size())
        print(f"-> {path}")
        code = 1 if any(r.verdict == DISAGREES and r.role == "check" for r in rows) else 0
    return comm.bcast(code, root=0)


# ------------------------------------------------------------------ table and file


def _fmt_val(v, digits=6):
    if v is None or not math.isfinite(v):
        return "-"
    return f"{v:.{digits}g}"


def _fmt_meas(v, e):
    if not math.isfinite(v):
        return "nan"
    if not math.isfinite(e) or e <= 0:
        return f"{v:.6g}"
    d = max(0, 1 - int(math.floor(math.log10(e))))
    return f"{v:.{d}f} +- {e:.2g}"


def _fmt_pred(p, e):
    """A prediction with as many decimals as its measurement shows."""
    if not math.isfinite(p):
        return "-"
    if not math.isfinite(e) or e <= 0:
        return f"{p:.6g}"
    d = max(0, 1 - int(math.floor(math.log10(e))))
    return f"{p:.{d}f}"


def _table(rows, with_time=True):
    head = ("check", "quantity", "theory", "prediction", "measured", "z", "verdict") + (("time",) if with_time else ())
    body = []
    for r in rows:
        z = r.zscore
        zs = "-" if not math.isfinite(z) and not math.isinf(z) else f"{z:+.2f}"
        body.append((r.check, r.quantity, r.theory, _fmt_pred(r.prediction, r.se), _fmt_meas(r.measured, r.se),
                     zs if r.role != "measurement" else "-", r.verdict) +
                    ((f"{r.time_s:.1f} s",) if with_time else ()))
    widths = [max(len(str(x[i])) for x in [head] + body) for i in range(len(head))]
    lines = ["  ".join(str(c).ljust(w) for c, w in zip(x, widths)).rstrip() for x in [head] + body]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return lines


def report(rows, timing, total, mode, n_ranks):
    """The text mcwave check prints."""
    checks = [r for r in rows if r.role != "reference"]
    refs = [r for r in rows if r.role == "reference"]
    out = [f"mcwave check ({mode} suite, {n_ranks} rank(s)): simulation against theory; "
           f"agrees if |z| < {Z_AGREE:g}",
           f"z = (measured - prediction)/se; outside range: a validity condition fails (reasons below; a "
           f"truncated theory needs its next order <= {TRUNCATION_FRACTION:g} se);",
           "time: the row's own scene in sweeps, else its whole check (scenes and analysis)", ""]
    out += _table(checks)
    notes = [r for r in checks if r.reason and r.verdict in (OUTSIDE, DISAGREES)]
    if notes:
        out += ["", "outside range / disagreements:"]
        out += [f"  {r.check}: {r.quantity} [{r.theory}]: {r.reason}" for r in notes]
    if refs:
        out += ["", "PHYSICS.md continuum formulas against the same measurements (superseded by the grid theory):"]
        out += _table(refs, with_time=False)
    counts = {v: sum(r.verdict == v for r in checks) for v in (AGREES, DISAGREES, OUTSIDE, MEASURED)}
    out += ["", "time per check: " + ", ".join(f"{k} {v['wall_s']:.1f} s" for k, v in timing.items()),
            f"{counts[AGREES]} agree, {counts[DISAGREES]} disagree, {counts[OUTSIDE]} outside range, "
            f"{counts[MEASURED]} measured without theory; total {total:.1f} s"]
    return "\n".join(out)


def _write_tree(g, d):
    for k, v in d.items():
        if isinstance(v, dict):
            _write_tree(g.create_group(k), v)
        elif isinstance(v, str):
            g.attrs[k] = v
        else:
            a = np.asarray(v)
            if a.dtype == object:
                a = np.asarray(v, dtype=float)
            g.create_dataset(k, data=a)


def write_check(path, rows, data, timing, total, mode, plans, n_ranks):
    """The check file: /table (one row per line of the report), /checks/<name>/... (the
    arrays the plots need), /scenes/<label> (scene text and result file), timing."""
    import h5py

    from .store import provenance

    os.makedirs(os.path.dirname(os.path.abspath(path)) or ".", exist_ok=True)
    tmp = path + ".tmp"
    s = h5py.string_dtype()
    dt = np.dtype([("check", s), ("quantity", s), ("theory", s), ("prediction", "f8"), ("se_theory", "f8"),
                   ("measured", "f8"), ("stderr", "f8"), ("z", "f8"), ("verdict", s), ("reason", s),
                   ("role", s), ("time_s", "f8"), ("scene", s)])
    table = np.array([(r.check, r.quantity, r.theory, r.prediction, r.se_theory, r.measured, r.se, r.zscore,
                       r.verdict, r.reason, r.role, r.time_s, r.scene) for r in rows], dtype=dt)
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs.update({"format": FORMAT, "format_version": FORMAT_VERSION, "mode": mode, "total_s": total,
                            "z_agree": Z_AGREE})
            f.attrs.update(provenance(n_ranks))
            f.create_dataset("table", data=table)
            _write_tree(f.create_group("checks"), data)
            sg = f.create_group("scenes")
            for c, scenes in plans:
                for lab, sc in scenes:
                    ds = sg.create_dataset(lab, data=sc.text)
                    ds.attrs.update({"check": c.name, "result": sc.output,
                                     "wall_s": timing.get(c.name, {}).get("scenes", {}).get(lab, math.nan)})
            tg = f.create_group("timing")
            for k, v in timing.items():
                tg.attrs[k] = v["wall_s"]
        os.replace(tmp, path)
    except OSError as e:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise RunError(f"--output: cannot write {path}: {e.strerror or e}") from None
    return path


def read_table(path):
    """The rows of a check file as a list of dicts (for scripts and tests)."""
    import h5py

    with h5py.File(path, "r") as f:
        if f.attrs.get("format") != FORMAT:
            raise RunError(f"{path}: not an mcwave check file")
        t = f["table"][()]
    dec = lambda x: x.decode() if isinstance(x, bytes) else x  # noqa: E731
    return [{k: dec(row[k]) for k in t.dtype.names} for row in t]
