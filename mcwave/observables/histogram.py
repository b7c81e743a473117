"""Stress histogram P(w/<w>) under gravity, <v^2>, and the tail exponent beta.

<w> at depth n is the exact mean stress per site, n * gravity + <overload> (E2, E7),
so no ensemble mean enters the binning. Each realisation's histogram is an estimate
of P; their spread gives the standard error, which accounts for the correlations
between sites of one realisation that a Poisson error would ignore. A bin with few or no
counts has no spread to speak of, so its error is never below the Poisson error of its
counts plus one (for an empty bin, the Poisson bound ~1 / (samples x bin width)).

<v^2> is the mean over sites and realisations of v^2, from the field itself (not the
bins, so nothing outside the range is lost): the quantity the exact q-model recursion
(theory.qmodel_two_point) and the limit law E1 (3/2) are written in.

beta_local is the local exponent d log(-log S) / d log v of the survival function S(v), exact at
the bin edges from the raw counts (tails.local_exponent; docs/physics.md section 2.5): flat in v
where the tail has converged to log S ~ -a v^beta."""
import math
from dataclasses import dataclass

import numpy as np

from .. import tails
from ..errors import SceneError
from ..results import Quantity, Row
from ..theory.rays import TRUNCATION_FRACTION
from .base import Counts, Moments, Observable, jackknife_groups, key


@dataclass(frozen=True)
class Options:
    """Bins of v = w/<w> on [lo, hi); the tail exponent is fitted on [tail_lo, tail_hi]
    to log(P / v^prefactor) = c - a v^beta."""

    bins: int
    lo: float
    hi: float
    tail_lo: float
    tail_hi: float
    prefactor: float = 0.0


class Histogram(Observable):
    name = "histogram"
    reads = ("body",)

    @classmethod
    def option(cls, t):
        """`histogram = true` (the defaults) or a table {bins, range, tail, prefactor}."""
        sub = t.switch_or_table(cls.name)
        return None if sub is None else cls._options(sub)

    @staticmethod
    def _options(t):
        bins = t.integer("bins", 240, lo=2, hi=10**6)
        lo, hi = t.number_pair("range", [-2.0, 10.0])
        tail_lo, tail_hi = t.number_pair("tail", [1.5, hi])
        if tail_lo < lo or tail_hi > hi:
            raise SceneError(f"{t.key('tail')}: must lie inside range [{lo:g}, {hi:g}]")
        prefactor = t.number("prefactor", 0.0, lo=-10.0, hi=10.0)
        t.finish()
        return Options(bins, lo, hi, tail_lo, tail_hi, prefactor)

    @classmethod
    def check(cls, scene):
        if scene.load.gravity == 0.0:
            raise SceneError("observables.histogram: needs gravity (set load.gravity > 0)")

    def __init__(self, plan):
        super().__init__(plan)
        self.h = self.scene.observables.histogram
        self.edges = np.linspace(self.h.lo, self.h.hi, self.h.bins + 1)
        self.width = (self.h.hi - self.h.lo) / self.h.bins
        self.mean_stress = np.array([self.model.mean_body_stress(n) for n in self.depths])

    estimates = ("P", "below", "above", "v2", "beta", "beta_local")
    tally_dims = {"P": ("slot",), "counts": ("slot",), "v2": ("scalar",)}

    def tally_bytes(self):
        return 24 * len(self.depths) * (self.h.bins + 3)

    def new_tally(self):
        t = {}
        for di in range(len(self.depths)):
            t[key("P", di)] = Moments.empty(self.h.bins + 2)
            t[key("counts", di)] = Counts.empty(self.h.bins + 2)
            t[key("v2", di)] = Moments.empty(1)
        return t

    def accumulate(self, tally, di, n, batch):
        if not self.mean_stress[di] > 0:
            return
        field = batch.stress(n)[batch.channel("body")]
        scale = 1.0 / self.mean_stress[di]
        c = tails.bin_counts(field, scale, self.h.lo, self.h.hi, self.h.bins)
        tally[key("v2", di)].add(tails.mean_square(field, scale)[None, :])
        tally[key("counts", di)].counts += c.sum(axis=1).astype(np.int64)
        c /= field.shape[0]
        c[1:-1] /= self.width
        tally[key("P", di)].add(c)

    def tail_fits(self, tally, starts=None, prefactor=None):
        """Per depth, the tail fit (c, a, beta) of tails.tail_fit (None where impossible),
        each started from `starts[di]` if given; `prefactor` overrides the scene's."""
        centres = 0.5 * (self.edges[1:] + self.edges[:-1])
        pre = self.h.prefactor if prefactor is None else prefactor
        out = []
        for di in range(len(self.depths)):
            c = tally[key("counts", di)].counts
            p0 = starts[di] if starts is not None else None
            out.append(tails.tail_fit(centres, c[1:-1], c.sum(), self.width, self.h.tail_lo, self.h.tail_hi, pre, p0))
        return out

    def betas(self, tally, starts=None, prefactor=None):
        return np.array([math.nan if f is None else f[2] for f in self.tail_fits(tally, starts, prefactor)])

    def extrapolation_depths(self):
        """Indices of the depths j, 4j, 16j with 16j the deepest recorded, or None."""
        d = self.depths[-1]
        if d % 16 or d // 16 not in self.depths or d // 4 not in self.depths:
            return None
        return [self.depths.index(d // 16), self.depths.index(d // 4), len(self.depths) - 1]

    def beta_extrapolated(self, total, blocks, prefactor=None, starts=None):
        """beta at infinite depth, from the fits at depths j, 4j, 16j by tails.richardson,
        which assumes corrections in powers of j^-1/2 (derived for the q-model's P(v),
        docs/physics.md 10.6; assumed for the others, the residual being its self-check).
        Returns (value, jackknife error, estimated residual, note): value and error nan and
        the note "REFUSED: ..." unless the three fits exist and the residual is at most
        TRUNCATION_FRACTION of the error, so that it moves a z-score by at most that much."""
        idx = self.extrapolation_depths()
        if idx is None:
            return (math.nan, math.nan, math.nan,
                    f"REFUSED: needs depths j, 4j, 16j with 16j = {self.depths[-1]} the deepest recorded")
        if starts is None:      # the replicates start from the full sample's fit (finalize has it)
            starts = self.tail_fits(total, prefactor=prefactor)
        val, err = jackknife_groups(
            blocks, lambda t: np.array(tails.richardson(*self.betas(t, starts, prefactor)[idx])))
        (b, res), se = val, err[0]
        j = self.depths[idx[0]]
        if not (math.isfinite(b) and math.isfinite(se)):
            return math.nan, math.nan, res, f"REFUSED: the tail fit failed at one of the depths {j}, {4 * j}, {16 * j}"
        if abs(res) > TRUNCATION_FRACTION * se:
            return (math.nan, math.nan, res, f"REFUSED: estimated residual {res:+.2g} (from depth {j}) exceeds "
                    f"{TRUNCATION_FRACTION:g} x the error {se:.2g}: the j^-1/2 approach has not set in")
        return b, se, res, ""

    def local_exponents(self, tally):
        """(depth, point): the local exponent d log(-log S) / d log v of the survival function
        (tails.local_exponent) on the grid tails.local_grid(edges, tail_lo)."""
        grid = tails.local_grid(self.edges, self.h.tail_lo)
        return np.stack([tails.local_exponent(tally[key("counts", di)].counts, self.edges, grid)[1]
                         for di in range(len(self.depths))])

    def finalize(self, total, blocks):
        n, mean, err = self.moments(total, "P")
        counts = np.stack([total[key("counts", di)].counts for di in range(len(self.depths))])
        floor = np.sqrt(counts + 1.0) / counts.sum(axis=1, keepdims=True)
        floor[:, 1:-1] /= self.width
        err = np.maximum(np.nan_to_num(err, nan=np.inf), floor)
        _, v2, v2_err = self.moments(total, "v2")
        v2_exact = self.model.exact_v2(self.depths)
        starts = self.tail_fits(total)      # every jackknife replicate starts from the full fit
        beta, beta_err = jackknife_groups(blocks, lambda t: self.betas(t, starts))
        b_inf, b_inf_err, b_res, b_note = self.beta_extrapolated(total, blocks, starts=starts)
        grid = tails.local_grid(self.edges, self.h.tail_lo)
        v_local = tails.local_exponent(counts[0], self.edges, grid)[0] if grid.size > 1 else np.zeros(0)
        if grid.size > 1:
            b_loc, b_loc_err = jackknife_groups(blocks, self.local_exponents)
            # too few counts in the full run, or (with groups to compare) in a jackknife replicate
            refused = ~np.isfinite(b_loc) | ((len(blocks) > 1) & ~np.isfinite(b_loc_err))
            b_loc, b_loc_err = np.where(refused, np.nan, b_loc), np.where(refused, np.nan, b_loc_err)
        else:
            b_loc = b_loc_err = np.zeros((len(self.depths), 0))
        d, se = ("depth",), "standard error over realisations"
        q = {
            "depth": self.depth_quantity(),
            "bin": Quantity(0.5 * (self.edges[1:] + self.edges[:-1]), "1", "centre of each bin of v = w/<w>",
                            dims=("bin",)),
            "edges": Quantity(self.edges, "1", "bin edges of v = w/<w>", dims=("edge",)),
            "mean_stress": Quantity(self.mean_stress, "1", "exact mean stress per site <w> used to scale v",
                                    dims=d, scene_units="stress"),
            "P": Quantity(mean[:, 1:-1], "1", "probability density of v = w/<w> per depth",
                          err[:, 1:-1], n, se, ("depth", "bin")),
            "below": Quantity(mean[:, 0], "1", "fraction of sites with v below the range", err[:, 0], n, se, d),
            "above": Quantity(mean[:, -1], "1", "fraction of sites with v above the range", err[:, -1], n, se, d),
            "counts": Quantity(counts, "1", "raw counts of sites: slot 0 underflow, slots 1 .. bins the bins, "
                               "the last slot overflow", dims=("depth", "slot")),
            "v2": Quantity(v2[:, 0], "1", "<v^2>, the mean of (w/<w>)^2 over sites and realisations", v2_err[:, 0], n,
                           se, d),
            "beta": Quantity(beta, "1", "tail exponent of log(P(v) / v^prefactor) ~ -a v^beta fitted on the tail range",
                             beta_err, n, "jackknife over groups", d),
            "v_local": Quantity(v_local, "1", "where beta_local is taken: geometric mean of two successive points "
                                "of its grid (bin edges >= the tail range's start, log-spaced by at least "
                                f"{tails.LOCAL_DLOGV:g})", dims=("local",)),
            "beta_local": Quantity(b_loc, "1", "local tail exponent d log(-log S) / d log v of the survival function "
                                   f"S(v) = P(w/<w> >= v); nan where fewer than {tails.MIN_LOCAL_COUNT} samples lie "
                                   "at or above the upper point (in the full run or a jackknife replicate)", b_loc_err,
                                   n, "jackknife over groups", ("depth", "local")),
        }
        pre = f" of P/v^{self.h.prefactor:g}" if self.h.prefactor else ""
        rows = [Row(f"tail exponent beta n={self.depths[-1]}", beta[-1], beta_err[-1],
                    note=f"fit{pre} on v in [{self.h.tail_lo:g}, {self.h.tail_hi:g}]")]
        attrs = {"channel": "body", "tail_range": [self.h.tail_lo, self.h.tail_hi], "tail_prefactor": self.h.prefactor,
                 "min_tail_count": tails.MIN_TAIL_COUNT, "min_local_count": tails.MIN_LOCAL_COUNT,
                 "local_dlogv": tails.LOCAL_DLOGV}
        idx = self.extrapolation_depths()
        if idx is not None:
            j = self.depths[idx[0]]
            q["beta_extrapolated"] = Quantity(b_inf, "1", f"beta extrapolated to infinite depth from depths {j}, "
                                              f"{4 * j}, {16 * j} (Richardson in j^-1/2: 2 beta(16j) - beta(4j))",
                                              b_inf_err, n, "jackknife over groups")
            attrs["beta_extrapolated_residual"] = b_res
            if b_note:
                attrs["beta_extrapolated_note"] = b_note
            rows.append(Row(f"beta extrapolated from n={j}, {4 * j}, {16 * j}", b_inf, b_inf_err,
                            note=b_note[len("REFUSED: "):] if b_note else f"residual {b_res:+.2g} from n={j}"))
        if v2_exact is not None:
            q["v2_exact"] = Quantity(np.asarray(v2_exact), "1", f"<v^2> of {self.model.exact_v2_name}", dims=d)
        rows.append(Row(f"<v^2> n={self.depths[-1]}", v2[-1, 0], v2_err[-1, 0],
                        math.nan if v2_exact is None else float(v2_exact[-1]),
                        f"reference: {self.model.exact_v2_name}" if v2_exact is not None else "",
                        v2_exact is not None))
        return self.section(q, attrs, rows)

    def headline(self, section):
        exact = section.quantities.get("v2_exact")
        return [("v2", -1, float(exact.data[-1]) if exact is not None else math.nan), ("beta", -1, math.nan)]
