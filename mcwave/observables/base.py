"""Common machinery of observables: tallies keyed by depth, merged totals, and the
delete-a-group jackknife over the run's groups used for nonlinear estimators (c_R,
widths, beta)."""
import numpy as np

from ..results import Section
from ..stats import Counts, Moments, jackknife, merge_all


def key(name, di):
    return f"{name}@{di}"


def tally_name(k):
    """The tally name of a key(name, di)."""
    return k.rsplit("@", 1)[0]


class Observable:
    """Base class. A subclass, registered in observables.REGISTRY, declares everything
    the rest of mcwave needs to know about it:

        name         its key in the scene's [observables] table and its file section
        estimates    the quantities with error bars (what a target may aim at)
        option(t)    its scene value (default: `name = true`), None when off
        reads        the load channels it reads (plan.CHANNELS), or channels(s) when they
                     depend on the scene
        check(s)     the scene's loads it needs (raises SceneError naming the key)
        baseline     whether the run also computes it without disorder (plan.baseline)
        kinds        the model kinds it is for (None: any model that offers it, Model.offers)
        headline()   its scalar estimates for cost and coverage
        tally_dims   the names of the axes of its tallies, by tally name (the result
                     file's dimensions of /groups; a tally of scalars needs none)

    and implements the tally hooks below; finalize builds its Section with section()."""

    name = "?"
    estimates = ()     # names of the quantities with error bars (targets may aim at them)
    baseline = False   # compared with the same scheme and load without disorder
    kinds = None       # model kinds it is restricted to (None: any)
    reads = ()         # the load channels it reads
    tally_dims = {}    # tally name -> names of the axes of its Moments/Counts/Extreme

    @classmethod
    def option(cls, t):
        """Read `observables.<name>` from the table t: True when switched on, None when off."""
        return True if t.boolean(cls.name, False) else None

    @classmethod
    def channels(cls, scene):
        """The load channels this observable reads in `scene`."""
        return cls.reads

    @classmethod
    def check(cls, scene):
        """Refuse a scene whose loads cannot produce this observable."""

    def __init__(self, plan):
        self.plan = plan
        self.scene = plan.scene
        self.model = plan.model
        self.depths = plan.depths

    def new_tally(self):
        """An empty block tally: {key: Moments | Counts}."""
        raise NotImplementedError

    def tally_bytes(self):
        """Bytes of one block tally (for the memory estimate), computed without allocating."""
        raise NotImplementedError

    def accumulate(self, tally, di, n, batch):
        """Add the batch's state at recorded depth index di (layer n) to the tally."""
        raise NotImplementedError

    def finalize(self, total, blocks):
        """Turn the merged tally and the group tallies (in group order) into a Section."""
        raise NotImplementedError

    def headline(self, section):
        """The scalar estimates a user reads first, as (name, index, exact): the dataset,
        the element (-1: the deepest depth) and the estimate's exact expectation where
        theory knows it (nan otherwise). `mcwave cost` prices them and `mcwave check
        --coverage` tests their error bars."""
        return []

    # helpers for subclasses
    def depth_quantity(self):
        """The `depth` coordinate of a Section: the recorded depths (layer index n)."""
        from ..results import Quantity

        return Quantity(np.asarray(self.depths), "1", "recorded depths (layer index n)", dims=("depth",))

    def section(self, quantities, attrs, rows, coords=()):
        """This observable's Section (results.Section), with its tally_dims."""
        return Section(self.name, quantities, attrs, rows, coords, self.tally_dims)

    def moments(self, total, name):
        """Per-depth Moments of `name`, stacked: (n, mean (nd, ...), stderr (nd, ...))."""
        ms = [total[key(name, di)] for di in range(len(self.depths))]
        return ms[0].n, np.stack([m.mean for m in ms]), np.stack([m.stderr for m in ms])


def jackknife_groups(groups, estimator):
    """Delete-a-group jackknife over the run's jackknife groups (their tallies, in group
    order; the scene's ensemble.groups fixes how many).

    `estimator(tally)` maps a merged tally to an array of estimates, or to a dict of
    arrays (each is then returned in a dict of the same keys). Every choice the estimator
    makes from its tally (fit regions, peaks) is remade on each replicate, so the error
    includes it. Groups of unequal size (a run stopped part-way through a round of the
    groups) are weighted by their sample counts (stats.jackknife). Returns (estimate on
    all groups, jackknife standard error)."""
    full = estimator(merge_all(groups))
    if isinstance(full, dict):
        names = list(full)
        shapes = [np.shape(full[k]) for k in names]
        flat = lambda d: np.concatenate([np.ravel(np.asarray(d[k], dtype=np.float64)) for k in names])  # noqa: E731
        value, err = _jackknife_array(groups, lambda t: flat(estimator(t)), flat(full))
        cuts = np.cumsum([int(np.prod(sh)) for sh in shapes])[:-1]
        split = lambda a: {k: x.reshape(sh) for k, x, sh in zip(names, np.split(a, cuts), shapes)}  # noqa: E731
        return split(value), split(err)
    return _jackknife_array(groups, estimator, np.asarray(full, dtype=np.float64))


def group_size(tally):
    """Samples in a tally: the count of its first Moments (every Moments of a group's
    tally counts the same realisations, or a fixed multiple of them); None without one."""
    if isinstance(tally, Moments):
        return tally.n
    if isinstance(tally, dict):
        for k in sorted(tally):
            n = group_size(tally[k])
            if n is not None:
                return n
    return None


def _jackknife_array(groups, estimator, full):
    m = len(groups)
    if m < 2:
        return full, np.full_like(full, np.nan)
    prefix = [None]            # prefix[g]: groups before g merged; suffix[g]: g and after
    for t in groups[:-1]:
        prefix.append(t if prefix[-1] is None else merge_all([prefix[-1], t]))
    suffix = [None] * (m + 1)
    for g in range(m - 1, 0, -1):
        t = groups[g]
        suffix[g] = t if suffix[g + 1] is None else merge_all([t, suffix[g + 1]])
    loo = []
    for g in range(m):
        parts = [t for t in (prefix[g], suffix[g + 1]) if t is not None]
        loo.append(np.asarray(estimator(merge_all(parts)), dtype=np.float64))
    sizes = [group_size(t) for t in groups]
    return full, jackknife(full, np.stack(loo), None if None in sizes else sizes)


__all__ = ["Observable", "Moments", "Counts", "key", "tally_name", "jackknife_groups"]
