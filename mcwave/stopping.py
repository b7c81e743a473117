"""Target accuracy: stop the ensemble once a chosen estimate is precise enough.

The rule is evaluated on prefixes of blocks (blocks 0..k-1) at prefix lengths from a
fixed geometric schedule, and the first length whose estimate meets the target is the
result; blocks beyond it are dropped. Blocks are completed in id order, so the same
prefix wins whatever the number of ranks: a target-accuracy run is as reproducible as
a complete one.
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
    """Callable on root's {block id: tally}; returns the winning prefix length or None."""

    def __init__(self, plan, target):
        self.target = target
        self.observable = next(o for o in plan.observables if o.name == target.observable)
        self.todo = schedule(plan.scene.ensemble.n_blocks)
        self.reached = None      # (prefix length, worst stderr) once met
        self.history = []        # (prefix length, worst stderr, bound) of every evaluation

    def worst(self, blocks):
        """Largest (stderr - bound) margin over the quantity's elements, and its stderr."""
        tallies = [b[self.observable.name] for b in blocks]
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

    def __call__(self, blocks):
        while self.todo and all(b in blocks for b in range(self.todo[0])):
            k = self.todo.pop(0)
            margin, err, bound = self.worst([blocks[b] for b in range(k)])
            self.history.append((k, err, bound))
            if margin <= 0:
                self.reached = (k, err)
                return k
        return None
