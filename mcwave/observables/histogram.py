"""Stress histogram P(w/<w>) under gravity, with the tail exponent beta.

<w> at depth n is the exact mean stress per site, n * gravity + <overload> (E2, E7),
so no ensemble mean enters the binning. Each realisation's histogram is an estimate
of P; their spread gives the standard error, which accounts for the correlations
between sites of one realisation that a Poisson error would ignore."""
import numpy as np

from .. import tails
from ..results import Quantity, Row, Section
from .base import Counts, Moments, Observable, jackknife_groups, key


class Histogram(Observable):
    name = "histogram"
    channels = ("body",)

    def __init__(self, plan):
        super().__init__(plan)
        self.h = self.scene.observables.histogram
        self.edges = np.linspace(self.h.lo, self.h.hi, self.h.bins + 1)
        self.width = (self.h.hi - self.h.lo) / self.h.bins
        load = self.scene.load
        over = load.overload.mean if load.overload is not None else 0.0
        self.mean_stress = np.array([n * load.gravity + over for n in self.depths])

    estimates = ("P", "below", "above", "beta")

    def tally_bytes(self):
        return 24 * len(self.depths) * (self.h.bins + 2)

    def new_tally(self):
        t = {}
        for di in range(len(self.depths)):
            t[key("P", di)] = Moments.empty(self.h.bins + 2)
            t[key("counts", di)] = Counts.empty(self.h.bins + 2)
        return t

    def accumulate(self, tally, di, n, batch):
        if not self.mean_stress[di] > 0:
            return
        field = batch.stress(n)[batch.channel("body")]
        c = tails.bin_counts(field, 1.0 / self.mean_stress[di], self.h.lo, self.h.hi, self.h.bins)
        tally[key("counts", di)].counts += c.sum(axis=1).astype(np.int64)
        c /= field.shape[0]
        c[1:-1] /= self.width
        tally[key("P", di)].add(c)

    def betas(self, tally):
        centres = 0.5 * (self.edges[1:] + self.edges[:-1])
        out = []
        for di in range(len(self.depths)):
            c = tally[key("counts", di)].counts
            out.append(tails.tail_exponent(centres, c[1:-1], c.sum(), self.width,
                                           self.h.tail_lo, self.h.tail_hi))
        return np.array(out)

    def finalize(self, total, blocks):
        n, mean, err = self.moments(total, "P")
        counts = np.stack([total[key("counts", di)].counts for di in range(len(self.depths))])
        beta, beta_err = jackknife_groups(blocks, self.betas)
        q = {
            "depth": Quantity(np.asarray(self.depths), "layers", "recorded depths"),
            "edges": Quantity(self.edges, "w/<w>", "bin edges of v = w/<w>"),
            "mean_stress": Quantity(self.mean_stress, "stress", "exact mean stress per site <w> used to scale v"),
            "P": Quantity(mean[:, 1:-1], "1/(w/<w>)", "probability density of v = w/<w> per depth",
                          err[:, 1:-1], n, "standard error over realisations"),
            "below": Quantity(mean[:, 0], "fraction", "fraction of sites with v below the range",
                              err[:, 0], n, "standard error over realisations"),
            "above": Quantity(mean[:, -1], "fraction", "fraction of sites with v above the range",
                              err[:, -1], n, "standard error over realisations"),
            "counts": Quantity(counts, "sites", "raw counts: underflow, bins..., overflow"),
            "beta": Quantity(beta, "1", "tail exponent of log P(v) ~ -a v^beta fitted on the tail range",
                             beta_err, n, "jackknife over blocks"),
        }
        rows = [Row(f"tail exponent beta n={self.depths[-1]}", beta[-1], beta_err[-1],
                    note=f"fit on v in [{self.h.tail_lo:g}, {self.h.tail_hi:g}]")]
        attrs = {"channel": "body", "tail_range": [self.h.tail_lo, self.h.tail_hi],
                 "min_tail_count": tails.MIN_TAIL_COUNT}
        return Section(self.name, q, attrs, rows)
