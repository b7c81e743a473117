"""The machinery of `mcwave check`: rows and verdicts, check scenes from templates, and
what the checks share: the jackknife over a run's groups, the ray speed on the response's
own windows, and fake tallies that let the engine's estimators run on a theory's profiles."""
import math
import os
from dataclasses import dataclass, field
from importlib import resources
from types import SimpleNamespace

import numpy as np

from .. import tomlw
from ..errors import RunError
from ..observables.base import key
from ..theory.rays import TRUNCATION_FRACTION  # noqa: F401  (a truncated theory: next term <= this x se)

Z_AGREE = 3.0
AGREES, DISAGREES, OUTSIDE, MEASURED = "agrees", "disagrees", "outside range", "measured"
FORMAT = "mcwave-check"
FORMAT_VERSION = 2        # 2: netCDF-4 dimensions (store.write_group), /table a group of columns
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
    import tomllib

    return tomllib.loads((templates_dir() / name).read_text())


def dump_scene(d, comment=""):
    """A scene dict as TOML text (mcwave.tomlw)."""
    return tomlw.dumps(d, header=comment)


def make_scene(template, label, out_dir, changes=(), scale=1.0):
    """The Scene of a check: a template with dotted-key changes, realisations x scale,
    written to out_dir/label.h5."""
    from ..scene import parse_scene

    d = load_template(template)
    for k, v in dict(changes).items():
        tomlw.set_key(d, k, v)
    ens = d.setdefault("ensemble", {})
    more = {"output.path": os.path.join(out_dir, label + ".h5")}
    if scale != 1.0 and "ensemble.realisations" not in dict(changes):
        block = int(ens.get("block", 64))
        more["ensemble.realisations"] = max(block, int(round(ens.get("realisations", 1024) * scale / block)) * block)
    text = tomlw.derive(d, more, f"mcwave check scene {label}, from {template}")
    return parse_scene(text, source=f"checks/{template}[{label}]")



# ------------------------------------------------------------------ estimator helpers


def _obs(plan, name):
    try:
        return plan.observable(name)
    except KeyError:
        raise RunError(f"check: scene {plan.scene.source} has no {name} observable") from None


def _groups(result, name):
    return [g[name] for g in result.ordered()]


def _section(sections, name):
    for s in sections:
        if s.name == name:
            return s
    raise RunError(f"check: no {name} section")


def _fake(name, arrays):
    """A tally whose Moments means are the given per-depth arrays: lets the engine's
    estimators run on a theory's profiles."""
    return {key(name, di): SimpleNamespace(mean=np.asarray(a, float)) for di, a in enumerate(arrays)}


def jackknife(result, name, estimator):
    from ..observables.base import jackknife_groups

    return jackknife_groups(_groups(result, name), estimator)


def ray_speeds(run):
    """c_R/c0 of a run on the windows of its response (Response.windows between recorded
    depths, then the headline window c_window when the depths allow one), by the jackknife over
    groups of Response.speeds: the estimator `mcwave run` stores. Returns (windows, value,
    se, headline): headline is False when the last window is not the headline one."""
    resp = _obs(run.plan, "response")
    windows = list(resp.windows)
    headline = resp.c_window[0] is not None
    if headline:
        windows.append(tuple(resp.c_window))
    c0 = run.plan.model.c0
    val, err = jackknife(run.result, "response", lambda t: resp.speeds(t, windows) / c0)
    return windows, val, err, headline


def widths(table):
    """Mean of the right and left peak widths per depth."""
    return 0.5 * (table[:, 2] + table[:, 3])


def slope(x, y):
    """Least-squares slope of y = b x through the origin (the diffusive law: the peak
    variance grows by 2 Gamma per layer from the load's own)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    return float((x * y).sum() / (x * x).sum())


def resolved_depths(run):
    """(indices of the depths the response's peak speed uses, why it refuses: '' when it
    does not)."""
    sec = _section(run.sections, "response")
    depths = list(run.plan.depths)
    note = sec.attrs.get("peak_speed_note", "")
    use = np.array([depths.index(d) for d in sec.attrs.get("peak_speed_depths", [])], dtype=int)
    return use, note if note.startswith("REFUSED") else ""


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
    """A named check: its scenes for a mode, and the analysis of their runs (root); `dims`
    names the axes of the arrays its analysis returns (the check file's dimensions, the
    same at every level of its data), `coords` those arrays that are coordinates of
    another axis (eps of a sweep's points)."""

    name: str
    title: str
    scenes: object           # callable(mode) -> [(label, template, changes)]
    analyse: object          # callable(runs {label: Run}, mode) -> (rows, {name: array | {name: array}})
    dims: dict = field(default_factory=dict)
    coords: tuple = ()


def dims_table(spec):
    """Check.dims from {dims: "name name ..."}: every named array has those dims."""
    return {name: tuple(dims) for dims, names in spec.items() for name in names.split()}



def _eps_label(eps):
    return f"{eps:g}".replace(".", "p")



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
