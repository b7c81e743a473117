"""Run diagnostics every scene gets: conservation of the load (docs/physics.md E7).

In every model with periodic x, sum_i s(i, n) equals the top load plus n times the
weight per grain times L, per realisation, to round-off. Each batch checks it at every
recorded depth; the worst relative error, |sum s - expected| / max(sum |s|, |expected|),
is stored for each channel and depth, so a result file shows that its own run conserved
the load."""
import numpy as np
from numba import njit

from ..results import Quantity, Row
from ..stats import Extreme
from .base import Observable, key


@njit(cache=True)
def site_sums(s):
    """(sum_i s[k, i, b], sum_i |s[k, i, b]|), summed in site order whatever the batch
    size, so that the diagnostic is as reproducible as the estimates."""
    K, L, B = s.shape
    total = np.zeros((K, B))
    size = np.zeros((K, B))
    for k in range(K):
        for i in range(L):
            for b in range(B):
                total[k, b] += s[k, i, b]
                size[k, b] += abs(s[k, i, b])
    return total, size


class Diagnostics(Observable):
    name = "diagnostics"
    estimates = ()
    tally_dims = {"conservation": ("channel",)}

    def __init__(self, plan):
        super().__init__(plan)
        self.channels = plan.channel_names

    def new_tally(self):
        return {key("conservation", di): Extreme.empty(len(self.channels)) for di in range(len(self.depths))}

    def tally_bytes(self):
        return 8 * len(self.depths) * len(self.channels)

    def accumulate(self, tally, di, n, batch):
        s = batch.stress(n)                               # (K, L, B)
        expected = batch.top_sums + n * self.plan.gravity[:, None] * s.shape[1]
        total, size = site_sums(s)
        scale = np.maximum(size, np.abs(expected))
        with np.errstate(invalid="ignore", divide="ignore"):
            rel = np.where(scale > 0, np.abs(total - expected) / scale, 0.0)
        t = tally[key("conservation", di)]
        t.values = np.maximum(t.values, rel.max(axis=1))

    def finalize(self, total, blocks):
        worst = np.stack([total[key("conservation", di)].values for di in range(len(self.depths))])
        q = {**self.axes(),
             "conservation": Quantity(worst, "1", "worst relative error of sum_i s = load + n w0 L over "
                                      "realisations (rows: depths, columns: channels " +
                                      ", ".join(self.channels) + ")", dims=("depth", "channel"))}
        rows = [Row("conservation (E7): worst relative error", float(worst.max()),
                    note="round-off is ~1e-15 x sqrt(width)")]
        return self.section(q, {"channels": list(self.channels)}, rows)

    def axes(self):
        """The coordinates of the diagnostics: depth and load channel."""
        return {"depth": self.depth_quantity(),
                "channel": Quantity(np.array(self.channels, dtype=object), "", "load channel", dims=("channel",))}
