"""Observables: what each needs from a batch, how it adds a block, how it finalises.

An observable (observables.base.Observable) declares its scene option, the load channels
it reads and the loads it needs, makes an empty block tally (a flat dict of
`stats.Moments` / `stats.Counts`, keys `base.key(name, depth_index)`), adds a batch to it
at each recorded depth, and turns the merged tallies into a `results.Section`.

REGISTRY is the one list of them: the scene parser, the planner (channels), `mcwave cost`
and `check --coverage` (headlines) read it. A new observable is one module whose class is
passed to `register` (or listed below).
"""
from .base import Observable, jackknife_groups
from .correlation import Correlation
from .diagnostics import Diagnostics
from .histogram import Histogram
from .negative import Negative
from .profile import PileDiagnostics, Profile
from .response import Response

REGISTRY = {}     # name -> Observable subclass, in the order scenes list and files store them


def register(cls):
    """Add an Observable subclass to the registry (its `name` is its scene key)."""
    if not (isinstance(cls, type) and issubclass(cls, Observable)) or cls.name in ("?", "depths"):
        raise ValueError(f"cannot register {cls!r} as an observable")
    REGISTRY[cls.name] = cls
    return cls


for _cls in (Response, Negative, Histogram, Correlation, Profile):
    register(_cls)


def observables_for(plan):
    """The Observable objects a scene asks for, in registry order."""
    return [REGISTRY[name](plan) for name in plan.scene.observables.names]


def diagnostics_for(plan):
    """The run diagnostics every scene gets: load conservation (E7), for a pile with the
    pile's weight and its surface loss."""
    return PileDiagnostics(plan) if plan.scene.kind == "pile" else Diagnostics(plan)


__all__ = ["Observable", "REGISTRY", "register", "observables_for", "diagnostics_for", "jackknife_groups"]
