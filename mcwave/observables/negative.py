"""Frequency of negative (tensile) forces per recorded depth, with their baseline and size.

Point-load channel: the fraction of sites inside the light cone |x| <= c0 z where the
unaveraged response is negative (models without rays: inside the stencil cone |i| <= n).
Body channel (gravity and/or overload): the fraction of all sites. The three-leg lattice
adds the fraction of tensile diagonal legs (docs/physics.md section 3.5).

With the differential response (observables.response.background = "body") the point
channel's place is taken by `perturbed` (the body load plus the point load), in the same
light cone: `perturbed_stress` counts the sites where the differential response
F[perturbed] - F[body] is negative (the point load lowers the stress there), beyond the
difference's round-off (n eps max F[body] per realisation, tests/test_differential.py);
`perturbed_tensile_legs` and `perturbed_rearranged` count the loaded packing's own legs and
grains in the cone, to set beside the body channel's (docs/physics.md section 3.8).

Each fraction comes at three levels: any tension beyond round-off (below -1e-12 times the
region's mean |stress|, per realisation), and below -1% and -10% of the mean stress of the
region, which is exact and fixed by the scene: F / (sites in the cone) for the point load,
model.mean_body_stress for the body (legs: of the mean diagonal-leg force, (1 - <p>)/2 of
that). Much of the tension is not the disorder's: the leapfrog at Courant number < 1
rings, and on the pure three-leg lattice the trailing leg of every ray is tensile,
f_L = [(1 - p) - sqrt(1 - p)] Ft / 2 (docs/physics.md section 9.4). So beside every
fraction stands the same fraction for the same scheme and load without disorder
(plan.baseline), and the excess over it."""
import math

import numpy as np

from ..errors import SceneError
from ..models.base import tension_floor
from ..results import Quantity, Row
from .base import Moments, Observable, key

NOUNS = {"stress": "negative stress", "tensile_legs": "tensile diagonal legs",
         "rearranged": "grains rearranged by model.rearrange"}
CUTS = {"stress": "", "tensile_legs": "", "rearranged": " whose dropped leg was"}  # what a level cuts
LEVELS = (0.01, 0.10)            # fractions of the mean stress
SUFFIXES = ("", "_1pc", "_10pc")  # dataset suffixes: any tension, below -1%, below -10%


class Negative(Observable):
    name = "negative"
    baseline = True

    @classmethod
    def channels(cls, scene):
        load = scene.load
        point = "perturbed" if _differential(scene) else "point"
        return ((point,) if load.point != 0.0 else ()) + (("body",) if _body_load(load) else ())

    @classmethod
    def check(cls, scene):
        if scene.load.point == 0.0 and not _body_load(scene.load):
            raise SceneError("observables.negative: needs a load (load.point, load.gravity or load.overload)")

    def __init__(self, plan):
        super().__init__(plan)
        self.channels = self.channels(self.scene)
        self.quantities = self.model.negative_quantities

    @property
    def tally_dims(self):
        return {f"{c}.{q}": ("level",) for c in self.channels for q in self.quantities}

    @property
    def estimates(self):
        return tuple(f"{c}_{q}{s}" + e for c in self.channels for q in self.quantities
                     for s in SUFFIXES for e in ("", "_excess"))

    def tally_bytes(self):
        return 16 * len(self.depths) * len(self.channels) * len(self.quantities) * (1 + len(LEVELS))

    def new_tally(self):
        return {key(f"{c}.{q}", di): Moments.empty((1 + len(LEVELS),))
                for c in self.channels for q in self.quantities for di in range(len(self.depths))}

    def region(self, channel, n):
        m = self.model
        if channel == "body":
            return 0, m.L     # point, perturbed: the light cone
        return m.light_cone(n)

    def mean_stress(self, channel, n):
        """The scale of the levels, fixed by the scene: the exact mean body stress (E2, E7), or
        the point load spread evenly over the light cone's sites."""
        if channel == "body":
            return self.model.mean_body_stress(n)
        i0, i1 = self.region(channel, n)
        return abs(self.scene.load.point) / ((i1 - i0) * self.model.site_measure)

    def accumulate(self, tally, di, n, batch):
        for c in self.channels:
            i0, i1 = self.region(c, n)
            cuts = np.asarray(LEVELS) * self.mean_stress(c, n)
            fractions = self.model.negative_fractions(batch.state, batch.rid0, n, batch.channel(c), i0, i1, cuts)
            if c == "perturbed":
                fractions["stress"] = differential_levels(batch.stress(n), batch.channel(c), batch.channel("body"),
                                                          n, i0, i1, cuts)
            for q in self.quantities:
                tally[key(f"{c}.{q}", di)].add(fractions[q])

    def finalize(self, total, blocks):
        q, d = {"depth": self.depth_quantity()}, ("depth",)
        base = self.plan.baseline()["negative"]
        rows = []
        what = self.model.baseline_name()
        for c in self.channels:
            where = WHERE[c]
            for name in self.quantities:
                n, mean, err = self.moments(total, f"{c}.{name}")
                nb, bmean, berr = self.moments(base, f"{c}.{name}")
                berr = np.where(np.isfinite(berr), berr, 0.0)     # a deterministic baseline: exact
                noun = "negative differential response" if (c, name) == ("perturbed", "stress") else NOUNS[name]
                for j, (suffix, level) in enumerate(zip(SUFFIXES, ("any",) + LEVELS)):
                    cut = "" if level == "any" else f"{CUTS[name]} below -{level:.0%} of the mean " + \
                        ("stress" if name == "stress" else "leg force")
                    ds = f"{c}_{name}{suffix}"
                    q[ds] = Quantity(mean[:, j], "1", f"fraction of {noun}{cut} ({where})", err[:, j], n,
                                     "standard error over realisations", d)
                    q[ds + "_clean"] = Quantity(bmean[:, j], "1", f"the same fraction for {what} "
                                                f"({nb} realisation(s), the run's first ids)", berr[:, j], nb,
                                                "standard error over realisations (0: one deterministic realisation)",
                                                d)
                    q[ds + "_excess"] = Quantity(mean[:, j] - bmean[:, j], "1", f"excess over {what}",
                                                 np.hypot(err[:, j], berr[:, j]), n, "standard errors in quadrature",
                                                 d)
                label = f"{noun} ({c}) n={self.depths[-1]}"
                rows.append(Row(label, mean[-1, 0], err[-1, 0], bmean[-1, 0], f"reference: {what}"))
                rows.append(Row(f"  excess over {what}", mean[-1, 0] - bmean[-1, 0],
                                math.hypot(err[-1, 0], berr[-1, 0])))
                rows.append(Row(f"  below -{LEVELS[1]:.0%} of the mean", mean[-1, 2], err[-1, 2], bmean[-1, 2],
                                f"reference: {what}"))
        attrs = {"negative_rtol": 1e-12, "levels": list(LEVELS)}
        return self.section(q, attrs, rows)

    def headline(self, section):
        return [(f"{c}_{q}{s}", -1, math.nan) for c in self.channels for q in self.quantities for s in ("", "_10pc")]


WHERE = {"point": "inside the light cone, point load", "body": "all sites, gravity/overload",
         "perturbed": "inside the light cone, body load plus point load"}


def differential_levels(s, k, b, n, i0, i1, cuts):
    """negative_levels of the differential response s[k] - s[b] on sites [i0, i1), with the
    any-tension floor raised to the difference's round-off, n eps max |s[b]| per realisation."""
    d = np.ascontiguousarray(s[k, i0:i1] - s[b, i0:i1])
    floor = np.maximum(tension_floor(d, 0, i1 - i0), n * np.finfo(np.float64).eps * np.abs(s[b, i0:i1]).max(axis=0))
    rows = [d < -floor[None, :]] + [d < -cut for cut in cuts]
    return np.stack([np.count_nonzero(r, axis=0) for r in rows]) / (i1 - i0)


def _differential(scene):
    """Whether the scene's response is the differential one (on top of the body load)."""
    r = scene.observables.response
    return bool(r) and r.background != "none"


def _body_load(load):
    """Whether the body channel carries anything: gravity or an overload."""
    return load.gravity > 0 or load.overload is not None
