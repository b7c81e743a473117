"""Frequency of negative (tensile) forces, per recorded depth.

Point-load channel: the fraction of sites inside the light cone |x| <= c0 z where the
unaveraged response is negative (models without rays: inside the stencil cone |i| <= n).
Body channel (gravity and/or overload): the fraction of all sites. The three-leg
lattice adds the fraction of tensile diagonal legs (PHYSICS.md 1.2)."""
import numpy as np

from ..results import Quantity, Row, Section
from .base import Moments, Observable, key


class Negative(Observable):
    name = "negative"

    def __init__(self, plan):
        super().__init__(plan)
        self.channels = tuple(c for c in ("point", "body") if c in plan.channel_names)
        self.quantities = self.model.negative_quantities

    @property
    def estimates(self):
        return tuple(f"{c}_{q}" for c in self.channels for q in self.quantities)

    def tally_bytes(self):
        return 16 * len(self.depths) * len(self.estimates)

    def new_tally(self):
        return {key(f"{c}.{q}", di): Moments.empty((1,))
                for c in self.channels for q in self.quantities for di in range(len(self.depths))}

    def region(self, channel, n):
        m = self.model
        if channel == "body":
            return 0, m.L
        h = m.cone_halfwidth(n) if m.has_rays else n
        return m.centre - h, m.centre + h + 1

    def accumulate(self, tally, di, n, batch):
        for c in self.channels:
            i0, i1 = self.region(c, n)
            fractions = self.model.negative_fractions(batch.state, batch.rid0, n, batch.channel(c), i0, i1)
            for q in self.quantities:
                tally[key(f"{c}.{q}", di)].add(fractions[q][None, :])

    def finalize(self, total, blocks):
        q = {"depth": Quantity(np.asarray(self.depths), "layers", "recorded depths")}
        rows = []
        for c in self.channels:
            where = "inside the light cone, point load" if c == "point" else "all sites, gravity/overload"
            for name in self.quantities:
                n, mean, err = self.moments(total, f"{c}.{name}")
                what = "negative stress" if name == "stress" else "tensile diagonal legs"
                q[f"{c}_{name}"] = Quantity(mean[:, 0], "fraction", f"fraction of {what} ({where})",
                                            err[:, 0], n, "standard error over realisations")
                rows.append(Row(f"{what} ({c}) n={self.depths[-1]}", mean[-1, 0], err[-1, 0]))
        return Section(self.name, q, {"negative_rtol": 1e-12}, rows)
