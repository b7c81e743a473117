"""Target accuracy: stop the ensemble once a chosen estimate is precise enough.

The rule is evaluated on the first k blocks of the ensemble (every group holding its
blocks below k, mcwave.groups) at prefix lengths k from a fixed geometric schedule, and
the first k whose estimate meets the target is the result. Every rank pauses when its
groups reach the next scheduled k until root has judged that state (mcwave.ensemble), so
the same k wins whatever the number of ranks, and across a resume: a target-accuracy run
is as reproducible as a complete one.
"""
import math

import numpy as np

from .stats import merge_all

MIN_BLOCKS = 8   # a jackknife over fewer groups gives too rough an error to stop on


def schedule(n_blocks, first=MIN_BLOCKS, growth=1.25):
    """Prefix lengths at which the target is evaluated: first, then x growth, then n_blocks."""
    out, k = [], float(first)
    while int(k) < n_blocks:
        if not out or int(k) > out[-1]:
            out.append(int(k))
        k *= growth
    return out + [n_blocks]


class TargetRule:
    """Judges scheduled prefix states on root: `points(state)` lists the prefix lengths
    still to judge from a state, `rule(k, state)` whether the state of the first k blocks
    meets the target."""

    def __init__(self, plan, target):
        self.target = target
        self.observable = plan.observable(target.observable)
        self.schedule = schedule(plan.scene.ensemble.n_blocks)[:-1]   # all blocks: the run is over
        self.reached = None      # (prefix length, worst stderr) once met
        self.history = []        # (prefix length, worst stderr, bound) of every evaluation

    def points(self, state):
        """The scheduled prefix lengths not yet judged in `state`: those no group has gone
        beyond (a state exactly at k is judged again: the verdict is the same)."""
        return [k for k in self.schedule if state.at_or_before(k)]

    def worst(self, groups):
        """Largest (stderr - bound) margin over the quantity's elements, and its stderr."""
        tallies = [t[self.observable.name] for t in groups]
        section = self.observable.finalize(merge_all(tallies), tallies)
        q = section.quantities[self.target.name]
        err = np.atleast_1d(np.asarray(q.stderr, dtype=np.float64))
        val = np.atleast_1d(np.asarray(q.data, dtype=np.float64))
        bound = (np.full_like(err, self.target.stderr) if self.target.stderr is not None
                 else self.target.relative * np.abs(val))
        ok = np.isfinite(err)
        if not ok.any():
            return math.inf, math.nan, math.nan
        i = int(np.argmax(np.where(ok, err - bound, -np.inf)))
        return err[i] - bound[i], err[i], bound[i]

    def __call__(self, k, state):
        margin, err, bound = self.worst(state.ordered())
        self.history.append((k, err, bound))
        if margin <= 0:
            self.reached = (k, err)
            return True
        return False
