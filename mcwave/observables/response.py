"""Averaged response to the point load, the renormalised ray speed c_R, the ray peaks,
and how well the mean is resolved.

**c_R from second moments** (models with rays). With h the horizontal stress (the wave
equation's S on the half sites, the three-leg lattice's X = Fx / tan psi) and
J = sum_i x_i h_i in cells, every realisation obeys, per layer m,

    J[m+1] - J[m] = r^2 sum_i (1 + v_i) P_i          (wave; E10 summed once)
    J[m+1] - J[m] = sum_i (1 - p_i) Ft_i             (three-leg)

so <J> grows by c^2(m) F per layer, c(m) the ray speed of the mean field (cells per
layer): c^2/c0^2 = 1 + <sum_i v P>/F for the wave, exactly 1 - <p> for the three-leg
lattice (E6). On a window (a, b] of recorded depths

    c_R^2 = (<J>[b] - <J>[a]) / (F (t_b - t_a)),     t = model.moment_time,

is the layer average of c^2(m) over m = a .. b-1: linear in the data, exact whatever the
load's shape, and what second-order theory and homogenisation predict. The headline
window ends at the deepest recorded depth and starts at the first recorded depth past the
medium's transient (theory.ray_transient, fixed by the scene before any data), or at 0.
Every window between consecutive recorded depths is stored too.

**Peaks** (positions and widths, peaks.two_peaks, refitted in every jackknife replicate)
are reported only at depths where the two peaks are resolved, which is decided before
any data from the baseline's peaks (the same scheme and load without disorder, run here
once) widened by the disorder's broadening: separation >= RESOLVED_WIDTHS widths. The
peak speed is the least-squares slope of the half separation over those depths.

Also how well the mean is resolved: the spread of single responses (sqrt of the summed
per-site variances), its growth rate per layer (parametric growth under noise redrawn in
time, docs/physics.md section 8.3), and the signal-to-noise ratio of the mean,
||<G>|| / ||stderr||. Below SNR_BURIED the mean is buried in noise and the peak estimates refuse (NaN and a note).

A site's standard error is NaN where one jackknife group holds far more than its share of
the squared deviations (stats.dominated): a few realisations set the mean there (the
light cone's edge), and the error would be as rough as they are (docs/physics.md 8.8)."""
import math
from dataclasses import dataclass

import numpy as np

from .. import peaks
from ..errors import SceneError
from ..results import Quantity, Row
from ..stats import DOMINANT_EXCESS, dominated
from .base import Moments, Observable, jackknife_groups, key

SNR_BURIED = 3.0
RESOLVED_WIDTHS = 6.0   # two peaks are resolved when they lie this many widths apart


def growth_rate(depths, spread):
    """Least-squares slope of log(spread^2) against layer: the variance growth rate."""
    n = np.asarray(depths, dtype=np.float64)
    ok = (n > 0) & np.isfinite(spread) & (spread > 0)
    if ok.sum() < 2:
        return np.nan
    return float(np.polyfit(n[ok], 2.0 * np.log(spread[ok]), 1)[0])


BACKGROUNDS = ("none", "body")   # observables.response.background


@dataclass(frozen=True)
class Options:
    """What the point load is added to: nothing (the point channel), or the body channel's
    load, gravity plus the overload if any (the differential response, module docstring)."""

    background: str = "none"


class Response(Observable):
    """<G(x, z)>: stress per site at the recorded depths per unit point load."""

    name = "response"
    baseline = True
    tally_dims = {"G": ("x",), "J": ("scalar",)}

    @classmethod
    def option(cls, t):
        """`response = true` (the point channel) or a table {background = "none" | "body"}."""
        sub = t.switch_or_table(cls.name)
        if sub is None:
            return None
        o = Options(sub.string("background", "none", choices=BACKGROUNDS))
        sub.finish()
        return o

    @classmethod
    def channels(cls, scene):
        return ("point",) if scene.observables.response.background == "none" else ("body", "perturbed")

    @classmethod
    def check(cls, scene):
        load = scene.load
        if load.point == 0.0:
            raise SceneError("observables.response: needs a point load (set load.point, e.g. 1.0)")
        if scene.observables.response.background == "body" and load.gravity == 0.0 and load.overload is None:
            raise SceneError('observables.response.background: "body" needs a load on the body channel to add '
                             'the point load to (set load.gravity > 0 or load.overload)')

    def __init__(self, plan):
        super().__init__(plan)
        m = self.model
        self.background = self.scene.observables.response.background
        # the differential response of a nonlinear lattice depends on the point load's size relative
        # to the background: no exact reference (the baseline is the same scheme, same loads, no disorder)
        self.exact = m.mean_equals_baseline() and not (self.background != "none" and m.rearranged)
        if m.has_rays:
            self.windows = self._windows()
            self.c_window = self._c_window()

    @property
    def estimates(self):
        if self.model.has_rays:
            return ("G", "c_R", "c_R_windows", "peak_speed", "peak_right", "peak_left", "width_right",
                    "width_left")
        return ("G", "peak_centre", "width")

    def new_tally(self):
        t = {key("G", di): Moments.empty(self.model.L) for di in range(len(self.depths))}
        if self.model.has_rays:
            t.update({key("J", di): Moments.empty(1) for di in range(len(self.depths))})
        return t

    def tally_bytes(self):
        return 16 * len(self.depths) * (self.model.L + 1)

    def accumulate(self, tally, di, n, batch):
        F, s, m = self.scene.load.point, batch.stress(n), self.model
        if self.background == "none":
            k = batch.channel("point")
            tally[key("G", di)].add(s[k] / F)
            if m.has_rays:
                tally[key("J", di)].add(m.horizontal_moment(batch.state, k)[None, :] / F)
            return
        k, b = batch.channel("perturbed"), batch.channel("body")     # same medium, same overload
        tally[key("G", di)].add((s[k] - s[b]) / F)
        if m.has_rays:
            J = m.horizontal_moment(batch.state, k) - m.horizontal_moment(batch.state, b)
            tally[key("J", di)].add(J[None, :] / F)

    # ---- the ray speed from second moments
    def _windows(self):
        """(a, b] between consecutive recorded depths, from 0."""
        d = [n for n in self.depths if n > 0]
        return list(zip([0] + d[:-1], d))

    def _c_window(self):
        """(a, b) of the headline c_R, or (None, reason) when the depths do not allow it."""
        b = self.depths[-1]
        t = self.model.ray_transient()
        if t == 0:
            return (0, b) if b > 0 else (None, "no recorded depth below the top")
        past = [n for n in self.depths if n >= t]
        if len(past) < 2:
            return None, (f"the medium's transient lasts {t} layers: record a depth >= {t} and a deeper one "
                          f"(recorded: {list(self.depths)})")
        return past[0], b

    def speeds(self, tally, windows):
        """c_R (physical: horizontal length per unit depth) on each window (a, b]; NaN where
        c_R^2 <= 0 (no real ray speed)."""
        m = self.model
        return np.array([math.sqrt(c2) * m.dx / m.dz if c2 > 0 else math.nan
                         for c2 in self.squared_speeds(tally, windows)])

    def squared_speeds(self, tally, windows):
        """c_R^2 in cells per layer, squared, on each window (a, b]: the growth of <J>."""
        m = self.model
        J = {0: 0.0}
        J.update({n: float(tally[key("J", di)].mean[0]) for di, n in enumerate(self.depths)})
        return np.array([(J[b] - J[a]) / (m.moment_time(b) - m.moment_time(a)) for a, b in windows])

    # ---- peaks
    def _profiles(self, tally):
        return np.stack([tally[key("G", di)].mean for di in range(len(self.depths))])

    def peak_table(self, tally):
        """Per depth: right and left peak positions and widths (physical units), fitted on
        this tally's mean; for models without rays, the centroid and width of the single
        peak."""
        m = self.model
        c = m.load_site
        fit = (lambda g: peaks.two_peaks(g, c)) if m.has_rays else (lambda g: peaks.central_peak(g, c))
        table = np.asarray([fit(g) for g in self._profiles(tally)]) * m.dx
        table[:, :2 if m.has_rays else 1] += m.x()[c]     # positions: from the load's site to x's origin
        return table

    def peak_speed(self, tally, use, table=None):
        """Slope of the half peak separation against depth over the depth indices `use`
        (`table`: this tally's peak_table, when the caller has it already)."""
        table = self.peak_table(tally) if table is None else table
        z = np.asarray(self.depths, dtype=np.float64)[use] * self.model.dz
        return peaks.ray_speed(z, 0.5 * (table[use, 0] - table[use, 1]))

    def resolved(self, baseline_table):
        """Per depth, whether the peaks are resolved (decided from the baseline, not the data)."""
        m = self.model
        n = np.asarray(self.depths, dtype=np.float64)
        wb = 0.5 * (baseline_table[:, 2] + baseline_table[:, 3]) / m.dx
        width = np.sqrt(wb**2 + m.broadening_cells() * n)
        sep = (baseline_table[:, 0] - baseline_table[:, 1]) / m.dx
        with np.errstate(invalid="ignore"):
            return (n > 0) & np.isfinite(sep) & (sep >= RESOLVED_WIDTHS * width)

    def first_resolved_depth(self):
        """Smallest depth at which the peaks would be resolved (a hint for the user):
        2 c0 n >= RESOLVED_WIDTHS sqrt(w^2 + D n), w the load's width, D the model's rough
        growth rate of a peak's variance (the disorder's broadening included)."""
        m = self.model
        c, D, w2 = m.c0_cells, m.diffusion_cells(), self.scene.load.point_width ** 2
        k2 = RESOLVED_WIDTHS**2
        # 4 c^2 n^2 - k^2 D n - k^2 w^2 >= 0
        return int(math.ceil((k2 * D + math.sqrt(k2 * k2 * D * D + 16 * c * c * k2 * w2)) / (8 * c * c)))

    # ---- finalize
    def finalize(self, total, blocks):
        m = self.model
        n, mean, err = self.moments(total, "G")
        x = m.x()
        z = np.asarray(self.depths, dtype=np.float64) * m.dz
        # the far edges of the light cone, where a few realisations set the mean: no error there
        untrusted = np.stack([dominated(total[key("G", di)], [t[key("G", di)] for t in blocks])
                              for di in range(len(self.depths))])
        q = {
            "x": Quantity(x, "1", "horizontal position of each site", dims=("x",), scene_units="length"),
            "depth": self.depth_quantity(),
            "z": Quantity(z, "1", "recorded depths, z = n dz", dims=("depth",), scene_units="length"),
            "G": Quantity(mean, "1", "averaged response <G(x, z)> per unit point load, per "
                          "site (rows: recorded depths)", np.where(untrusted, np.nan, err), n,
                          "standard error over realisations; NaN where one jackknife group holds more than "
                          f"{DOMINANT_EXCESS:g} beyond its share of the squared deviations (a few realisations "
                          "set the mean, and the error would be as rough as they are)",
                          ("depth", "x"), "1/length"),
        }
        spread = np.sqrt(np.nansum(err**2, axis=1) * n)
        with np.errstate(divide="ignore", invalid="ignore"):   # no noise: infinite SNR
            snr = np.sqrt((mean**2).sum(axis=1)) / np.sqrt(np.nansum(err**2, axis=1))
        rate = growth_rate(self.depths, spread)
        buried = bool(not snr[-1] >= SNR_BURIED)
        q["spread"] = Quantity(spread, "1", "rms size of single responses' deviation from the mean, "
                               "sqrt(sum_i var G_i), per depth", dims=("depth",))
        q["snr"] = Quantity(snr, "1", "signal to noise of the mean response, ||<G>|| / ||stderr||", dims=("depth",))
        q["variance_growth_rate"] = Quantity(np.float64(rate), "1", "slope of log(spread^2) against depth "
                                             "in layers (parametric growth per layer)")
        rows = [Row(f"SNR of <G> n={self.depths[-1]}", snr[-1],
                    note="BURIED IN NOISE: the mean is not resolved" if buried else "")]
        if untrusted[-1].any():
            rows.append(Row(f"sites of <G> without an error n={self.depths[-1]}", float(untrusted[-1].sum()),
                            note="stderr NaN: a few realisations set the mean there (docs/physics.md 8.8)"))
        if np.isfinite(rate) and rate > 1e-3:
            rows.append(Row("variance growth rate per layer", rate))
        attrs = {"channel": "point" if self.background == "none" else "perturbed - body",
                 "background": self.background, "point_load": self.scene.load.point,
                 "point_width": self.scene.load.point_width, "mean_buried_in_noise": buried,
                 "snr_buried_below": SNR_BURIED,
                 "G_stderr_refused_sites": untrusted.sum(axis=1).astype(np.int64)}
        base = self.plan.baseline()["response"]
        exact = self.exact
        if m.has_rays:
            self._finalize_rays(total, blocks, q, rows, attrs, base, buried, exact)
        else:
            self._finalize_central(blocks, q, rows, n, base, exact)
        return self.section(q, attrs, rows, coords=("z", "window_start", "window_end"))

    def _finalize_central(self, blocks, q, rows, n, base, exact):
        table, table_err = jackknife_groups(blocks, self.peak_table)
        ref = self.peak_table(base)
        q["peak_centre"] = _col(table, table_err, 0, n, "centroid of the response")
        q["width"] = _col(table, table_err, 1, n, "rms width of the response")
        q["width_clean"] = Quantity(ref[:, 1], "1", "rms width of the same scheme's response without "
                                    "disorder" + (" (the exact mean, E4)" if exact else ""), dims=("depth",),
                                    scene_units="length")
        what = self.model.baseline_name() + (", exact" if exact else "")
        rows.append(Row(f"response width^2 at n={self.depths[-1]}", table[-1, 1] ** 2,
                        2 * table[-1, 1] * table_err[-1, 1],
                        ref[-1, 1] ** 2, f"reference: {what}", exact))

    def _finalize_rays(self, total, blocks, q, rows, attrs, base, buried, exact):
        m, nd = self.model, len(self.depths)
        ref = self.peak_table(base)
        resolved = self.resolved(ref)
        full = self.peak_table(total)
        failed = [d for d, ok, t in zip(self.depths, resolved, full) if ok and not np.isfinite(t).all()]
        use = np.flatnonzero(resolved & np.isfinite(full).all(axis=1)) if not buried else np.array([], int)
        head = [self.c_window] if self.c_window[0] is not None else []

        def estimate(t):
            fitted = self.peak_table(t)          # once per replicate: the peak fits are the costly part
            table = np.full((nd, 4), np.nan)
            table[use] = fitted[use]
            out = {"c_R": self.speeds(t, head) if head else np.array([np.nan]),
                   "windows": self.speeds(t, self.windows), "table": table,
                   "peak_speed": np.array([self.peak_speed(t, use, fitted)])}
            if leaning:
                out.update(self._ray_slopes_and_weights(t, use, fitted))
            return out
        leaning = getattr(m, "leaning", False)
        val, err = jackknife_groups(blocks, estimate)
        n = total[key("G", 0)].n
        if head:
            a, b = self.c_window
            c_note = f"second moments, layers {a}-{b - 1}"
            attrs["c_R_window"] = [a, b]
        else:
            c_note = self.c_window[1]
        table, table_err = val["table"], err["table"]
        c_refused = self._c_refusal(total, head, val["c_R"], err["c_R"], buried, len(blocks))
        if c_refused:
            val["c_R"], err["c_R"] = np.array([np.nan]), np.array([np.nan])
            attrs["c_R_note"] = c_refused
            c_note = c_refused[len("REFUSED: "):]
        if buried:       # every window's c_R too
            val["windows"], err["windows"] = (np.full_like(val["windows"], np.nan),) * 2
            attrs["c_R_windows_note"] = c_refused
        q["c_R"] = Quantity(val["c_R"][0], "1", f"renormalised ray speed (horizontal length per unit depth) "
                            f"from the growth of the second moment of <G> ({c_note})", err["c_R"][0], n,
                            "jackknife over groups")
        q["c_R_windows"] = Quantity(val["windows"], "1", "c_R from second moments on each window "
                                    "(window_start, window_end] of recorded depths", err["windows"], n,
                                    "jackknife over groups", ("window",))
        q["window_start"] = Quantity(np.array([w[0] for w in self.windows]), "1", "depth a of each window "
                                     "(a, b]: the layers a .. b-1 are averaged", dims=("window",))
        q["window_end"] = Quantity(np.array([w[1] for w in self.windows]), "1", "depth b of each window (a, b]",
                                   dims=("window",))
        q["c0"] = Quantity(np.float64(m.c0), "1", "bare ray speed of the model (horizontal length per unit depth)")
        q["resolved"] = Quantity(resolved, "1", f"peaks resolved at this depth: separation >= {RESOLVED_WIDTHS:g} "
                                 "widths, predicted from the baseline (no disorder) widened by the disorder's "
                                 "broadening", dims=("depth",))
        for j, (name, what) in enumerate((("peak_right", "position of the right peak"),
                                          ("peak_left", "position of the left peak"),
                                          ("width_right", "Gaussian width of the right peak"),
                                          ("width_left", "Gaussian width of the left peak"))):
            q[name] = _col(table, table_err, j, n, what + " (NaN where not resolved)")
        peak_note = self._peak_note(use, resolved, failed, buried)
        refused = peak_note.startswith("REFUSED")
        ps, ps_err = (val["peak_speed"], err["peak_speed"]) if not refused else (np.array([np.nan]),) * 2
        q["peak_speed"] = Quantity(ps[0], "1", "ray speed from the peaks: slope of the half peak separation "
                                   "against depth over the resolved depths", ps_err[0], n, "jackknife over groups")
        attrs["peak_speed_depths"] = [int(self.depths[i]) for i in use]
        attrs["peak_speed_note"] = peak_note
        ref_speed = peaks.ray_speed(np.asarray(self.depths, float)[use] * m.dz, 0.5 * (ref[use, 0] - ref[use, 1]))
        q["G_clean"] = Quantity(self._profiles(base), "1", "the same scheme and load without disorder "
                                "(the baseline" + (", equal to the exact mean)" if exact else ")"),
                                dims=("depth", "x"), scene_units="1/length")
        q["peak_speed_clean"] = Quantity(np.float64(ref_speed), "1", "peak speed of the baseline, same depths")
        q["width_clean"] = Quantity(np.where(resolved, 0.5 * (ref[:, 2] + ref[:, 3]), np.nan), "1",
                                    "mean Gaussian width of the baseline's peaks (NaN where not resolved)",
                                    dims=("depth",), scene_units="length")
        what = m.baseline_name() + (", exact" if exact else "")
        ok = bool(head) and not c_refused
        ref_c, ref_c_name = self._c_reference(base, head)
        rows.append(Row(f"c_R ({c_note})" if ok else "c_R (second moments)", val["c_R"][0], err["c_R"][0],
                        ref_c if ok else math.nan,
                        f"reference: {ref_c_name}, {what}" if ok else c_refused or "REFUSED: " + c_note,
                        exact and ok))
        if ok:      # a refused c_R has nothing to compare
            rows += self._theory_rows(val["c_R"][0], err["c_R"][0])
        if leaning:
            self._store_leaning(val, err, n, q, rows, refused, use)
        deepest = use[-1] if use.size else None
        rows.append(Row(f"peak speed (depths {', '.join(str(self.depths[i]) for i in use) or 'none'})", ps[0],
                        ps_err[0], ref_speed,
                        peak_note if refused else "; ".join(x for x in (f"reference: {what}", peak_note) if x),
                        exact))
        if deepest is not None and not buried:
            w = 0.5 * (table[deepest, 2] + table[deepest, 3])
            rows.append(Row(f"peak width at n={self.depths[deepest]}", w,
                            0.5 * math.hypot(table_err[deepest, 2], table_err[deepest, 3]),
                            float(q["width_clean"].data[deepest]), f"reference: {what}", exact))

    def _ray_slopes_and_weights(self, tally, use, table=None):
        """Rays of different slopes (a leaning middle leg, docs/physics.md section 3.7): each
        peak's slope of position against depth over the depth indices `use`, and the weight
        on either side of the load per depth (the centre site shared half and half).
        `table`: this tally's peak_table, when the caller has it already."""
        m = self.model
        table = self.peak_table(tally) if table is None else table
        z = np.asarray(self.depths, dtype=np.float64)[use] * m.dz
        G = self._profiles(tally) * m.site_measure
        c = m.load_site
        half = 0.5 * G[:, c]
        return {"slopes": np.array([peaks.ray_speed(z, table[use, 0]), peaks.ray_speed(z, table[use, 1])]),
                "weights": np.stack([G[:, c + 1:].sum(axis=1) + half, G[:, :c].sum(axis=1) + half])}

    def _store_leaning(self, val, err, n, q, rows, refused, use):
        """The two rays' slopes and weights beside the OSL closure of the mean lattice."""
        m = self.model
        lp, lm, wp, wm = m.osl_rays()
        s, s_err = (val["slopes"], err["slopes"]) if not refused else (np.full(2, np.nan),) * 2
        w, w_err = val["weights"], err["weights"]
        scale = m.dx / m.dz
        for j, side in enumerate(("right", "left")):
            q[f"ray_slope_{side}"] = Quantity(s[j], "1", f"slope dx/dz of the {side} peak's position against depth "
                                              "over the resolved depths", s_err[j], n, "jackknife over groups")
            q[f"weight_{side}"] = Quantity(w[j], "1", f"share of the load on the {side} of the load's site (the "
                                           "site itself counted half), per depth", w_err[j], n,
                                           "jackknife over groups", ("depth",))
        closure = f"reference: {m.osl_rays_name}, l^2 - mu l - c0^2 = 0 (continuum)"
        rows.append(Row("right ray slope", s[0], s_err[0], lp * scale, closure))
        rows.append(Row("left ray slope", s[1], s_err[1], lm * scale, closure))
        rows.append(Row(f"right ray weight n={self.depths[-1]}", w[0, -1], w_err[0, -1], wp,
                        "reference: -l-/(l+ - l-), OSL closure (continuum)"))

    def _c_reference(self, base, head):
        """(value, name) of the c_R the row compares with: the model's mean ray speed, or, for
        the differential response of a nonlinear lattice, which has none, the baseline's own."""
        if self.background != "none" and self.model.rearranged:
            return (float(self.speeds(base, head)[0]) if head else math.nan), "c_R of the baseline"
        return self.model.mean_ray_speed(*self.c_window), self.model.mean_ray_speed_name

    def _c_refusal(self, total, head, c, c_err, buried, n_blocks):
        """'REFUSED: ...' when the headline c_R must not be stored as a number: the mean is
        buried in noise, or c_R^2 <= 0 (on all the data or in a jackknife replicate, where
        the error of c_R^2 is as large as c_R^2 itself); '' otherwise."""
        if not head:
            return ""       # no window: refused with its own reason already
        if buried:
            return "REFUSED: mean response buried in noise"
        c2 = float(self.squared_speeds(total, head)[0])
        if not c2 > 0:
            return (f"REFUSED: c_R^2 = {c2:.3g} <= 0 (cells^2 per layer^2): no real ray speed; record deeper "
                    f"depths or more realisations")
        if n_blocks >= 2 and not (np.isfinite(c[0]) and np.isfinite(c_err[0])):
            return ("REFUSED: c_R^2 <= 0 in a jackknife replicate: its error is as large as c_R^2 itself; "
                    "use more realisations")
        return ""

    def headline(self, section):
        q, exact = section.quantities, self.exact
        if not self.model.has_rays:
            return [("width", -1, float(q["width_clean"].data[-1]) if exact else math.nan)]
        head = self.c_window[0] is not None
        out = [("c_R", 0, self.model.mean_ray_speed(*self.c_window) if exact and head else math.nan),
               ("peak_speed", 0, float(q["peak_speed_clean"].data) if exact else math.nan)]
        if "weight_right" in q:        # a leaning middle leg: the weight is linear in <G> (E6 exact)
            m = self.model          # the baseline: the pure lattice at <p>
            G, c = q["G_clean"].data[-1] * m.site_measure, m.load_site
            w = float(G[c + 1:].sum() + 0.5 * G[c])
            out += [("ray_slope_right", 0, math.nan), ("ray_slope_left", 0, math.nan),
                    ("weight_right", -1, w if exact else math.nan)]
        used = section.attrs["peak_speed_depths"]
        if used:                        # the deepest depth whose peaks were fitted
            i = list(self.depths).index(used[-1])
            # the baseline's own right peak: the two rays' widths differ when the middle leg leans
            w_ref = peaks.two_peaks(q["G_clean"].data[i], self.model.load_site)[2] * self.model.dx
            out.append(("width_right", i, float(w_ref) if exact else math.nan))
        return out

    def _peak_note(self, use, resolved, failed, buried):
        """Which depths the peak speed leaves out and why; 'REFUSED: ...' with what to record
        instead when fewer than two remain."""
        if buried:
            return "REFUSED: mean response buried in noise"
        left = [f"n={d} unresolved" for d, ok in zip(self.depths, resolved) if not ok and d > 0]
        left += [f"n={d} peak fit failed" for d in failed]
        note = f"left out: {', '.join(left)}" if left else ""
        if use.size < 2:
            return (f"REFUSED: peaks resolved at {use.size} recorded depth(s); record at least two depths >= "
                    f"{self.first_resolved_depth()} (separation >= {RESOLVED_WIDTHS:g} widths)"
                    + (f"; {note}" if note else ""))
        return note

    def _theory_rows(self, c, se):
        """Rows of the model's theory for c_R on the headline window (Model.ray_speed_theory)."""
        m = self.model
        a, b = self.c_window
        out = []
        for name, value, _exact, valid, reason in m.ray_speed_theory(a, b, se / m.c0):
            pred = value * m.c0
            z = (c - pred) / se if se > 0 else math.nan
            z_note = f"z = {z:+.2f}" if math.isfinite(z) else "no z-score: c_R refused" if not math.isfinite(c) else ""
            out.append(Row(f"c_R theory: {name}", pred if valid else math.nan,
                           note=z_note if valid else f"out of range: {reason}"))
        return out


def _col(table, err, j, n, description):
    return Quantity(table[:, j], "1", description + " at each recorded depth",
                    err[:, j], n, "jackknife over groups", ("depth",), "length")
