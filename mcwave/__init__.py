"""mcwave: parallel Monte Carlo of stress propagation in granular media.

Models (docs/physics.md): the scalar q-model, the random three-leg lattice and the
stochastic wave equation, and sandpile wedges. See the README for scenes, result
files and commands.
"""
import os as _os
import sys as _sys

if _os.path.basename(_sys.argv[0] if _sys.argv else "") == "mcwave":
    # the console script: note stop signals before the slow imports below (mcwave.signals)
    from . import signals as _signals

    _signals.install()

from .config import choose_vector_width  # noqa: E402

__version__ = "0.1.0"

choose_vector_width()   # before any numba import (see mcwave/config.py)


def __getattr__(name):
    """The Python API (mcwave/api.py), imported when first used: load, run, paired, Scene."""
    if name in ("load", "run", "paired", "Scene"):
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module 'mcwave' has no attribute {name!r}")
