"""Weight-weight correlations: C(D) of the response to the zero-mean part of a random
overload without gravity (the `fluct` channel, docs/physics.md section 6.7; E11, E12), and
the full correlation C_total(D) of the weights under gravity plus the whole overload (the
`body` channel, docs/physics.md section 9.8).

C_total is connected about the exact mean stress per depth m_n (Model.mean_body_stress):
per realisation (1/L) sum_i (w_i - m_n)(w_{i+D} - m_n), whose mean is the site-averaged
covariance (1/L) sum_i <w_i w_{i+D}> - m_n^2 exactly (the site average of <w_i> is m_n by
conservation, E7). Subtracting the exact m_n, not the realisation's own mean, leaves no
O(1/L) bias; subtracting it before correlating, rather than m_n^2 after, removes the
realisation's total load fluctuation times m_n from the noise. For the fluct channel m = 0
and the same formula is C.

Side peaks (models with rays): the highest peak at D > 0 beyond half the ray separation
(side_region), its position, height and Gaussian width (peaks.fit_peak, refitted in every
jackknife replicate). A side peak is *resolved* at a depth, decided on all the data, when C
falls below half its height between it and the central peak and before the end of the box
(the half-maximum region lies inside the side region), it stands SIDE_Z standard errors
above 0, and the fit is a maximum; elsewhere the width (and every side-peak estimate of
C_total) is refused: NaN and a note.

Per realisation C(D) = (1/L) sum_i y_i y_{i+D} (periodic), computed by FFT along the site
axis of the whole batch at once: numpy's FFT transforms every column with the same
operations in the same order, so the numbers do not depend on the batch size (tested to the
bit in tests/test_ensemble.py), and the batched call is 2.5-3x faster than a loop. The dataset
holds the response to the zero-mean part of the overload (the mean load is not run
through the medium), which is what exposes the side peaks at D = +-2 c_R z."""
import math
from dataclasses import dataclass

import numpy as np

from .. import peaks
from ..errors import SceneError
from ..results import Quantity, Row
from .base import Moments, Observable, jackknife_groups, key


def circular_autocorrelation(y):
    """(1/L) sum_i y_i y_{i+D} for D = -L//2 .. L - L//2 - 1, for each column of y (L, B)."""
    L = y.shape[0]
    f = np.fft.rfft(y, axis=0)
    return np.fft.fftshift(np.fft.irfft(f.real**2 + f.imag**2, n=L, axis=0), axes=0) / L


CHANNELS = ("fluct", "body")          # the load channels a correlation may read (plan.CHANNELS)
TALLY = {"fluct": "C", "body": "C_total"}
SIDE_Z = 5.0       # a resolved side peak stands this many standard errors above 0


@dataclass(frozen=True)
class Options:
    """The channels correlated, in the order of CHANNELS."""

    channels: tuple = ("fluct",)


class Correlation(Observable):
    name = "correlation"

    @classmethod
    def option(cls, t):
        """`correlation = true` (the fluct channel) or a table {channels = ["fluct", "body"]}."""
        sub = t.switch_or_table(cls.name)
        if sub is None:
            return None
        chosen = sub.string_list("channels", ["fluct"], choices=CHANNELS)
        sub.finish()
        return Options(tuple(c for c in CHANNELS if c in chosen))

    @classmethod
    def channels(cls, scene):
        return scene.observables.correlation.channels

    @classmethod
    def check(cls, scene):
        chosen, o = cls.channels(scene), scene.load.overload
        where = "observables.correlation:" if chosen == ("fluct",) else 'observables.correlation.channels: "fluct"'
        if "fluct" in chosen and (o is None or not o.random):
            raise SceneError(f"{where} needs a random overload (set load.overload)")
        if "body" in chosen and scene.load.gravity == 0.0 and (o is None or (o.mean == 0.0 and not o.random)):
            raise SceneError('observables.correlation.channels: "body" needs a load on the body channel '
                             '(set load.gravity > 0 or load.overload)')

    @property
    def estimates(self):
        fluct = ("C", "central_height", "side_position", "side_height", "side_width")
        body = ("C_total", "total_central_height", "total_side_position", "total_side_height", "total_side_width")
        return (fluct if "fluct" in self.chosen else ()) + (body if "body" in self.chosen else ())

    tally_dims = {"C": ("D",), "C_total": ("D",)}

    def __init__(self, plan):
        super().__init__(plan)
        self.chosen = self.channels(self.scene)
        self.mean_stress = np.array([self.model.mean_body_stress(n) for n in self.depths])

    def new_tally(self):
        return {key(TALLY[c], di): Moments.empty(self.model.L) for c in self.chosen for di in range(len(self.depths))}

    def tally_bytes(self):
        return 16 * len(self.depths) * self.model.L * len(self.chosen)

    def accumulate(self, tally, di, n, batch):
        for c in self.chosen:
            y = batch.stress(n)[batch.channel(c)]
            if c == "body":
                y = y - self.mean_stress[di]
            tally[key(TALLY[c], di)].add(circular_autocorrelation(y))

    def side_region(self, n):
        """Sites (offsets D > 0, in cells) searched for the side peak at depth n: beyond
        half the ray separation for models with rays, beyond 4 sqrt(n) otherwise."""
        m = self.model
        lo = m.c0_cells * n if m.has_rays else 4.0 * math.sqrt(max(n, 1))   # half the ray separation
        return int(math.ceil(max(lo, 2.0))), m.L - m.centre

    def side_peaks(self, tally, name="C", use=None):
        """Per depth: side-peak position D (physical) and height, central height C(0), and
        the side peak's Gaussian width (physical; NaN at depths where `use` is not set), the
        side peak fitted on this tally's mean of `name` (peaks.fit_peak, refitted per
        replicate)."""
        m = self.model
        out = []
        for di, n in enumerate(self.depths):
            C = tally[key(name, di)].mean
            lo, hi = self.side_region(n)
            pos, width = peaks.fit_peak(C, m.centre + lo, m.centre + hi)
            height = float(np.interp(pos, np.arange(C.size), C)) if math.isfinite(pos) else math.nan
            width = width * m.dx if use is not None and use[di] else math.nan
            out.append(((pos - m.centre) * m.dx, height, C[m.centre], width))
        return np.array(out)

    def resolved(self, total, name):
        """Per depth, whether the side peak of `name` is resolved (module docstring), decided
        on all the data, and why not ('' where it is)."""
        m = self.model
        if not m.has_rays:
            return np.zeros(len(self.depths), bool), ["a scalar model has no rays, so no side peak (E12)"] * len(
                self.depths)
        why = []
        for di, n in enumerate(self.depths):
            mom = total[key(name, di)]
            lo, hi = self.side_region(n)
            a0, b0 = m.centre + lo, m.centre + hi
            region = peaks.peak_region(mom.mean, a0, b0)
            reason = ""
            if region is None:
                reason = "no positive maximum beyond half the ray separation"
            elif region[0] <= a0 or region[1] >= b0 - 1:
                reason = "C does not fall to half the side maximum on both sides of it (no separated peak)"
            else:
                top = region[0] + int(np.argmax(mom.mean[region[0]:region[1] + 1]))
                z = mom.mean[top] / mom.stderr[top] if mom.stderr[top] > 0 else math.inf
                if not z >= SIDE_Z:
                    reason = f"the side maximum stands only {z:.1f} standard errors above 0 (need {SIDE_Z:g})"
                else:
                    pos, width = peaks.fit_peak(mom.mean, a0, b0)
                    if not math.isfinite(width):
                        reason = "the Gaussian fit of its top is not a maximum"
                    elif pos - m.centre < 1.5 * m.c0_cells * n:
                        reason = (f"its maximum lies at D = {(pos - m.centre) * m.dx:.4g}, nearer c0 z than "
                                  f"2 c0 z = {2 * m.c0 * n * m.dz:.4g}: not the rays' side peak")
            why.append(reason)
        return np.array([not r for r in why]), why

    def refusal_note(self, why):
        """The attribute text of the depths whose side peak is refused, and why."""
        if len(set(why)) == 1 and why[0]:
            return "REFUSED at every depth: " + why[0]
        return "; ".join(f"REFUSED at n={n}: {r}" for n, r in zip(self.depths, why) if r)

    def finalize(self, total, blocks):
        q, attrs, rows = {}, {"channels": list(self.chosen)}, []
        if "fluct" in self.chosen:
            self._finalize_fluct(total, blocks, q, attrs, rows)
        if "body" in self.chosen:
            self._finalize_body(total, blocks, q, attrs, rows)
        return self.section(q, attrs, rows)

    def _side_quantities(self, q, attrs, prefix, table, table_err, n, use, why, what):
        d, jk = ("depth",), "jackknife over groups"
        q[prefix + "side_width"] = Quantity(table[:, 3], "1", f"Gaussian width of the side peak of {what} "
                                            "(NaN where not resolved)", table_err[:, 3], n, jk, d, "length")
        q[prefix + "side_resolved"] = Quantity(use, "1", f"side peak of {what} resolved at this depth: half "
                                               f"maximum inside the side region, >= {SIDE_Z:g} standard errors",
                                               dims=d)
        attrs[prefix + "side_note"] = self.refusal_note(why)

    def side_table(self, total, blocks, name):
        """The jackknifed side_peaks of `name`, with the depths whose side peak is resolved
        and the reasons of those where it is not; a resolved depth whose width has no finite
        error (the fit fails in a replicate) is refused too. The side peak's position and
        height are NaN where it is not resolved (C(0), column 2, stays)."""
        use, why = self.resolved(total, name)
        table, table_err = jackknife_groups(blocks, lambda t: self.side_peaks(t, name, use))
        if len(blocks) >= 2:
            for di in np.flatnonzero(use & ~np.isfinite(table_err[:, 3])):
                use[di] = False
                why[di] = "the fit fails in a jackknife replicate (the peak is not stable)"
                table[di, 3] = table_err[di, 3] = math.nan
        table[~use, :2], table_err[~use, :2] = math.nan, math.nan
        return table, table_err, use, why

    def _finalize_fluct(self, total, blocks, q, attrs, rows):
        m = self.model
        n, mean, err = self.moments(total, "C")
        table, table_err, use, why = self.side_table(total, blocks, "C")
        z = np.asarray(self.depths, dtype=np.float64) * m.dz
        side_z = []
        for di, d in enumerate(self.depths):
            lo, hi = self.side_region(d)
            sl = slice(m.centre + lo, m.centre + hi)
            with np.errstate(invalid="ignore", divide="ignore"):
                ratio = np.where(err[di, sl] > 0, mean[di, sl] / err[di, sl], np.nan)
            side_z.append(ratio[np.isfinite(ratio)].max() if np.isfinite(ratio).any() else np.nan)
        o = self.scene.load.overload
        d, jk = ("depth",), "jackknife over groups"
        q.update({
            "D": Quantity((np.arange(m.L) - m.centre) * m.dx, "1", "separation D", dims=("D",),
                          scene_units="length"),
            "depth": self.depth_quantity(),
            "C": Quantity(mean, "1", "C(D) of the response to the zero-mean part of the overload",
                          err, n, "standard error over realisations", ("depth", "D"), "stress^2"),
            "central_height": Quantity(table[:, 2], "1", "C(0)", table_err[:, 2], n, jk, d, "stress^2"),
            "side_position": Quantity(table[:, 0], "1", "position of the highest peak at D > 0 "
                                      "outside the central region (NaN where not resolved)", table_err[:, 0], n,
                                      jk, d, "length"),
            "side_height": Quantity(table[:, 1], "1", "C at the side-peak position (NaN where not resolved)",
                                    table_err[:, 1], n, jk, d, "stress^2"),
            "side_max_z": Quantity(np.array(side_z), "1", "largest C/stderr in the side region "
                                   "(a side peak stands out when this is large)", dims=d),
            "side_bare": Quantity(2 * m.c0 * z, "1", "2 c0 z: side-peak position without disorder", dims=d,
                                  scene_units="length"),
        })
        self._side_quantities(q, attrs, "", table, table_err, n, use, why, "C")
        rows.append(Row(f"C(0) n={self.depths[-1]}", table[-1, 2], table_err[-1, 2],
                        note=f"overload variance {o.variance:g}"))
        if m.has_rays:
            rows.append(Row(f"side peak D n={self.depths[-1]}", table[-1, 0], table_err[-1, 0],
                            2 * m.c0 * z[-1], "reference: 2 c0 z" if use[-1] else "REFUSED: " + why[-1]))
        rows.append(Row(f"side region max C/stderr n={self.depths[-1]}", side_z[-1],
                        note="no side peak expected" if not m.has_rays else ""))
        attrs.update({"channel": "fluct", "part": "zero-mean part of the overload (mean load not run)",
                      "overload_variance": o.variance})

    def _finalize_body(self, total, blocks, q, attrs, rows):
        m = self.model
        n, mean, err = self.moments(total, "C_total")
        table, table_err, use, why = self.side_table(total, blocks, "C_total")
        d, jk = ("depth",), "jackknife over groups"
        q.setdefault("D", Quantity((np.arange(m.L) - m.centre) * m.dx, "1", "separation D", dims=("D",),
                                   scene_units="length"))
        q.setdefault("depth", self.depth_quantity())
        q.update({
            "C_total": Quantity(mean, "1", "C_total(D): correlation of the weights under gravity plus the whole "
                                "overload, connected about the exact mean stress per depth", err, n,
                                "standard error over realisations", ("depth", "D"), "stress^2"),
            "mean_stress": Quantity(self.mean_stress, "1", "exact mean stress per site <w> the weights are "
                                    "centred on", dims=d, scene_units="stress"),
            "total_central_height": Quantity(table[:, 2], "1", "C_total(0), the variance of a weight",
                                             table_err[:, 2], n, jk, d, "stress^2"),
            "total_side_position": Quantity(table[:, 0], "1", "position of the side peak of C_total (NaN where "
                                            "not resolved)", table_err[:, 0], n, jk, d, "length"),
            "total_side_height": Quantity(table[:, 1], "1", "C_total at the side-peak position (NaN where not "
                                          "resolved)", table_err[:, 1], n, jk, d, "stress^2"),
        })
        self._side_quantities(q, attrs, "total_", table, table_err, n, use, why, "C_total")
        last = self.depths[-1]
        rows.append(Row(f"C_total(0) n={last}", table[-1, 2], table_err[-1, 2],
                        note=f"mean stress {self.mean_stress[-1]:g}"))
        if use[-1]:
            rows.append(Row(f"C_total side peak D n={last}", table[-1, 0], table_err[-1, 0]))
            rows.append(Row(f"C_total side peak width n={last}", table[-1, 3], table_err[-1, 3]))
        else:
            rows.append(Row(f"C_total side peak n={last}", math.nan,
                            note="REFUSED: " + why[-1]))
        attrs["body_part"] = "gravity plus the whole overload, centred on the exact mean stress"

    def headline(self, section):
        out = []
        if "fluct" in self.chosen:
            out += [("side_position", -1, math.nan)] if self.model.has_rays else []
            out += [("central_height", -1, math.nan)]
        if "body" in self.chosen:
            v2 = self.model.exact_v2(self.depths)      # C_total(0) = (<v^2> - 1) <w>^2 where it is exact
            m = self.mean_stress[-1]
            exact = float((v2[-1] - 1.0) * m * m) if v2 is not None and m > 0 else math.nan
            out += [("total_central_height", -1, exact)]
        return out
