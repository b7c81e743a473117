"""Block sums that make every merge exact and order-fixed.

A block tally holds, per quantity, either `Moments` (count, mean and sum of squared
deviations, updated realisation by realisation with Welford's recurrence), `Counts`
(integers) or `Extreme` (running maxima). Within a block, realisations are added strictly in id order, so the result
does not depend on how the block was cut into batches; blocks are merged with Chan's
formula in block-id order, so it does not depend on the number of ranks either.
"""
from dataclasses import dataclass

import numpy as np
from numba import njit


@njit(cache=True)
def _welford(mean, m2, n0, x):
    """Add the columns x[:, b] (b in order) to (mean, m2) that already hold n0 samples."""
    P, B = x.shape
    for b in range(B):
        inv = 1.0 / (n0 + b + 1)
        for p in range(P):
            d = x[p, b] - mean[p]
            mean[p] += d * inv
            m2[p] += d * (x[p, b] - mean[p])


@dataclass
class Moments:
    """Running mean and squared deviations of samples of a fixed-shape quantity."""

    n: int
    mean: np.ndarray
    m2: np.ndarray

    @classmethod
    def empty(cls, shape):
        return cls(0, np.zeros(shape), np.zeros(shape))

    def add(self, samples):
        """Add samples given as an array of shape (*shape, B), realisations last, in order."""
        samples = np.asarray(samples, dtype=np.float64)
        B = samples.shape[-1]
        _welford(self.mean.reshape(-1), self.m2.reshape(-1), self.n,
                 np.ascontiguousarray(samples.reshape(-1, B)))
        self.n += B

    def merged(self, other):
        """Chan's pairwise merge: self followed by other."""
        if other.n == 0:
            return Moments(self.n, self.mean.copy(), self.m2.copy())
        if self.n == 0:
            return Moments(other.n, other.mean.copy(), other.m2.copy())
        n = self.n + other.n
        d = other.mean - self.mean
        mean = self.mean + d * (other.n / n)
        m2 = self.m2 + other.m2 + d * d * (self.n * other.n / n)
        return Moments(n, mean, m2)

    @property
    def variance(self):
        """Sample variance (NaN with fewer than two samples)."""
        if self.n < 2:
            return np.full_like(self.mean, np.nan)
        return self.m2 / (self.n - 1)

    @property
    def stderr(self):
        """Standard error of the mean."""
        return np.sqrt(self.variance / self.n) if self.n >= 2 else np.full_like(self.mean, np.nan)


DOMINANT_EXCESS = 0.25   # a group's share of the squared deviations beyond its sample share


def dominated(whole, groups, excess=DOMINANT_EXCESS):
    """Where a mean's standard error cannot be trusted: the elements at which one group of
    `groups` (the jackknife groups' Moments of one quantity, in any order; `whole`: their
    merge) holds more than its share n_g / N of the total squared deviations plus `excess`.

    The total sum of squared deviations whole.m2 splits exactly into the groups' parts,
    c_g = m2_g + n_g (mean_g - mean)^2. For a sample whose variance is spread over many
    realisations every c_g / C is near n_g / N; when a handful of realisations carry it
    (a heavy-tailed element, such as a product of many random fractions at the edge of a
    light cone) one group holds most of it, and the quoted error is then itself as rough
    as that handful: over seeds such elements scatter up to 7x their quoted errors
    (mcwave check --coverage; docs/physics.md 8.8). False everywhere with fewer than two groups (nothing to
    compare) and where no element varies."""
    groups = [g for g in groups if g.n > 0]
    if len(groups) < 2:
        return np.zeros(np.shape(whole.mean), dtype=bool)
    out = np.zeros(np.shape(whole.mean), dtype=bool)
    with np.errstate(invalid="ignore", divide="ignore"):
        for g in groups:
            share = (g.m2 + g.n * (g.mean - whole.mean) ** 2) / whole.m2
            out |= share - g.n / whole.n > excess
    return out & (whole.m2 > 0)


@dataclass
class Counts:
    """Integer counts (histograms); merged by addition."""

    counts: np.ndarray

    @classmethod
    def empty(cls, shape):
        return cls(np.zeros(shape, dtype=np.int64))

    def merged(self, other):
        return Counts(self.counts + other.counts)


@dataclass
class Extreme:
    """Running maxima (diagnostics such as conservation errors); merged by np.maximum."""

    values: np.ndarray

    @classmethod
    def empty(cls, shape):
        return cls(np.zeros(shape))

    def merged(self, other):
        return Extreme(np.maximum(self.values, other.values))


def merge(a, b):
    """Merge two equal-keyed tallies: Moments/Counts, or (nested) dicts of them."""
    if isinstance(a, dict):
        return {k: merge(a[k], b[k]) for k in a}
    return a.merged(b)


def merge_all(tallies):
    """Merge a non-empty sequence of equal-keyed tallies in order."""
    tallies = list(tallies)
    out = tallies[0]
    for t in tallies[1:]:
        out = merge(out, t)
    return out


def jackknife(full, leave_out, sizes=None):
    """Standard error of an estimate from its delete-a-group replicates.

    `full` is the estimate on all groups, `leave_out[j]` the estimate without group j
    (axis 0), `sizes[j]` group j's number of samples. With equal sizes this is the
    textbook (m-1)/m sum (theta_-j - mean)^2; with unequal ones (a run stopped between
    two full rounds of the groups) the weighted delete-m_j jackknife of Busing, Meijer
    and van der Leeden (Statistics and Computing 9, 3, 1999): pseudo-values
    tau_j = h_j full - (h_j - 1) theta_-j with h_j = n / m_j, error^2 =
    (1/m) sum (tau_j - theta_J)^2 / (h_j - 1). NaN with fewer than two groups."""
    est = np.asarray(leave_out, dtype=np.float64)
    full = np.asarray(full, dtype=np.float64)
    m = est.shape[0]
    if m < 2:
        return np.full(np.shape(full), np.nan)
    w = np.ones(m) if sizes is None else np.asarray(sizes, dtype=np.float64)
    h = (w.sum() / w).reshape((m,) + (1,) * full.ndim)
    theta = m * full - ((1.0 - 1.0 / h) * est).sum(axis=0)
    tau = h * full - (h - 1.0) * est
    return np.sqrt((((tau - theta) ** 2) / (h - 1.0)).sum(axis=0) / m)
