"""mcwave: parallel Monte Carlo of stress propagation in granular media.

Models (docs/physics.md): the scalar q-model, the random three-leg lattice and the
stochastic wave equation, and sandpile wedges. See the README for scenes, result
files and commands.
"""
from .vectors import prefer_full_width

__version__ = "0.1.0"

prefer_full_width()   # before any numba import (see mcwave/vectors.py)
