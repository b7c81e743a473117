"""Observables: what each needs from a batch, how it adds a block, how it finalises.

An observable declares the load channels it reads, makes an empty block tally (a flat
dict of `stats.Moments` / `stats.Counts`, keys "name@depth_index"), adds a batch to it
at each recorded depth, and turns the merged tallies into a `results.Section`.
"""
from .base import Observable, jackknife_groups
from .correlation import Correlation
from .histogram import Histogram
from .negative import Negative
from .response import Response

REGISTRY = {"response": Response, "negative": Negative, "histogram": Histogram,
            "correlation": Correlation}


def observables_for(plan):
    """The Observable objects a scene asks for, in the order of scene.OBSERVABLES."""
    out = []
    for name in plan.scene.observables.names:
        if name not in REGISTRY:
            from ..errors import SceneError

            raise SceneError(f"observables.{name}: not implemented yet for any model")
        out.append(REGISTRY[name](plan))
    return out


__all__ = ["Observable", "observables_for", "jackknife_groups"]
