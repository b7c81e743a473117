"""mcwave: parallel Monte Carlo of stress propagation in granular media.

Models (PHYSICS.md): the scalar q-model, the random three-leg lattice and the
stochastic wave equation. See the README for scenes, result files and commands.
"""
__version__ = "0.1.0"
