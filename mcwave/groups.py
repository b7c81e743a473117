"""The state of a run: one tally per fixed jackknife group, not one per block.

Block b belongs to group b mod G (G = ensemble.groups, fixed by the scene, never by the
number of ranks). A group's tally is the merge of its blocks in block-id order, block by
block as they are computed, so it is the same bits whoever computed them, in one session
or across resumes. The state is therefore G tallies and G counts (blocks merged per
group): root's memory and the file grow with G, not with the number of realisations.

Any set of counts is a valid state (groups are independent); the first k blocks of the
ensemble are the state with counts `ensemble.prefix_counts(k)`, which a target rule
evaluates (mcwave.stopping).
"""
import heapq

import numpy as np

from .stats import merge, merge_all


class GroupTallies:
    """Counts and merged tallies of the G groups of an ensemble (absent: nothing merged)."""

    def __init__(self, ensemble, counts=None, tallies=None):
        self.ensemble = ensemble
        G = ensemble.groups
        self.counts = np.zeros(G, dtype=np.int64) if counts is None else np.asarray(counts, dtype=np.int64).copy()
        self.tallies = dict(tallies or {})
        if self.counts.shape != (G,) or (self.counts < 0).any() or (self.counts > ensemble.group_sizes()).any():
            raise ValueError(f"group counts {self.counts!r} do not fit {G} groups of this ensemble")
        if set(self.tallies) != set(np.flatnonzero(self.counts).tolist()):
            raise ValueError("group tallies do not match the groups with blocks")

    # ---- the work
    def pending(self, groups):
        """The blocks of `groups` not yet merged, in increasing id order (a generator)."""
        G, n = self.ensemble.groups, self.ensemble.n_blocks
        heap = [(g + int(self.counts[g]) * G, g) for g in groups if g + int(self.counts[g]) * G < n]
        heapq.heapify(heap)
        while heap:
            b, g = heapq.heappop(heap)
            yield b
            if b + G < n:
                heapq.heappush(heap, (b + G, g))

    def add(self, block_id, tally):
        """Merge block `block_id`, which must be the next block of its group."""
        G = self.ensemble.groups
        g = block_id % G
        if block_id != g + int(self.counts[g]) * G:
            raise ValueError(f"block {block_id} is not the next block of group {g}")
        self.tallies[g] = tally if self.counts[g] == 0 else merge(self.tallies[g], tally)
        self.counts[g] += 1

    # ---- parts, as ranks send them to root
    def part(self, groups):
        """{g: (count, tally)} of the given groups (tallies are never modified in place,
        so the part is a snapshot)."""
        return {g: (int(self.counts[g]), self.tallies.get(g)) for g in groups}

    def update(self, part):
        for g, (count, tally) in part.items():
            self.counts[g] = count
            if count:
                self.tallies[g] = tally
            else:
                self.tallies.pop(g, None)

    @classmethod
    def assembled(cls, ensemble, parts):
        state = cls(ensemble)
        for part in parts:
            state.update(part)
        return state

    # ---- what the state holds
    @property
    def blocks_done(self):
        return int(self.counts.sum())

    @property
    def complete(self):
        return bool((self.counts == self.ensemble.group_sizes()).all())

    def realisations(self):
        """Realisations merged."""
        return self.ensemble.realisations_in(self.counts)

    def ordered(self):
        """Tallies of the non-empty groups, in group order."""
        return [self.tallies[g] for g in np.flatnonzero(self.counts).tolist()]

    def merged(self):
        return merge_all(self.ordered())

    def at_or_before(self, k):
        """Whether no group holds a block beyond the first k (the state may still be k)."""
        return bool((self.counts <= self.ensemble.prefix_counts(k)).all())

