"""Plain vectorised numpy twins of the numba kernels: the independent reference the tests
compare the kernels against (tests/test_twins.py), and the baseline `mcwave bench` measures.

The convention: a twin has the name (without a leading underscore) and exactly the call
signature of the numba function it mirrors, with the same in-place outputs and return
values, so that `kernel(*args)` and `twin(*args)` on copies of the same arrays can be
compared. Every model's `advance` has the signature advance(state, gravity, medium, rid0,
n_from, n_to): its state tuple (Model.new_state) and its `Medium`, the NamedTuple of the
model's parameters. Scratch arguments are accepted and may go unused. The twins are written from
docs/physics.md on whole arrays (np.roll for the periodic neighbours) and draw their random
numbers with the numpy twin of the counter-based generator, so they see the same medium:

    threeleg   models/threeleg.py: advance, tensile_levels, _draw_p, _legs_row
    qmodel     models/qmodel.py: advance, _draw_q
    wave       models/wave.py: advance, draw_noise
    helpers    rng.py (mix, layer_key, pair_key, hash64, affine, uniform01, draw, fill, uniform_block), models/base.py
               (tension_floor, negative_levels, weighted_site_sums), observables/diagnostics.py
               (site_sums), observables/profile.py (negative_cells), tails.py (bin_counts,
               mean_square), plan.py (overload_rows), stats.py (_welford)
    pile       models/pile.py: the kernel's march, as march_wedge with its own signature
               (compared in tests/test_pile_engine.py, not tests/test_twins.py)
"""
from . import helpers, pile, qmodel, threeleg, wave

__all__ = ["helpers", "pile", "qmodel", "threeleg", "wave"]
