"""Observables: what each needs from a batch, how it adds a block, how it finalises.

An observable declares the load channels it reads, makes an empty block tally (a flat
dict of `stats.Moments` / `stats.Counts`, keys "name@depth_index"), adds a batch to it
at each recorded depth, and turns the merged tallies into a `results.Section`.
"""
from .base import Observable, jackknife_groups
from .correlation import Correlation
from .diagnostics import Diagnostics
from .histogram import Histogram
from .negative import Negative
from .profile import PileDiagnostics, Profile
from .response import Response

REGISTRY = {"response": Response, "negative": Negative, "histogram": Histogram,
            "correlation": Correlation, "profile": Profile}


def observables_for(plan):
    """The Observable objects a scene asks for, in the order of scene.OBSERVABLES."""
    out = []
    for name in plan.scene.observables.names:
        if name not in REGISTRY:
            from ..errors import SceneError

            raise SceneError(f"observables.{name}: not implemented yet for any model")
        out.append(REGISTRY[name](plan))
    return out


def diagnostics_for(plan):
    """The run diagnostics every scene gets: load conservation (E7), for a pile with the
    pile's weight and its surface loss."""
    return PileDiagnostics(plan) if plan.scene.kind == "pile" else Diagnostics(plan)


__all__ = ["Observable", "observables_for", "diagnostics_for", "jackknife_groups"]
